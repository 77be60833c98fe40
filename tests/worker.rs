//! The worker obeys its channel: pause, step, map switch, mode, save and load, placing the
//! target, and a clean quit.

use navtui::config::Config;
use navtui::worker::{Command, Mode, Report, Snapshot, Speed, WorkerConfig, WorkerHandle, spawn};
use std::time::{Duration, Instant};

fn small_config() -> Config {
    let mut c = Config::default();
    c.train.net.obstacle = vec![16, 8];
    c.train.net.goal = vec![16, 8];
    c.train.net.trunk = vec![16];
    c.train.net.critic = vec![32, 16];
    c
}

fn start(dir: &std::path::Path) -> WorkerHandle {
    spawn(WorkerConfig {
        cfg: small_config(),
        seed: 1,
        map: "env1".into(),
        mode: Mode::Eval,
        policy: None,
        controller: Some("apf".into()),
        policies_dir: dir.to_path_buf(),
        speed: Speed::Max,
        paused: true,
    })
    .unwrap()
}

/// Waits for a snapshot satisfying `ok`, returning it.
fn wait_for(h: &WorkerHandle, what: &str, ok: impl Fn(&Snapshot) -> bool) -> Snapshot {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        if let Some(s) = h.slot.lock().unwrap().take()
            && ok(&s)
        {
            return s;
        }
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn report(h: &WorkerHandle) -> Report {
    h.reports
        .recv_timeout(Duration::from_secs(20))
        .expect("a report")
}

#[test]
fn worker_obeys_its_commands() {
    let dir = std::env::temp_dir().join(format!("navtui-worker-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let h = start(&dir);
    let first = wait_for(&h, "the first snapshot", |_| true);
    assert!(first.paused && first.step == 0 && first.map_name == "Env-1");

    // Paused: nothing moves; each `Step` moves exactly one step.
    std::thread::sleep(Duration::from_millis(100));
    assert!(h.slot.lock().unwrap().take().is_none_or(|s| s.step == 0));
    h.commands.send(Command::Step).unwrap();
    let s = wait_for(&h, "one step", |s| s.step == 1);
    assert_eq!(s.trail.len(), 2);
    h.commands.send(Command::Step).unwrap();
    wait_for(&h, "two steps", |s| s.step == 2);

    // Resume at max speed: episodes go by.
    h.commands.send(Command::TogglePause).unwrap();
    wait_for(&h, "episodes", |s| !s.paused && s.window >= 3);
    h.commands.send(Command::TogglePause).unwrap();
    wait_for(&h, "paused", |s| s.paused);

    // Map switch.
    h.commands.send(Command::SetMap("env3".into())).unwrap();
    let s = wait_for(&h, "Env-3", |s| s.map_name == "Env-3");
    assert_eq!(s.obstacles.len(), 10);

    // A classical controller is not a policy: saving says so.
    h.commands.send(Command::Save("nothing".into())).unwrap();
    let Report::Error(e) = report(&h) else {
        panic!("expected an error")
    };
    assert!(e.contains("classical"), "{e}");

    // Train a little, save that policy, load it back into evaluation.
    h.commands.send(Command::ToggleMode).unwrap();
    wait_for(&h, "train mode", |s| s.mode == Mode::Train);
    for _ in 0..40 {
        h.commands.send(Command::Step).unwrap();
    }
    wait_for(&h, "training steps", |s| {
        s.train.as_ref().is_some_and(|t| t.replay_len >= 40)
    });
    h.commands.send(Command::Save("mine".into())).unwrap();
    let Report::Saved(p) = report(&h) else {
        panic!("expected a save")
    };
    assert!(p.ends_with("mine.safetensors") && p.exists() && p.with_extension("toml").exists());
    h.commands.send(Command::Load("mine".into())).unwrap();
    assert_eq!(report(&h), Report::Loaded("mine".into()));
    let s = wait_for(&h, "the loaded policy", |s| s.controller == "policy:mine");
    assert_eq!(s.mode, Mode::Eval);

    // A failed load is a report, not a crash.
    h.commands.send(Command::Load("missing".into())).unwrap();
    let Report::Error(e) = report(&h) else {
        panic!("expected an error")
    };
    assert!(e.contains("missing"), "{e}");

    // Placing the target restarts the episode toward it; a point inside a wall is refused.
    h.commands.send(Command::PlaceTarget(700.0, 700.0)).unwrap();
    let s = wait_for(&h, "the new target", |s| s.target == [700.0, 700.0]);
    assert_eq!(s.step, 0);
    h.commands.send(Command::PlaceTarget(564.0, 500.0)).unwrap();
    let Report::Error(e) = report(&h) else {
        panic!("expected an error")
    };
    assert!(e.contains("not free space"), "{e}");

    h.commands.send(Command::Quit).unwrap();
    h.thread.join().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}
