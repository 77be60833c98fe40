//! The worker obeys its channel: pause, step, map switch, mode, save and load, placing the
//! target, and a clean quit.

mod common;
use common::same_files;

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
        out: None,
        replace: false,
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
    let dir = common::tmp_dir("worker", "session");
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

    // Resume at max speed: episodes go by. The rate is measured afresh after the change: for
    // the first half-second window there is none (a window straddling the pause would show
    // the few paused steps), unless this thread was held up past that window, when the rate
    // is a running one (thousands a second, where the paused steps were 2 in a window).
    let resumed_at = Instant::now();
    h.commands.send(Command::TogglePause).unwrap();
    let s = wait_for(&h, "resumed", |s| !s.paused);
    if resumed_at.elapsed() < Duration::from_millis(450) {
        assert_eq!(s.steps_per_second, None);
    } else {
        assert!(
            s.steps_per_second.is_none_or(|r| r > 50.0),
            "{:?}",
            s.steps_per_second
        );
    }
    let s = wait_for(&h, "episodes", |s| !s.paused && s.history.ratios().0 >= 3);
    assert_eq!(s.history.label(), "Env-1");
    wait_for(&h, "a rate", |s| {
        s.steps_per_second.is_some_and(|r| r > 0.0)
    });
    h.commands.send(Command::TogglePause).unwrap();
    wait_for(&h, "paused", |s| s.paused);

    // Map switch.
    h.commands.send(Command::SetMap("env3".into())).unwrap();
    let s = wait_for(&h, "Env-3", |s| s.map_name == "Env-3");
    assert_eq!(s.obstacles.len(), 10);
    // Env-3's numbers are its own: none yet, Env-1's episodes kept apart for the charts.
    assert_eq!((s.history.label(), s.history.ratios().0), ("Env-3", 0));
    assert!(s.history.points.len() >= 3);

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
    // A map switch ends the episode under way; the panel shows the σ the next one takes.
    h.commands.send(Command::SetMap("env2".into())).unwrap();
    let s = wait_for(&h, "training on Env-2", |s| s.map_name == "Env-2");
    let t = s.train.as_ref().unwrap();
    let next = small_config().train.noise.sigma(t.episode, t.episodes);
    assert!(
        t.sigma == next && t.sigma > 0.25,
        "{} against {next}",
        t.sigma
    );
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

#[test]
fn the_live_run_is_the_headless_run() {
    // A tiny curriculum (3 episodes on Env-1, 3 on Env-2) with selections: the live worker at
    // speed max switches stage at episode 3, ends the run by itself, and writes the files
    // `train --no-ui` writes with the same seed and config, byte for byte.
    let dir = common::tmp_dir("worker", "live");
    let mut cfg = small_config();
    cfg.train.episodes = 6;
    cfg.train.select_every = 2;
    cfg.train.select_episodes = 4;
    cfg.train.checkpoint_every = 0;
    cfg.sim.max_steps = 120;
    let headless = {
        let mut t = navtui::rl::train::Trainer::new(cfg.clone(), 5).unwrap();
        let out = navtui::headless::train::Outputs {
            stem: dir.join("headless"),
        };
        navtui::headless::train::run(
            &mut t,
            &out,
            None,
            &std::sync::atomic::AtomicBool::new(false),
            false,
        )
        .unwrap();
        t
    };
    let h = spawn(WorkerConfig {
        cfg,
        seed: 5,
        map: "env3".into(),
        mode: Mode::Train,
        policy: None,
        controller: None,
        policies_dir: dir.clone(),
        speed: Speed::Max,
        paused: true,
        out: Some(dir.join("live")),
        replace: false,
    })
    .unwrap();
    let first = wait_for(&h, "the first snapshot", |_| true);
    let t = first.train.as_ref().expect("training");
    assert_eq!((t.stage, t.stages, t.episodes), (0, 2, 6));
    assert_eq!(t.stage_map, "Env-1", "the schedule, not the session's map");
    assert_eq!(first.map_name, "Env-1");
    h.commands.send(Command::TogglePause).unwrap();
    let mut stage_two = None;
    let mut selections = 0;
    let done = loop {
        match report(&h) {
            Report::Info(m) if m.starts_with("training done") => break m,
            Report::Info(m) if m.contains("selection on") => selections += 1,
            Report::Fatal(e) | Report::Error(e) => panic!("{e}"),
            _ => {}
        }
        if let Some(s) = h.slot.lock().unwrap().take()
            && let Some(t) = &s.train
            && t.stage == 1
            && stage_two.is_none()
        {
            stage_two = Some((t.episode, t.stage_map.clone()));
        }
    };
    assert_eq!(selections, 3);
    let best = headless.best.as_ref().unwrap();
    assert!(
        done.contains(&format!("best at episode {}", best.episode)),
        "{done}"
    );
    let s = wait_for(&h, "the end", |s| {
        s.paused && s.train.as_ref().is_some_and(|t| t.done.is_some())
    });
    assert_eq!(s.train.as_ref().unwrap().episode, 6);
    if let Some((episode, map)) = stage_two {
        assert!(
            episode >= 3 && map == "Env-2",
            "stage 2 from episode 3: {episode} {map}"
        );
    }
    h.commands.send(Command::Quit).unwrap();
    h.thread.join().unwrap();
    same_files(
        &dir,
        "headless",
        "live",
        &["csv", "selections.csv", "safetensors", "last.safetensors"],
        "the live and the headless run",
    );
    let csv = std::fs::read_to_string(dir.join("live.csv")).unwrap();
    let maps: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(2).unwrap())
        .collect();
    assert_eq!(maps, ["Env-1", "Env-1", "Env-1", "Env-2", "Env-2", "Env-2"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_field_is_the_controllers_view_and_the_critics_while_training() {
    let dir = common::tmp_dir("worker", "field");
    let h = start(&dir);
    wait_for(&h, "the first snapshot", |_| true);
    h.commands.send(Command::CycleField).unwrap();
    let s = wait_for(&h, "a steering field", |s| s.field.is_some());
    let f = s.field.unwrap();
    assert_eq!(f.kind, navtui::worker::FieldKind::Steering);
    assert_eq!(f.values.len(), f.nx * f.ny);
    assert!(
        f.values.iter().any(|v| v.is_none()),
        "obstacles leave cells empty"
    );
    let actions: Vec<f32> = f.values.iter().flatten().copied().collect();
    assert!(actions.iter().all(|a| (-1.0..=1.0).contains(a)));
    assert!(
        actions.iter().any(|a| *a > 0.5) && actions.iter().any(|a| *a < -0.5),
        "apf turns both ways"
    );
    // Training: the steering field stays; the next press shows the critic's value, the one
    // after turns it off.
    h.commands.send(Command::ToggleMode).unwrap();
    wait_for(&h, "train mode", |s| s.mode == Mode::Train);
    h.commands.send(Command::CycleField).unwrap();
    h.commands.send(Command::Step).unwrap();
    let s = wait_for(&h, "a value field", |s| {
        s.field
            .as_ref()
            .is_some_and(|f| f.kind == navtui::worker::FieldKind::Value)
    });
    assert!(
        s.field
            .unwrap()
            .values
            .iter()
            .flatten()
            .all(|q| q.is_finite())
    );
    h.commands.send(Command::CycleField).unwrap();
    h.commands.send(Command::Step).unwrap();
    wait_for(&h, "no field", |s| s.field.is_none());
    h.commands.send(Command::Quit).unwrap();
    h.thread.join().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}
