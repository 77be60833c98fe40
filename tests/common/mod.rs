//! Helpers the integration tests share.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// A fresh, empty directory `navtui-GROUP-NAME-PID` under the system's temp directory.
pub fn tmp_dir(group: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("navtui-{group}-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs a built command of the binary and insists that it succeeded, showing its stderr.
pub fn succeeds(cmd: &mut Command) -> std::process::Output {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Insists that `DIR/A.EXT` and `DIR/B.EXT` hold the same bytes for every `ext` (two runs
/// that must agree byte for byte); `what` says which comparison failed.
pub fn same_files(dir: &Path, a: &str, b: &str, exts: &[&str], what: &str) {
    for ext in exts {
        let (x, y) = (
            dir.join(format!("{a}.{ext}")),
            dir.join(format!("{b}.{ext}")),
        );
        assert!(
            std::fs::read(&x).unwrap() == std::fs::read(&y).unwrap(),
            "{what}: {a}.{ext} and {b}.{ext} differ"
        );
    }
}
