//! Helpers the integration tests share.
#![allow(dead_code)]

use std::path::PathBuf;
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
