//! Helpers the integration tests share.
#![allow(dead_code)]

use navtui::config::Config;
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

/// Starts `cmd` with SIGINT, SIGTERM and SIGHUP at their defaults but for those in `ignored`,
/// which it starts ignored (as `nohup` and a script's `&` do). navtui leaves an ignored
/// signal ignored, so a test run as a background job, whose SIGINT is ignored from the start,
/// would otherwise pass that on to the command it tests.
pub fn with_stop_signals<'a>(cmd: &'a mut Command, ignored: &'static [i32]) -> &'a mut Command {
    use std::os::unix::process::CommandExt;
    // SAFETY: the closure calls only signal(2), which is async-signal-safe, between fork and
    // exec.
    unsafe {
        cmd.pre_exec(move || {
            for s in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
                let to = if ignored.contains(&s) {
                    libc::SIG_IGN
                } else {
                    libc::SIG_DFL
                };
                libc::signal(s, to);
            }
            Ok(())
        })
    }
}

/// Sends `signal` (`INT`, `TERM`, `HUP`) to `pid`.
pub fn send(pid: u32, signal: &str) {
    let sent = Command::new("kill")
        .arg(format!("-{signal}"))
        .arg(pid.to_string())
        .status()
        .unwrap();
    assert!(sent.success(), "kill -{signal} {pid}");
}

/// Copies a checkpoint with its metadata string `key` (`config`, `state`) rewritten.
pub fn edit_checkpoint(from: &Path, to: &Path, key: &str, edit: impl Fn(&str) -> String) {
    let bytes = std::fs::read(from).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let text = header["__metadata__"]["navtui"].as_str().unwrap();
    let mut md: serde_json::Value = serde_json::from_str(text).unwrap();
    let old = md[key].as_str().unwrap().to_string();
    let changed = edit(&old);
    assert_ne!(changed, old, "the edit changed nothing");
    md[key] = changed.into();
    header["__metadata__"]["navtui"] = md.to_string().into();
    let mut h = serde_json::to_vec(&header).unwrap();
    // The data that follows stays 8-byte aligned (spaces pad a safetensors header).
    while !h.len().is_multiple_of(8) {
        h.push(b' ');
    }
    let mut out = (h.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(&h);
    out.extend_from_slice(&bytes[8 + n..]);
    std::fs::write(to, out).unwrap();
}

/// A small but real configuration: paper algorithm, small networks, short stages.
pub fn small(episodes: u64) -> Config {
    let mut c = Config::default();
    c.train.episodes = episodes;
    c.train.net.obstacle = vec![16, 8];
    c.train.net.goal = vec![16, 8];
    c.train.net.trunk = vec![16, 16];
    c.train.net.critic = vec![32, 16];
    c.train.select_every = 4;
    c.train.select_episodes = 8;
    c.train.checkpoint_every = 0;
    c
}
