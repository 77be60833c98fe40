//! The learning core through the library API and the binary: determinism, resume
//! equivalence, the two-thread mode, policy files (and every way they can be wrong), Ctrl-C,
//! and a real (tiny) learning run.

mod common;
use common::{edit_checkpoint, same_files, small, succeeds};

use navtui::config::Config;
use navtui::controller::Controller;
use navtui::headless::train::{Outputs, run};
use navtui::policy::{Policy, PolicyController};
use navtui::rl::checkpoint;
use navtui::rl::train::{StageConfig, Trainer};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::AtomicBool;

fn tmp(name: &str) -> PathBuf {
    common::tmp_dir("train", name)
}

/// A run of `c` with `seed` into `dir/stem`, stopped after `stop` episodes when given.
fn train_into(
    dir: &Path,
    c: Config,
    seed: u64,
    stem: &str,
    stop: Option<u64>,
) -> (Trainer, Outputs) {
    let mut t = Trainer::new(c, seed).unwrap();
    let out = Outputs {
        stem: dir.join(stem),
    };
    run(&mut t, &out, stop, &AtomicBool::new(false), false).unwrap();
    (t, out)
}

fn same_state(a: &Trainer, b: &Trainer) {
    assert_eq!(a.episode, b.episode);
    assert_eq!(a.total_steps, b.total_steps);
    assert_eq!(a.updates, b.updates);
    assert!(a.agent.actor_p == b.agent.actor_p, "actor differs");
    assert!(a.agent.critic_p == b.agent.critic_p, "critic differs");
    assert!(a.agent.actor_t == b.agent.actor_t, "target actor differs");
    assert!(
        a.agent.critic_t == b.agent.critic_t,
        "target critic differs"
    );
    assert!(
        a.agent.actor_adam.m == b.agent.actor_adam.m
            && a.agent.actor_adam.v == b.agent.actor_adam.v
    );
    assert!(
        a.agent.critic_adam.m == b.agent.critic_adam.m
            && a.agent.critic_adam.v == b.agent.critic_adam.v
    );
    assert_eq!(a.agent.actor_adam.t, b.agent.actor_adam.t);
    assert_eq!(a.agent.twin.is_some(), b.agent.twin.is_some());
    if let (Some(x), Some(y)) = (&a.agent.twin, &b.agent.twin) {
        assert!(x.p == y.p && x.t == y.t, "second critic differs");
        assert!(x.adam.m == y.adam.m && x.adam.v == y.adam.v && x.adam.t == y.adam.t);
    }
    assert!(a.replay == b.replay, "replay differs");
    assert_eq!(
        a.best.as_ref().map(|b| &b.params),
        b.best.as_ref().map(|b| &b.params)
    );
    assert!(a.actor_avg == b.actor_avg, "averaged actor differs");
}

#[test]
fn same_seed_same_weights_and_log_other_seed_differs() {
    let run_rows = |seed: u64| {
        let mut t = Trainer::new(small(6), seed).unwrap();
        let rows: Vec<String> = (0..6).map(|_| t.run_episode().unwrap().csv_row()).collect();
        (t, rows)
    };
    let (a, ra) = run_rows(3);
    let (b, rb) = run_rows(3);
    same_state(&a, &b);
    assert_eq!(ra, rb);
    let (c, _) = run_rows(4);
    assert!(a.agent.actor_p != c.agent.actor_p);
}

#[test]
fn two_thread_updates_give_identical_training() {
    let mut cfg = small(4);
    let mut a = Trainer::new(cfg.clone(), 5).unwrap();
    cfg.train.parallel_update = true;
    let mut b = Trainer::new(cfg, 5).unwrap();
    for _ in 0..4 {
        assert_eq!(a.run_episode().unwrap(), b.run_episode().unwrap());
    }
    same_state(&a, &b);
}

#[test]
fn selection_evaluations_do_not_perturb_training() {
    // The selection runs the noiseless actor on its own episode set; the training RNGs,
    // replay and weights must not notice, whatever `select_every` is.
    let run = |select_every: u64| {
        let mut cfg = small(8);
        cfg.train.select_every = select_every;
        let mut t = Trainer::new(cfg, 6).unwrap();
        let mut rows = Vec::new();
        while !t.finished() {
            rows.push(t.run_episode().unwrap());
            if t.selection_due() {
                t.select(0.0).unwrap();
            }
        }
        (t, rows)
    };
    let (a, ra) = run(0);
    let (b, rb) = run(2);
    assert!(b.best.is_some() && a.best.is_none());
    assert_eq!(ra, rb);
    assert_eq!(a.total_steps, b.total_steps);
    assert!(a.agent.actor_p == b.agent.actor_p && a.agent.critic_p == b.agent.critic_p);
    assert!(a.replay == b.replay);
}

#[test]
fn resumed_run_equals_uninterrupted_run() {
    let dir = tmp("resume");
    // Curriculum of 12 episodes (6 on Env-1, 6 on Env-2), selection every 4, checkpoint
    // after episode 5: the resume crosses a selection and the stage boundary.
    let full = {
        let mut t = Trainer::new(small(12), 8).unwrap();
        let out = Outputs {
            stem: dir.join("full"),
        };
        run(&mut t, &out, None, &AtomicBool::new(false), false).unwrap();
        t
    };
    let out = Outputs {
        stem: dir.join("part"),
    };
    let mut t = Trainer::new(small(12), 8).unwrap();
    run(&mut t, &out, Some(5), &AtomicBool::new(false), false).unwrap();
    assert_eq!(t.episode, 5);
    let mut resumed = checkpoint::load(&out.checkpoint()).unwrap();
    same_state(&t, &resumed);
    run(&mut resumed, &out, None, &AtomicBool::new(false), false).unwrap();
    same_state(&full, &resumed);
    for (a, b) in [
        (dir.join("full.safetensors"), dir.join("part.safetensors")),
        (
            dir.join("full.last.safetensors"),
            dir.join("part.last.safetensors"),
        ),
        (dir.join("full.csv"), dir.join("part.csv")),
    ] {
        assert!(
            std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(),
            "{} differs",
            b.display()
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn resume_from_the_command_line_is_byte_identical() {
    let dir = tmp("cli");
    let cfg = dir.join("cfg.toml");
    std::fs::write(&cfg, small(10).to_toml()).unwrap();
    let bin = env!("CARGO_BIN_EXE_navtui");
    let train = |extra: &[&str]| {
        succeeds(Command::new(bin).arg("train").arg("--no-ui").args(extra));
    };
    let c = cfg.to_str().unwrap();
    // Experiment 2, seed 2, the small config, into `dir/stem`.
    let train_as = |stem: &str, extra: &[&str]| {
        let out = dir.join(stem);
        let args = ["--experiment", "2", "--seed", "2", "--config", c, "--out"];
        train(&[&args[..], &[out.to_str().unwrap()], extra].concat());
    };
    train_as("a", &[]);
    train_as("b", &["--stop-after", "4"]);
    // A selection the stopped process made after its checkpoint (as one killed between the
    // two would have) is cut from the log when the run resumes.
    let sel = dir.join("b.selections.csv");
    let mut rows = std::fs::read_to_string(&sel).unwrap();
    assert_eq!(rows.lines().count(), 2, "{rows}");
    rows.push_str("5,Env-1,8,1000,1,0,0,1\n");
    std::fs::write(&sel, rows).unwrap();
    let ckpt = dir.join("b.ckpt.safetensors");
    train(&["--resume", ckpt.to_str().unwrap()]);
    for ext in [
        ".safetensors",
        ".last.safetensors",
        ".csv",
        ".selections.csv",
    ] {
        let (x, y) = (dir.join(format!("a{ext}")), dir.join(format!("b{ext}")));
        assert!(
            std::fs::read(&x).unwrap() == std::fs::read(&y).unwrap(),
            "{ext} differs"
        );
    }
    // Selections at 4, 8 and 10, each marked best exactly when it beats every earlier one.
    let log = std::fs::read_to_string(dir.join("a.selections.csv")).unwrap();
    let mut top = f64::NEG_INFINITY;
    let mut episodes = Vec::new();
    for row in log.lines().skip(1) {
        let f: Vec<&str> = row.split(',').collect();
        let success: f64 = f[4].parse().unwrap();
        assert_eq!(f[7] == "1", success > top, "{log}");
        top = top.max(success);
        episodes.push(f[0]);
    }
    assert_eq!(episodes, ["4", "8", "10"]);
    // A broken row, a row cut short at the end, and a log gone: each as it should be.
    for (what, edit, fine) in [
        ("broken", "4,Env-2,8\n", false),
        ("cut", "4,Env-2,8,1000,0.5,0.5,0,1\n5,En", true),
        ("gone", "", true),
    ] {
        train_as(what, &["--stop-after", "4"]);
        let sel = dir.join(format!("{what}.selections.csv"));
        let head = navtui::rl::run::SELECTIONS_HEADER;
        match edit {
            "" => std::fs::remove_file(&sel).unwrap(),
            rows => std::fs::write(&sel, format!("{head}\n{rows}")).unwrap(),
        }
        let out = Command::new(bin)
            .args(["train", "--no-ui", "--resume"])
            .arg(dir.join(format!("{what}.ckpt.safetensors")))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.success(), fine, "{what}: {err}");
        if !fine {
            let want = "broken.selections.csv:2: not a selection row: \"4,Env-2,8\"";
            assert!(err.contains(want), "{err}");
            continue;
        }
        let kept = std::fs::read_to_string(&sel).unwrap();
        let rows: Vec<&str> = kept
            .lines()
            .skip(1)
            .map(|l| &l[..l.find(',').unwrap()])
            .collect();
        let want: &[&str] = if what == "cut" {
            &["4", "8", "10"]
        } else {
            &["8", "10"]
        };
        assert_eq!(rows, want, "{what}: {kept}");
    }
    // And the result evaluates through the controller interface.
    let out = succeeds(
        Command::new(bin)
            .args(["eval", "--no-ui", "--episodes", "5", "--json", "--policy"])
            .arg(dir.join("a.safetensors")),
    );
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(doc["controller"].as_str().unwrap().starts_with("policy:"));
    let _ = std::fs::remove_dir_all(&dir);
}

fn saved_policy(dir: &Path) -> (PathBuf, Policy) {
    let mut t = Trainer::new(small(2), 1).unwrap();
    t.run_episode().unwrap();
    let p = t.to_policy(t.agent.actor_p.clone(), 1.5, false);
    let path = dir.join("p.safetensors");
    p.save(&path).unwrap();
    (path, p)
}

#[test]
fn policy_round_trip_reproduces_actions() {
    let dir = tmp("roundtrip");
    let (path, p) = saved_policy(&dir);
    let q = Policy::load(path.to_str().unwrap(), &Default::default()).unwrap();
    assert!(p.params == q.params);
    assert_eq!(p.meta, q.meta);
    let mut a = PolicyController::new("a".into(), p.net.clone(), p.params.clone());
    let mut b = PolicyController::new("b".into(), q.net, q.params);
    let obs: Vec<f32> = (0..23).map(|i| (i as f32 * 0.37).sin()).collect();
    assert_eq!(a.act(&obs), b.act(&obs));
    let _ = std::fs::remove_dir_all(&dir);
}

fn refused(path: &Path) -> String {
    Policy::load(path.to_str().unwrap(), &Default::default())
        .expect_err("the policy should be refused")
        .to_string()
}

#[test]
fn policy_files_refused_with_reasons() {
    let dir = tmp("refuse");
    let (path, p) = saved_policy(&dir);
    let meta = path.with_extension("toml");
    let toml_text = std::fs::read_to_string(&meta).unwrap();
    let weights = std::fs::read(&path).unwrap();

    // Wrong format version.
    std::fs::write(
        &meta,
        toml_text.replacen("format_version = 1", "format_version = 99", 1),
    )
    .unwrap();
    let e = refused(&path);
    assert!(
        e.contains("format version 99") && e.contains("p.toml"),
        "{e}"
    );

    // A version of the wrong type is not "missing".
    std::fs::write(
        &meta,
        toml_text.replacen("format_version = 1", "format_version = \"1\"", 1),
    )
    .unwrap();
    let e = refused(&path);
    assert!(
        e.contains("format_version must be an integer, not a string"),
        "{e}"
    );

    // Sizes that would allocate gigabytes are refused before the network is built.
    std::fs::write(
        &meta,
        toml_text.replacen("trunk = [16, 16]", "trunk = [100000000, 100000000]", 1),
    )
    .unwrap();
    let e = refused(&path);
    assert!(e.contains("at most 16 layers of at most 4096 units"), "{e}");

    // A memory of a million scans is refused before anything is built for it.
    std::fs::write(
        &meta,
        toml_text.replacen(
            "trunk = [16, 16]",
            "trunk = [16, 16]\npast_scans = 1000000",
            1,
        ),
    )
    .unwrap();
    let e = refused(&path);
    assert!(e.contains("past_scans must be at most 8"), "{e}");

    // Wrong shape: the metadata says the trunk is wider than the tensors are.
    std::fs::write(
        &meta,
        toml_text.replacen("trunk = [16, 16]", "trunk = [16, 17]", 1),
    )
    .unwrap();
    let e = refused(&path);
    assert!(
        e.contains("shape [16, 16], expected [17, 16]") && e.contains("actor.trunk.1.weight"),
        "{e}"
    );
    std::fs::write(&meta, &toml_text).unwrap();

    // Truncated weights.
    std::fs::write(&path, &weights[..weights.len() / 2]).unwrap();
    let e = refused(&path);
    assert!(
        e.contains("p.safetensors") && e.contains("not a safetensors file"),
        "{e}"
    );

    // A missing tensor: write the file again without the goal module's first bias.
    let layout: Vec<_> = p
        .net
        .tensors()
        .into_iter()
        .filter(|t| t.name != "actor.goal.0.bias")
        .collect();
    let bytes = navtui::nn::io::serialize(
        &navtui::nn::io::named("", &layout, &p.params),
        &Default::default(),
    )
    .unwrap();
    std::fs::write(&path, bytes).unwrap();
    let e = refused(&path);
    assert!(e.contains("missing tensor `actor.goal.0.bias`"), "{e}");

    // A flat actor's file under hierarchical metadata: unexpected and missing names.
    std::fs::write(&path, &weights).unwrap();
    std::fs::write(
        &meta,
        toml_text.replacen("network = \"hierarchical\"", "network = \"flat\"", 1),
    )
    .unwrap();
    let e = refused(&path);
    assert!(
        e.contains("actor.trunk.0.weight") && e.contains("expected [16, 23]"),
        "{e}"
    );

    // A missing metadata file.
    std::fs::remove_file(&meta).unwrap();
    let e = refused(&path);
    assert!(e.contains("p.toml"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ctrl_c_saves_a_checkpoint_and_exits_130() {
    stops_with_a_checkpoint("sigint", "INT", 130);
}

#[test]
fn sigterm_saves_a_checkpoint_and_exits_143() {
    stops_with_a_checkpoint("sigterm", "TERM", 143);
}

#[test]
fn sighup_saves_a_checkpoint_and_exits_129() {
    stops_with_a_checkpoint("sighup", "HUP", 129);
}

/// Kills its child if the test fails before it ends (it would train for minutes).
struct Reap(std::process::Child);

impl Drop for Reap {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A long run in `dir`, started with `ignored` signals ignored, once its log has three
/// episodes.
fn long_run(dir: &Path, ignored: &'static [i32]) -> Reap {
    let cfg = dir.join("cfg.toml");
    std::fs::write(&cfg, small(100_000).to_toml()).unwrap();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_navtui"));
    cmd.args(["train", "--no-ui", "--seed", "1", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(dir.join("run"))
        .stderr(std::process::Stdio::piped());
    let child = Reap(
        common::with_stop_signals(&mut cmd, ignored)
            .spawn()
            .unwrap(),
    );
    let csv = dir.join("run.csv");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while std::fs::read_to_string(&csv).map_or(0, |s| s.lines().count()) < 4 {
        assert!(
            std::time::Instant::now() < deadline,
            "training did not start"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    child
}

/// A stopped run's files in `dir`: a checkpoint past its first episodes that the log agrees
/// with, the policy and the last actor.
fn assert_saved(dir: &Path) {
    let t = checkpoint::load(&dir.join("run.ckpt.safetensors")).unwrap();
    assert!(t.episode >= 3);
    let csv = std::fs::read_to_string(dir.join("run.csv")).unwrap();
    assert_eq!(
        csv.lines().count() as u64 - 1,
        t.episode,
        "the log matches the checkpoint"
    );
    for f in ["run.safetensors", "run.last.toml"] {
        assert!(dir.join(f).exists(), "{f}: the run's files are all saved");
    }
}

/// `signal` stops a run after its episode, with a checkpoint the log agrees with, and `code`.
fn stops_with_a_checkpoint(name: &str, signal: &str, code: i32) {
    let dir = tmp(name);
    let mut child = long_run(&dir, &[]);
    common::send(child.0.id(), signal);
    let status = child.0.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(child.0.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(code), "{err}");
    assert!(err.contains("saving a checkpoint"), "{err}");
    assert_saved(&dir);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_signal_with_stderr_gone_still_saves_and_exits_with_its_status() {
    // SIGHUP's case: the terminal has gone, and every message to it fails.
    let dir = tmp("sighup-gone");
    let mut child = long_run(&dir, &[]);
    drop(child.0.stderr.take());
    common::send(child.0.id(), "HUP");
    assert_eq!(child.0.wait().unwrap().code(), Some(129));
    assert_saved(&dir);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_terminal_closing_sends_sighup_twice_and_the_run_still_saves() {
    // The shell's SIGHUP to its jobs, then the kernel's as the session ends: one event, not
    // the user's second signal.
    let dir = tmp("sighup-twice");
    let mut child = long_run(&dir, &[]);
    common::send(child.0.id(), "HUP");
    common::send(child.0.id(), "HUP");
    assert_eq!(child.0.wait().unwrap().code(), Some(129));
    assert_saved(&dir);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_second_sigterm_exits_at_once_without_a_checkpoint() {
    let dir = tmp("sigterm-twice");
    let mut child = long_run(&dir, &[]);
    common::send(child.0.id(), "TERM");
    common::send(child.0.id(), "TERM");
    assert_eq!(child.0.wait().unwrap().code(), Some(143));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_signal_started_ignored_stays_ignored() {
    // `nohup navtui train ...` ignores SIGHUP; a script's `navtui train ... &` SIGINT.
    let dir = tmp("nohup");
    let mut child = long_run(&dir, &[libc::SIGHUP, libc::SIGINT]);
    common::send(child.0.id(), "HUP");
    common::send(child.0.id(), "INT");
    std::thread::sleep(std::time::Duration::from_millis(1500));
    assert!(child.0.try_wait().unwrap().is_none(), "the run stopped");
    common::send(child.0.id(), "TERM");
    assert_eq!(child.0.wait().unwrap().code(), Some(143));
    assert_saved(&dir);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn learns_to_reach_targets_on_an_empty_map() {
    learns_on_an_empty_map("learn", 0.0);
}

#[test]
fn learns_to_reach_targets_on_an_empty_map_with_prioritised_replay() {
    learns_on_an_empty_map("learn-per", 0.6);
}

/// 300 episodes on an empty map learn to reach the target (prioritised at `alpha` > 0).
fn learns_on_an_empty_map(name: &str, alpha: f64) {
    let dir = tmp(name);
    let map = dir.join("empty.toml");
    std::fs::write(&map, "name = \"empty\"\n").unwrap();
    let mut cfg = Config::default();
    cfg.train.stages = vec![StageConfig {
        map: map.to_str().unwrap().into(),
        episodes: 300,
    }];
    cfg.train.net.obstacle = vec![32, 32];
    cfg.train.net.goal = vec![32, 32];
    cfg.train.net.trunk = vec![64, 64];
    cfg.train.net.critic = vec![64, 64];
    cfg.train.select_every = 50;
    cfg.train.select_episodes = 50;
    cfg.train.select_map = map.to_str().unwrap().into();
    cfg.train.checkpoint_every = 0;
    cfg.train.ddpg.priority_alpha = alpha;
    let mut t = Trainer::new(cfg, 1).unwrap();
    let mut outcomes = Vec::new();
    while !t.finished() {
        outcomes.push(t.run_episode().unwrap().event);
        if t.selection_due() {
            t.select(0.0).unwrap();
        }
    }
    let first: usize = outcomes[..50]
        .iter()
        .filter(|e| **e == navtui::sim::Event::Reach)
        .count();
    let last: usize = outcomes[200..]
        .iter()
        .filter(|e| **e == navtui::sim::Event::Reach)
        .count();
    let best = t.best.as_ref().unwrap().report.success;
    eprintln!("learning (alpha {alpha}): first {first}/50, last {last}/100, best {best}");
    // An untrained actor (output layer near 0) drives straight, which on an empty map
    // sometimes hits the target: the test asks for a clear gain, not for zero at the start.
    let (before, after) = (first as f64 / 50.0, last as f64 / 100.0);
    assert!(
        after >= before + 0.3,
        "success went from {before} to only {after}"
    );
    assert!(
        last >= 60,
        "reached only {last}/100 of the last training episodes"
    );
    assert!(best >= 0.6, "best noiseless actor reached only {best}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn set_flags_override_the_config_and_typos_are_refused() {
    let dir = tmp("set");
    let cfg = dir.join("cfg.toml");
    std::fs::write(&cfg, small(2).to_toml()).unwrap();
    let bin = env!("CARGO_BIN_EXE_navtui");
    let stem = dir.join("s");
    succeeds(
        Command::new(bin)
            .args(["train", "--no-ui", "--config"])
            .arg(&cfg)
            .args(["--set", "train.ddpg.actor_lr=3e-5"])
            .args(["--set", "train.noise.kind=ou"])
            .args(["--experiment", "2", "--set", "train.actor=flat"])
            .arg("--out")
            .arg(&stem),
    );
    let saved = Config::load(&dir.join("s.config.toml")).unwrap();
    assert_eq!(saved.train.ddpg.actor_lr, 3e-5);
    assert_eq!(saved.train.noise.kind, navtui::rl::noise::NoiseKind::Ou);
    assert_eq!(
        saved.train.net.trunk,
        vec![16, 16],
        "the file still applies"
    );
    assert_eq!(
        saved.train.actor,
        navtui::nn::ActorKind::Flat,
        "--set wins over the preset"
    );
    assert_eq!(saved.train.schedule, navtui::rl::train::Schedule::Simple);

    let out = Command::new(bin)
        .args(["train", "--no-ui", "--set", "train.ddpg.actor_rate=1e-4"])
        .arg("--out")
        .arg(dir.join("bad"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("unknown key train.ddpg.actor_rate"), "{err}");
    assert!(!dir.join("bad.csv").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn headless_only_flags_are_refused_by_the_session_before_it_opens() {
    let bin = env!("CARGO_BIN_EXE_navtui");
    for (args, why) in [
        (
            &["train", "--force"][..],
            "--force replaces an existing run at --out",
        ),
        (&["train", "--out", "x/"][..], "give a file stem"),
        (&["train", "--stop-after", "3"][..], "are for headless runs"),
        (
            &["train", "--resume", "x.ckpt.safetensors"][..],
            "are for headless runs",
        ),
        (
            &["train", "--fork", "x.ep3.ckpt.safetensors", "--out", "y"][..],
            "are for headless runs",
        ),
    ] {
        let out = Command::new(bin).args(args).output().unwrap();
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(why), "{args:?}: {err}");
    }
    // A live run may name its output stem; without a terminal the session then says so.
    let out = Command::new(bin)
        .args(["train", "--out", "live-run-never-written"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("needs a terminal"));
    assert!(!std::path::Path::new("live-run-never-written.csv").exists());
}

#[test]
fn the_best_policy_file_reports_when_it_was_taken() {
    // Selection every 2 episodes of 8; the best is almost surely not the last, and its file
    // must carry the counters of its own episode, not the run's final ones.
    let dir = tmp("bestmeta");
    let mut cfg = small(8);
    cfg.train.select_every = 2;
    let mut t = Trainer::new(cfg, 9).unwrap();
    let out = Outputs {
        stem: dir.join("b"),
    };
    run(&mut t, &out, None, &AtomicBool::new(false), false).unwrap();
    let b = t.best.as_ref().expect("a best actor");
    assert!(b.episode < 8, "this seed's best comes before the end");
    let best = Policy::load(out.policy().to_str().unwrap(), &t.cfg.sim).unwrap();
    let last = Policy::load(out.last().to_str().unwrap(), &t.cfg.sim).unwrap();
    let eval = best.meta.evaluation.as_ref().expect("the selection result");
    assert_eq!(best.meta.episodes_trained, eval.at_episode);
    assert_eq!(best.meta.episodes_trained, b.episode);
    assert_eq!(best.meta.steps_trained, b.steps);
    assert_eq!(best.meta.updates, b.updates);
    assert_eq!(last.meta.episodes_trained, 8);
    assert_eq!(last.meta.steps_trained, t.total_steps);
    assert!(best.meta.steps_trained <= last.meta.steps_trained);
    assert!(best.meta.wall_time_s <= last.meta.wall_time_s);
    // And a checkpoint keeps them.
    let r = checkpoint::load(&out.checkpoint()).unwrap();
    let rb = r.best.as_ref().unwrap();
    assert_eq!(
        (rb.episode, rb.steps, rb.updates, rb.wall_time_s),
        (b.episode, b.steps, b.updates, b.wall_time_s)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

fn small_bf16(episodes: u64) -> Config {
    let mut c = small(episodes);
    c.train.precision = navtui::nn::Precision::Bf16;
    c
}

#[test]
fn bf16_runs_repeat_byte_for_byte_on_one_or_two_threads() {
    if !navtui::nn::amx::available_for_tests() {
        return;
    }
    let mut two = small_bf16(6);
    two.train.parallel_update = true;
    let (mut a, mut b) = (
        Trainer::new(small_bf16(6), 3).unwrap(),
        Trainer::new(small_bf16(6), 3).unwrap(),
    );
    let mut c = Trainer::new(two, 3).unwrap();
    for _ in 0..6 {
        let ra = a.run_episode().unwrap();
        assert_eq!(ra, b.run_episode().unwrap());
        assert_eq!(ra, c.run_episode().unwrap());
    }
    same_state(&a, &b);
    same_state(&a, &c);
    // And it is a different arithmetic from f32's.
    let mut f = Trainer::new(small(6), 3).unwrap();
    for _ in 0..6 {
        f.run_episode().unwrap();
    }
    assert!(a.agent.critic_p != f.agent.critic_p);
}

#[test]
fn bf16_resume_from_the_command_line_is_byte_identical_and_keeps_the_precision() {
    if !navtui::nn::amx::available_for_tests() {
        return;
    }
    let dir = tmp("bf16");
    let cfg = dir.join("cfg.toml");
    std::fs::write(&cfg, small(10).to_toml()).unwrap();
    let bin = env!("CARGO_BIN_EXE_navtui");
    let train = |extra: &[&str]| {
        succeeds(Command::new(bin).arg("train").arg("--no-ui").args(extra));
    };
    let c = cfg.to_str().unwrap();
    let (a, b) = (dir.join("a"), dir.join("b"));
    let base = [
        "--experiment",
        "4",
        "--seed",
        "2",
        "--config",
        c,
        "--precision",
        "bf16",
    ];
    train(&[&base[..], &["--out", a.to_str().unwrap()]].concat());
    train(
        &[
            &base[..],
            &["--out", b.to_str().unwrap(), "--stop-after", "4"],
        ]
        .concat(),
    );
    let ckpt = dir.join("b.ckpt.safetensors");
    let refused = Command::new(bin)
        .args(["train", "--no-ui", "--precision", "f32", "--resume"])
        .arg(&ckpt)
        .output()
        .unwrap();
    assert_eq!(refused.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--precision"));
    train(&["--resume", ckpt.to_str().unwrap(), "--threads2"]);
    for ext in [".safetensors", ".last.safetensors", ".csv"] {
        let (x, y) = (dir.join(format!("a{ext}")), dir.join(format!("b{ext}")));
        assert!(
            std::fs::read(&x).unwrap() == std::fs::read(&y).unwrap(),
            "{ext} differs"
        );
    }
    let meta = std::fs::read_to_string(dir.join("a.toml")).unwrap();
    assert!(meta.contains("precision = \"bf16\""), "{meta}");
    // An f32 run of the same command differs: the flag took effect.
    let f = dir.join("f");
    train(&[&base[..6], &["--out", f.to_str().unwrap()]].concat());
    assert!(std::fs::read(dir.join("f.csv")).unwrap() != std::fs::read(dir.join("a.csv")).unwrap());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bf16_is_refused_before_training_where_amx_is_missing() {
    let dir = tmp("noamx");
    let out = Command::new(env!("CARGO_BIN_EXE_navtui"))
        .env("NAVTUI_NO_AMX", "1")
        .args([
            "train",
            "--no-ui",
            "--precision",
            "bf16",
            "--episodes",
            "2",
            "--out",
        ])
        .arg(dir.join("x"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("train.precision = \"bf16\" needs AMX-BF16: disabled by NAVTUI_NO_AMX"),
        "{err}"
    );
    assert!(
        !dir.join("x.csv").exists(),
        "refused before anything was written"
    );
    let info = Command::new(env!("CARGO_BIN_EXE_navtui"))
        .env("NAVTUI_NO_AMX", "1")
        .arg("info")
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&info.stdout).contains("AMX-BF16: not available"));
    // The session refuses it too, before it takes over the terminal.
    let session = Command::new(env!("CARGO_BIN_EXE_navtui"))
        .env("NAVTUI_NO_AMX", "1")
        .args(["train", "--precision", "bf16"])
        .output()
        .unwrap();
    assert_eq!(session.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&session.stderr).contains("needs AMX-BF16"));
    if navtui::nn::amx::available_for_tests() {
        let info = Command::new(env!("CARGO_BIN_EXE_navtui"))
            .arg("info")
            .output()
            .unwrap();
        assert!(String::from_utf8_lossy(&info.stdout).contains("AMX-BF16: available"));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_existing_run_is_not_replaced_unless_forced() {
    let dir = tmp("overwrite");
    let cfg = dir.join("cfg.toml");
    std::fs::write(&cfg, small(2).to_toml()).unwrap();
    let stem = dir.join("run");
    let train = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_navtui"))
            .args(["train", "--no-ui", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(&stem)
            .args(extra)
            .output()
            .unwrap()
    };
    assert!(train(&[]).status.success());
    let csv = std::fs::read(dir.join("run.csv")).unwrap();
    let again = train(&["--seed", "9"]);
    assert_eq!(again.status.code(), Some(1));
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(
        err.contains("a run with this stem exists")
            && err.contains("--resume")
            && err.contains("--force"),
        "{err}"
    );
    assert_eq!(
        std::fs::read(dir.join("run.csv")).unwrap(),
        csv,
        "left as it was"
    );
    // Any one file of a run is enough to refuse; without its checkpoint, there is nothing to
    // resume, and the message does not offer it.
    std::fs::remove_file(dir.join("run.csv")).unwrap();
    assert_eq!(train(&["--seed", "9"]).status.code(), Some(1));
    let ckpt = dir.join("run.ckpt.safetensors");
    let aside = dir.join("aside.bin");
    std::fs::rename(&ckpt, &aside).unwrap();
    let err = String::from_utf8_lossy(&train(&["--seed", "9"]).stderr).to_string();
    assert!(
        err.contains("a run with this stem exists") && !err.contains("--resume"),
        "{err}"
    );
    std::fs::rename(&aside, &ckpt).unwrap();
    let forced = train(&["--seed", "9", "--force"]);
    assert!(
        forced.status.success(),
        "{}",
        String::from_utf8_lossy(&forced.stderr)
    );
    assert!(
        std::fs::read(dir.join("run.csv")).unwrap() != csv,
        "replaced by the seed-9 run"
    );
    // A finished run has nothing to resume: its files stay as they are.
    let ckpt = dir.join("run.ckpt.safetensors");
    let policy = std::fs::read(dir.join("run.toml")).unwrap();
    let resumed = Command::new(env!("CARGO_BIN_EXE_navtui"))
        .args(["train", "--no-ui", "--resume"])
        .arg(&ckpt)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&resumed.stderr);
    assert_eq!(resumed.status.code(), Some(1), "{err}");
    assert!(
        err.contains("its run has trained all its 2 episodes: nothing to resume"),
        "{err}"
    );
    assert_eq!(std::fs::read(dir.join("run.toml")).unwrap(), policy);
    // Killed between its last checkpoint and its policies, it does go on: that writes them.
    std::fs::remove_file(dir.join("run.last.toml")).unwrap();
    let resumed = Command::new(env!("CARGO_BIN_EXE_navtui"))
        .args(["train", "--no-ui", "--resume"])
        .arg(&ckpt)
        .output()
        .unwrap();
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    assert!(dir.join("run.last.toml").exists());
    // The files of a run --force replaces are gone before the new one writes any, so that
    // a replacement killed early leaves no checkpoint of the old run beside the new log.
    let session = navtui::cli::SessionArgs {
        files: navtui::cli::ConfigArgs {
            config: Some(cfg.clone()),
            set: vec![],
        },
        ..Default::default()
    };
    let args = navtui::cli::TrainArgs {
        no_ui: true,
        experiment: None,
        seed: Some(4),
        out: Some(stem.clone()),
        episodes: None,
        resume: None,
        fork: None,
        threads2: false,
        precision: None,
        stop_after: None,
        force: true,
        files: navtui::cli::ConfigArgs::default(),
        mouse: false,
    };
    // Not before: a replacement that cannot start (its stage's map is missing, which only
    // making the trainer finds) leaves the old run whole.
    let before: Vec<_> = Outputs { stem: stem.clone() }.existing();
    assert!(before.len() >= 7, "{before:?}");
    let failing = navtui::cli::SessionArgs {
        files: navtui::cli::ConfigArgs {
            set: vec!["train.stages=[{map=\"nosuch.toml\", episodes=1}]".into()],
            ..session.files.clone()
        },
        ..session.clone()
    };
    let e = navtui::headless::train::build(&failing, &args)
        .err()
        .unwrap();
    assert!(format!("{e:#}").contains("nosuch.toml"), "{e:#}");
    assert_eq!(Outputs { stem: stem.clone() }.existing(), before);
    let (_t, out) = navtui::headless::train::build(&session, &args).unwrap();
    let left = out.existing();
    assert!(left.is_empty(), "{left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn non_finite_weights_are_refused_and_divergence_stops_training() {
    let dir = tmp("nonfinite");
    let (path, mut policy) = saved_policy(&dir);
    let sim = navtui::sim::SimConfig::default();
    Policy::load(path.to_str().unwrap(), &sim).unwrap();
    policy.params[3] = f32::NAN;
    let bad = dir.join("bad.safetensors");
    policy.save(&bad).unwrap();
    let e = Policy::load(bad.to_str().unwrap(), &sim)
        .unwrap_err()
        .to_string();
    assert!(e.contains("holds a non-finite value"), "{e}");

    // A critic weight gone NaN (what an overflowing update leaves): the next update's loss
    // is NaN, and training stops there with an error instead of saving NaN networks.
    let mut t = Trainer::new(small(50), 1).unwrap();
    while t.updates < 5 {
        t.step().unwrap();
    }
    *t.agent.critic_p.last_mut().unwrap() = f32::NAN; // the Q layer's bias
    let err = t.step().unwrap_err().to_string();
    assert!(err.contains("training diverged at episode"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_egocentric_policy_runs_in_a_paper_simulator_and_not_the_other_way_round() {
    use navtui::sim::{Env, Observation};
    let dir = tmp("egocentric");
    let mut cfg = small(2);
    cfg.sim.observation = Observation::Egocentric;
    let mut t = Trainer::new(cfg.clone(), 1).unwrap();
    t.run_episode().unwrap();
    let p = t.to_policy(t.agent.actor_p.clone(), 1.0, false);
    let path = dir.join("ego.safetensors");
    p.save(&path).unwrap();
    let meta = std::fs::read_to_string(dir.join("ego.toml")).unwrap();
    assert!(
        meta.contains("obs_layout_version = 2") && meta.contains("observation = \"egocentric\"")
    );
    // Driven by a paper simulator, it sees what an egocentric simulator would have shown it.
    let paper = navtui::sim::SimConfig::default();
    let q = Policy::load(path.to_str().unwrap(), &paper).unwrap();
    let mut via_paper = q.controller("p".into(), &paper);
    let mut direct = q.controller("e".into(), &cfg.sim);
    let map = navtui::map::Map::resolve("env2").unwrap();
    let mut drawer = navtui::sim::Drawer::new(&map, &paper).unwrap();
    let (mut ep, mut ee) = (Env::new(&map, &paper), Env::new(&map, &cfg.sim));
    for k in 0..5 {
        let spec = drawer.eval_episode(0, k).unwrap();
        ep.reset(&spec);
        ee.reset(&spec);
        for _ in 0..40 {
            let (a, b) = (
                via_paper.act(ep.observation()),
                direct.act(ee.observation()),
            );
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
            if ep.step(b).done() | ee.step(b).done() {
                break;
            }
        }
    }
    // A paper policy cannot be driven by an egocentric simulator: the heading is missing.
    let (paper_path, _) = saved_policy(&dir);
    let e = Policy::load(paper_path.to_str().unwrap(), &cfg.sim).unwrap_err();
    assert!(
        e.to_string().contains("trained on the paper observation"),
        "{e}"
    );
    // The layout version and the recorded config must agree.
    std::fs::write(
        dir.join("ego.toml"),
        meta.replace("obs_layout_version = 2", "obs_layout_version = 1"),
    )
    .unwrap();
    let e = Policy::load(path.to_str().unwrap(), &paper).unwrap_err();
    assert!(
        e.to_string()
            .contains("contradicts its config's sim.observation"),
        "{e}"
    );
    std::fs::write(
        dir.join("ego.toml"),
        meta.replace("obs_layout_version = 2", "obs_layout_version = 7"),
    )
    .unwrap();
    let e = Policy::load(path.to_str().unwrap(), &paper).unwrap_err();
    assert!(
        e.to_string()
            .contains("reads versions 1 (paper) and 2 (egocentric)"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_log_clearance_policy_and_a_linear_one_each_run_in_the_other_simulator() {
    use navtui::sim::{Env, RangeInputs};
    let dir = tmp("log-clearance");
    let mut log = small(2).sim;
    log.range_inputs = RangeInputs::LogClearance;
    let linear = navtui::sim::SimConfig::default();
    let map = navtui::map::Map::resolve("env2").unwrap();
    for (name, trained, other) in [("log", &log, &linear), ("linear", &linear, &log)] {
        let mut cfg = small(2);
        cfg.sim = trained.clone();
        let mut t = Trainer::new(cfg, 1).unwrap();
        t.run_episode().unwrap();
        let path = dir.join(format!("{name}.safetensors"));
        t.to_policy(t.agent.actor_p.clone(), 1.0, false)
            .save(&path)
            .unwrap();
        let meta = std::fs::read_to_string(dir.join(format!("{name}.toml"))).unwrap();
        assert_eq!(
            meta.contains("range_inputs = \"log_clearance\""),
            name == "log",
            "{meta}"
        );
        // Driven by the other simulator, it sees what its own would have shown it.
        let q = Policy::load(path.to_str().unwrap(), other).unwrap();
        let (mut via, mut direct) = (
            q.controller("v".into(), other),
            q.controller("d".into(), trained),
        );
        let mut drawer = navtui::sim::Drawer::new(&map, &linear).unwrap();
        let (mut eo, mut et) = (Env::new(&map, other), Env::new(&map, trained));
        let mut compared = 0;
        for k in 0..5 {
            let spec = drawer.eval_episode(0, k).unwrap();
            eo.reset(&spec);
            et.reset(&spec);
            assert_ne!(eo.observation()[..20], et.observation()[..20]);
            for _ in 0..40 {
                let (a, b) = (via.act(eo.observation()), direct.act(et.observation()));
                assert!((a - b).abs() < 1e-4, "{name}: {a} vs {b}");
                compared += 1;
                if eo.step(b).done() | et.step(b).done() {
                    break;
                }
            }
        }
        assert!(compared > 50, "{compared}");
    }
    // A log policy in a log simulator of another body reads its gaps as from its own body.
    let q = Policy::load(dir.join("log.safetensors").to_str().unwrap(), &log).unwrap();
    let narrow = navtui::sim::SimConfig {
        agent_width: 8.0,
        ..log.clone()
    };
    let (mut via, mut direct) = (
        q.controller("v".into(), &narrow),
        q.controller("d".into(), &log),
    );
    let mut drawer = navtui::sim::Drawer::new(&map, &linear).unwrap();
    for k in 0..5 {
        let spec = drawer.eval_episode(0, k).unwrap();
        let (mut en, mut el) = (Env::new(&map, &narrow), Env::new(&map, &log));
        let (a, b) = (via.act(en.reset(&spec)), direct.act(el.reset(&spec)));
        assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        assert_ne!(en.observation()[..20], el.observation()[..20]);
    }
    set_refused(
        &dir,
        "sim.range_inputs",
        &["inverse"],
        "unknown variant `inverse`",
    );
    let e = navtui::config::Config::load_with_overrides(
        None,
        &[
            "sim.range_inputs=log_clearance".to_string(),
            "sim.max_range=10.5".to_string(), // past the front (10.03), short of a beam towards a corner (10.92)
        ],
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("needs sim.max_range above the body"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Copies a checkpoint with its embedded config rewritten (navtui's metadata is one JSON
/// string, `__metadata__.navtui`, in the safetensors header).
fn edit_checkpoint_config(from: &Path, to: &Path, edit: impl Fn(&str) -> String) {
    edit_checkpoint(from, to, "config", edit)
}

/// FNV-1a of a file's bytes.
fn fnv(path: &Path) -> u64 {
    std::fs::read(path)
        .unwrap()
        .iter()
        .fold(0xcbf2_9ce4_8422_2325, |h, b| {
            (h ^ u64::from(*b)).wrapping_mul(0x0000_0100_0000_01b3)
        })
}

#[test]
fn ddpg_runs_are_byte_identical_to_the_runs_before_td3() {
    // Checksums of the weights and the log of a 12-episode run (seed 7, small networks),
    // taken with navtui 9f7bc91, before TD3 and the egocentric observation existed.
    let dir = tmp("ddpg-checksum");
    let cfg = dir.join("small.toml");
    std::fs::write(
        &cfg,
        "[train]\nepisodes = 12\nselect_every = 0\ncheckpoint_every = 0\n\n[train.net]\n\
         obstacle = [16, 8]\ngoal = [16, 8]\ntrunk = [16, 16]\ncritic = [32, 16]\n",
    )
    .unwrap();
    let mut cases = vec![("f32", 0x7bb5_c8e9_6b7a_451c, 0x5d04_564e_884e_fee3)];
    if navtui::nn::amx::available_for_tests() {
        cases.push(("bf16", 0x29d8_f94f_8b6f_794c, 0xa8a6_95f2_87ad_c4ef));
    }
    for (precision, weights, log) in cases {
        let out = dir.join(precision);
        succeeds(
            Command::new(env!("CARGO_BIN_EXE_navtui"))
                .args(["train", "--no-ui", "--seed", "7", "--config"])
                .arg(&cfg)
                .args(["--set", &format!("train.precision={precision}"), "--out"])
                .arg(&out),
        );
        assert_eq!(
            fnv(&out.with_extension("safetensors")),
            weights,
            "{precision} weights"
        );
        assert_eq!(fnv(&out.with_extension("csv")), log, "{precision} log");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn small_td3(episodes: u64, precision: navtui::nn::Precision) -> Config {
    let mut c = small(episodes);
    c.train.algo = navtui::rl::ddpg::Algo::Td3;
    c.train.precision = precision;
    c
}

#[test]
fn td3_repeats_resumes_byte_identically_and_ignores_the_thread_count() {
    use navtui::nn::Precision;
    let mut precisions = vec![Precision::F32];
    if navtui::nn::amx::available_for_tests() {
        precisions.push(Precision::Bf16);
    }
    for p in precisions {
        let dir = tmp(&format!("td3-{p}"));
        let full = {
            let mut t = Trainer::new(small_td3(12, p), 8).unwrap();
            assert!(t.agent.twin.is_some());
            let out = Outputs {
                stem: dir.join("full"),
            };
            run(&mut t, &out, None, &AtomicBool::new(false), false).unwrap();
            t
        };
        let mut two = small_td3(12, p);
        two.train.parallel_update = true;
        let mut t2 = Trainer::new(two, 8).unwrap();
        while !t2.finished() {
            t2.run_episode().unwrap();
            if t2.selection_due() {
                t2.select(0.0).unwrap();
            }
        }
        same_state(&full, &t2);
        let out = Outputs {
            stem: dir.join("part"),
        };
        let mut t = Trainer::new(small_td3(12, p), 8).unwrap();
        run(&mut t, &out, Some(5), &AtomicBool::new(false), false).unwrap();
        let mut resumed = checkpoint::load(&out.checkpoint()).unwrap();
        same_state(&t, &resumed);
        run(&mut resumed, &out, None, &AtomicBool::new(false), false).unwrap();
        same_state(&full, &resumed);
        same_files(
            &dir,
            "full",
            "part",
            &["safetensors", "last.safetensors", "csv"],
            &format!("TD3 {p} resume"),
        );
        // TD3 is a different learner from DDPG on the same seed.
        let mut d = Trainer::new(small(12), 8).unwrap();
        run(
            &mut d,
            &Outputs {
                stem: dir.join("ddpg"),
            },
            None,
            &AtomicBool::new(false),
            false,
        )
        .unwrap();
        assert!(d.agent.critic_p != full.agent.critic_p);
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn a_generator_stage_trains_on_a_new_map_every_gen_every_episodes_and_resumes_identically() {
    let dir = tmp("gen-stage");
    let mut cfg = small(0);
    cfg.train.stages = vec![
        StageConfig {
            map: "env1".into(),
            episodes: 2,
        },
        StageConfig {
            map: "gen:mixed".into(),
            episodes: 6,
        },
    ];
    cfg.train.gen_every = 2;
    cfg.train.select_map = "gen:clutter".into();
    cfg.sim.max_steps = 60;
    let full = {
        let mut t = Trainer::new(cfg.clone(), 4).unwrap();
        let out = Outputs {
            stem: dir.join("full"),
        };
        run(&mut t, &out, None, &AtomicBool::new(false), false).unwrap();
        t
    };
    let csv = std::fs::read_to_string(dir.join("full.csv")).unwrap();
    let maps: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(2).unwrap())
        .collect();
    assert_eq!(&maps[..2], ["Env-1", "Env-1"]);
    assert!(
        maps[2..].iter().all(|m| m.starts_with("gen:mixed#")),
        "{maps:?}"
    );
    for pair in maps[2..].chunks(2) {
        assert_eq!(pair[0], pair[1], "one map for gen_every episodes");
    }
    assert!(
        maps[2] != maps[4] && maps[4] != maps[6],
        "a new map every 2 episodes: {maps:?}"
    );
    // Selection on a generator reports it by name.
    assert_eq!(full.last_selection.as_ref().unwrap().map, "gen:clutter");
    let out = Outputs {
        stem: dir.join("part"),
    };
    let mut t = Trainer::new(cfg, 4).unwrap();
    run(&mut t, &out, Some(5), &AtomicBool::new(false), false).unwrap();
    let mut resumed = checkpoint::load(&out.checkpoint()).unwrap();
    run(&mut resumed, &out, None, &AtomicBool::new(false), false).unwrap();
    same_state(&full, &resumed);
    assert!(
        std::fs::read(dir.join("full.csv")).unwrap()
            == std::fs::read(dir.join("part.csv")).unwrap()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The `map` column of a training log.
fn logged_maps(csv_path: &Path) -> Vec<String> {
    let csv = std::fs::read_to_string(csv_path).unwrap();
    csv.lines()
        .skip(1)
        .map(|l| navtui::csv::fields(l).unwrap()[2].to_string())
        .collect()
}

#[test]
fn the_parts_of_a_mixed_stage_take_turns_each_with_its_own_maps_and_resume_identically() {
    let dir = tmp("mixed-stage");
    let stage = |map: &str, episodes| StageConfig {
        map: map.into(),
        episodes,
    };
    let mut cfg = small(0);
    cfg.train.gen_every = 2;
    cfg.train.select_every = 0;
    cfg.train.ddpg.warmup = 60;
    cfg.sim.max_steps = 40;
    // The generator alone, for the maps its part of a mixed stage must see.
    let mut alone = cfg.clone();
    alone.train.stages = vec![stage("env4", 1), stage("gen:mixed", 4)];
    let (_, out) = train_into(&dir, alone, 4, "alone", None);
    let gen_maps = logged_maps(&out.csv())[1..].to_vec();
    assert!(gen_maps[0] == gen_maps[1] && gen_maps[1] != gen_maps[2]);

    cfg.train.stages = vec![stage("env4", 1), stage(" gen:mixed + env1 ", 8)];
    let (whole, out) = train_into(&dir, cfg.clone(), 4, "whole", None);
    let maps = logged_maps(&out.csv());
    assert_eq!(maps[0], "Env-4");
    // Turns in the order named; the generator counts its own episodes for gen_every (its
    // maps are the ones it draws alone, two episodes each), and Env-1 its own starts.
    let (gen_part, env1): (Vec<_>, Vec<_>) = maps[1..].chunks(2).map(|t| (&t[0], &t[1])).unzip();
    assert!(env1.iter().all(|m| *m == "Env-1"), "{maps:?}");
    assert_eq!(gen_part, gen_maps.iter().collect::<Vec<_>>(), "{maps:?}");
    // Stopped inside the mixed stage, between turns, the resumed run is the same run.
    assert!(whole.updates > 100);
    // What the session shows and charts a stage under: its parts, not the map of the moment.
    assert_eq!(whole.stage_name(0), "Env-4");
    assert_eq!(whole.stage_name(1), "gen:mixed+Env-1");
    resumes_into(&dir, cfg.clone(), 4, (&whole, "whole"), "part");

    // The schedule that keeps Env-2 in its last stage, by name.
    let mut rehearse = small(10);
    rehearse.train.select_every = 0;
    rehearse.sim.max_steps = 30;
    rehearse.train.schedule = navtui::rl::config::Schedule::Rehearse;
    let (_, out) = train_into(&dir, rehearse, 4, "rehearse", None);
    let maps = logged_maps(&out.csv());
    assert_eq!(
        &maps[..7],
        [
            "Env-1", "Env-1", "Env-1", "Env-2", "Env-2", "Env-2", "Env-2"
        ]
    );
    assert!(maps[7].starts_with("gen:mixed#") && maps[9].starts_with("gen:mixed#"));
    assert_eq!(maps[8], "Env-2");

    // A part named twice, or one that does not resolve, is refused by the stage's place.
    for (map, why) in [
        (
            "env1+gen:mixed+env1",
            "train.stages[1].map: `env1+gen:mixed+env1` names Env-1 twice",
        ),
        ("gen:clutter + gen:clutter", "names gen:clutter twice"),
        ("env1+nope", "train.stages[1].map: nope: no such map file"),
        (
            "env1+",
            "train.stages[1].map: `env1+` has an empty part around a `+`",
        ),
    ] {
        let mut c = cfg.clone();
        c.train.stages[1].map = map.into();
        let e = Trainer::new(c, 4).err().expect("refused").to_string();
        assert!(e.contains(why), "{map}: {e}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_fork_from_a_stages_end_is_the_run_its_config_makes_and_records_where_it_branched() {
    let dir = tmp("fork");
    let mut cfg = small(10);
    // Env-1 3, Env-2 3, then the generated maps 4 (generalize) or Env-2 with them (rehearse).
    cfg.train.schedule = navtui::rl::config::Schedule::Generalize;
    cfg.train.stage_checkpoints = true;
    cfg.train.select_every = 2;
    cfg.train.select_episodes = 3;
    cfg.train.ddpg.warmup = 60;
    cfg.sim.max_steps = 40;
    let conf = dir.join("cfg.toml");
    std::fs::write(&conf, cfg.to_toml()).unwrap();
    let at = |stem: &str| dir.join(stem).to_str().unwrap().to_string();
    let (conf, parent, ep6) = (
        conf.to_str().unwrap().to_string(),
        at("parent"),
        at("parent.ep6.ckpt.safetensors"),
    );
    let train = |args: &[&str]| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_navtui"));
        c.args(["train", "--no-ui"]).args(args);
        c
    };
    succeeds(&mut train(&[
        "--config", &conf, "--seed", "4", "--out", &parent,
    ]));
    // Each stage's end but the run's own (its checkpoint is the usual one).
    for (e, kept) in [(3, true), (6, true), (10, false)] {
        let p = dir.join(format!("parent.ep{e}.ckpt.safetensors"));
        assert_eq!(p.exists(), kept, "{}", p.display());
    }
    let rehearse = ["--set", "train.schedule=rehearse"];
    let whole = at("whole");
    succeeds(train(&["--config", &conf, "--seed", "4", "--out", &whole]).args(rehearse));
    // Branched where the schedules part, stopped inside the fork and resumed: the run that
    // rehearse trains from the start, byte for byte.
    let fork = at("fork");
    succeeds(train(&["--fork", &ep6, "--out", &fork, "--stop-after", "2"]).args(rehearse));
    succeeds(&mut train(&[
        "--resume",
        &format!("{fork}.ckpt.safetensors"),
    ]));
    same_files(
        &dir,
        "whole",
        "fork",
        &[
            "safetensors",
            "last.safetensors",
            "csv",
            "selections.csv",
            "config.toml",
        ],
        "fork",
    );
    // Not the parent's run: rehearse's last stage trained otherwise.
    assert!(
        std::fs::read(dir.join("parent.last.safetensors")).unwrap()
            != std::fs::read(dir.join("fork.last.safetensors")).unwrap()
    );
    // Its policy files say where it branched and what changed; the whole run's say nothing.
    for stem in ["fork", "fork.last"] {
        let meta =
            navtui::policy::PolicyMeta::read(&dir.join(format!("{stem}.safetensors"))).unwrap();
        assert_eq!(
            meta.forks,
            [navtui::rl::fork::Fork {
                from: ep6.clone(),
                episode: 6,
                changes: vec!["train.schedule: \"generalize\" → \"rehearse\"".into()],
            }]
        );
    }
    let text = std::fs::read_to_string(dir.join("whole.toml")).unwrap();
    assert!(!text.contains("forks"), "{text}");
    // A fork of a fork (from its own checkpoint, mid-stage) keeps both branch points.
    let (one, two) = (at("one"), at("two"));
    let ep3 = at("parent.ep3.ckpt.safetensors");
    succeeds(&mut train(&[
        "--fork",
        &ep3,
        "--out",
        &one,
        "--stop-after",
        "1",
        "--set",
        "train.ddpg.gamma=0.8",
    ]));
    succeeds(&mut train(&[
        "--fork",
        &format!("{one}.ckpt.safetensors"),
        "--out",
        &two,
        "--set",
        "sim.reward.r_reach=5",
    ]));
    let meta = navtui::policy::PolicyMeta::read(&dir.join("two.last.safetensors")).unwrap();
    let got: Vec<_> = meta
        .forks
        .iter()
        .map(|f| (f.from.as_str(), f.episode))
        .collect();
    let one_ckpt = format!("{one}.ckpt.safetensors");
    assert_eq!(got, [(ep3.as_str(), 3), (one_ckpt.as_str(), 4)]);
    assert_eq!(meta.forks[1].changes, ["sim.reward.r_reach: 1.0 → 5.0"]);
    assert_eq!(meta.config.train.ddpg.gamma, 0.8);
    assert_eq!(meta.forks[0].changes, ["train.ddpg.gamma: 0.9 → 0.8"]);

    // A fork that changes the selection's set chooses afresh: its best is its own.
    let sel = at("sel");
    succeeds(train(&["--fork", &ep6, "--out", &sel]).args(["--set", "train.select_episodes=2"]));
    let meta = navtui::policy::PolicyMeta::read(&dir.join("sel.safetensors")).unwrap();
    let taken = meta.evaluation.unwrap();
    assert!(taken.episodes == 2 && taken.at_episode > 6, "{taken:?}");

    // What it refuses, each before anything is written.
    let lonely = at("lonely.ep3.ckpt.safetensors");
    std::fs::copy(dir.join("parent.ep3.ckpt.safetensors"), &lonely).unwrap();
    let short = at("short.ep6.ckpt.safetensors");
    std::fs::copy(&ep6, &short).unwrap();
    let log = std::fs::read_to_string(dir.join("parent.csv")).unwrap();
    let head: Vec<&str> = log.lines().take(4).collect();
    std::fs::write(dir.join("short.csv"), head.join("\n") + "\n").unwrap();
    let (x, done) = (at("x"), format!("{parent}.ckpt.safetensors"));
    let respelled = format!("{}/./parent", dir.display());
    for (args, why) in [
        (
            &["--fork", &ep6, "--out", &x, "--set", "sim.beams=10"][..],
            "sim.beams is 20 in the checkpoint's run and 10 in the fork's",
        ),
        (
            &["--fork", &ep6, "--out", &x, "--set", "train.episodes=12"][..],
            "train.episodes is 10",
        ),
        (
            &[
                "--fork",
                &ep6,
                "--out",
                &x,
                "--set",
                "train.stages=[{map=\"env2\",episodes=10}]",
            ][..],
            "stage 1 was 3 episodes on env1",
        ),
        (
            &["--fork", &ep6, "--out", &x, "--seed", "5"][..],
            "drop --resume, --experiment, --seed",
        ),
        (&["--fork", &ep6][..], "give its --out stem"),
        (
            &["--fork", &ep6, "--out", &parent][..],
            "that is the run forked from",
        ),
        (
            &["--fork", &done, "--out", &x][..],
            "has trained all its 10 episodes",
        ),
        (
            &["--fork", &ep6, "--out", &whole][..],
            "a run with this stem exists",
        ),
        (
            &["--fork", &lonely, "--out", &x][..],
            "lonely.csv: the forked run's training log",
        ),
        (
            &["--fork", &conf, "--out", &x][..],
            "a checkpoint's name ends in .ckpt.safetensors",
        ),
        (
            &["--fork", &ep6, "--out", &respelled, "--force"][..],
            "that is the run forked from",
        ),
        (
            &["--fork", &ep6, "--out", &at("x.ep3")][..],
            "a stem ending in .ep and digits names the stage checkpoints of run",
        ),
        (
            &["--fork", &short, "--out", &x][..],
            "short.csv: the forked run's training log has 3 episodes, the checkpoint 6",
        ),
        (
            &[
                "--fork",
                &ep6,
                "--out",
                &x,
                "--set",
                "train.ddpg.aux_clearance=1",
            ][..],
            "train.ddpg.aux_clearance is 0.0 in the checkpoint's run",
        ),
        (&["--resume", &ep6][..], "a stage's checkpoint of the run"),
    ] {
        let out = train(args).output().unwrap();
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(why), "{args:?}: {err}");
        assert!(
            !dir.join("x.csv").exists() && !dir.join("x.config.toml").exists(),
            "{args:?}"
        );
    }
    // A resume whose log is missing writes nothing either (not even the run's config).
    let bare = at("bare.ckpt.safetensors");
    std::fs::copy(&ep6, &bare).unwrap();
    let out = train(&["--resume", &bare]).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bare.csv: the run's log is needed to resume"),
        "{err}"
    );
    assert!(!dir.join("bare.config.toml").exists() && !dir.join("bare.csv").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn experiment_5_trains_saves_resumes_byte_identically_and_evaluates() {
    let dir = tmp("exp5");
    let cfg = dir.join("cfg.toml");
    // The recipe's own selection size (a file setting another would be refused).
    let mut small = small(8);
    small.train.select_episodes = Config::default().train.select_episodes;
    std::fs::write(&cfg, small.to_toml()).unwrap();
    let bin = env!("CARGO_BIN_EXE_navtui");
    let train = |extra: &[&str]| {
        succeeds(Command::new(bin).arg("train").arg("--no-ui").args(extra));
    };
    let c = cfg.to_str().unwrap();
    let (a, b) = (dir.join("a"), dir.join("b"));
    let base = ["--experiment", "5", "--seed", "2", "--config", c, "--out"];
    train(&[&base[..], &[a.to_str().unwrap()]].concat());
    train(&[&base[..], &[b.to_str().unwrap(), "--stop-after", "3"]].concat());
    train(&["--resume", dir.join("b.ckpt.safetensors").to_str().unwrap()]);
    for ext in [".safetensors", ".last.safetensors", ".csv"] {
        let (x, y) = (dir.join(format!("a{ext}")), dir.join(format!("b{ext}")));
        assert!(
            std::fs::read(&x).unwrap() == std::fs::read(&y).unwrap(),
            "{ext} differs"
        );
    }
    // The recipe is what the policy records (and what loading it checks).
    let meta = std::fs::read_to_string(dir.join("a.toml")).unwrap();
    let meta: toml::Table = meta.parse().unwrap();
    for want in navtui::config::RECIPE {
        let (key, value) = want.split_once('=').unwrap();
        let mut at = &meta["config"];
        for part in key.split('.') {
            at = &at[part];
        }
        let value: toml::Value = format!("v = {value}")
            .parse::<toml::Table>()
            .map_or_else(|_| value.into(), |t| t["v"].clone());
        assert_eq!(at, &value, "{want} in the policy's config");
    }
    let out = succeeds(
        Command::new(bin)
            .args([
                "eval",
                "--no-ui",
                "--episodes",
                "5",
                "--map",
                "all",
                "--json",
                "--policy",
            ])
            .arg(dir.join("a.safetensors")),
    );
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(doc["maps"].as_array().unwrap().len(), 5);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_selection_set_of_several_maps_scores_the_mean_of_its_parts() {
    use navtui::eval::evaluate_source;
    use navtui::mapgen::MapSource;
    let dir = tmp("select-parts");
    let mut cfg = small(4);
    cfg.train.select_map = "env1 + gen:clutter".into();
    cfg.sim.max_steps = 80;
    let mut t = Trainer::new(cfg.clone(), 3).unwrap();
    let out = Outputs {
        stem: dir.join("run"),
    };
    run(&mut t, &out, None, &AtomicBool::new(false), false).unwrap();
    let rep = t.last_selection.clone().unwrap();
    assert_eq!(rep.map, "env1 + gen:clutter");
    // The selections log: each part's row, then the set's, best marked on all three.
    let log = std::fs::read_to_string(out.selections()).unwrap();
    let rows: Vec<Vec<&str>> = log.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(
        log.lines().next().unwrap(),
        navtui::rl::run::SELECTIONS_HEADER
    );
    assert_eq!(rows.len(), 4, "{log}");
    let names: Vec<&str> = rows[1..].iter().map(|r| r[1]).collect();
    assert_eq!(names, ["Env-1", "gen:clutter", "env1 + gen:clutter"]);
    let col = |r: &[&str], i: usize| r[i].parse::<f64>().unwrap();
    assert_eq!(col(&rows[3], 4), rep.success);
    assert_eq!(col(&rows[3], 2), 16.0);
    assert!(
        rows[1..]
            .iter()
            .all(|r| r[0] == "4" && r[3] == "1000" && r[7] == "1")
    );
    assert_eq!(rep.episodes, 2 * cfg.train.select_episodes);
    let ctrl = t.controller();
    let parts: Vec<_> = ["env1", "gen:clutter"]
        .iter()
        .map(|m| {
            let src = MapSource::resolve(m).unwrap();
            let seed = cfg.train.select_seed;
            evaluate_source(&src, &cfg.sim, &ctrl, 8, seed, None, &|_| {}).unwrap()
        })
        .collect();
    for (row, part) in rows[1..3].iter().zip(&parts) {
        assert_eq!(col(row, 4), part.success);
        assert_eq!(col(row, 5), part.collision);
        assert_eq!(col(row, 6), part.timeout);
    }
    for (what, got, a, b) in [
        ("success", rep.success, parts[0].success, parts[1].success),
        (
            "collision",
            rep.collision,
            parts[0].collision,
            parts[1].collision,
        ),
        ("timeout", rep.timeout, parts[0].timeout, parts[1].timeout),
        (
            "return",
            rep.mean_return,
            parts[0].mean_return,
            parts[1].mean_return,
        ),
    ] {
        assert!(
            (got - (a + b) / 2.0).abs() < 1e-12,
            "{what}: {got} vs {a}, {b}"
        );
    }
    assert!((rep.success + rep.collision + rep.timeout - 1.0).abs() < 1e-12);
    // Not a mean of equal numbers: the parts differ.
    assert!(parts[0].collision != parts[1].collision, "{parts:?}");
    for (bad, why) in [
        ("env1++env2", "has an empty part around a `+`"),
        ("env1+nope", "nope: no such map file"),
    ] {
        let mut c = cfg.clone();
        c.train.select_map = bad.into();
        let e = Trainer::new(c, 3).err().expect("refused").to_string();
        assert!(e.contains(why), "{bad}: {e}");
    }
    // A map file with a `+` in its name is one map, not two.
    std::fs::create_dir_all(&dir).unwrap();
    let plus = dir.join("a+b.toml");
    std::fs::copy("maps/env1.toml", &plus).unwrap();
    let mut c = cfg.clone();
    c.train.select_map = plus.to_str().unwrap().into();
    assert!(Trainer::new(c, 3).is_ok());
    let mut c = cfg.clone();
    c.train.select_map = " ".into();
    let e = Trainer::new(c, 3).err().expect("refused").to_string();
    assert!(e.contains("train.select_map is empty"), "{e}");
    let mut c = cfg.clone();
    c.train.select_map = vec!["env1"; 17].join("+");
    let e = Trainer::new(c, 3).err().expect("refused").to_string();
    assert!(e.contains("17 maps joined by `+`, at most 16"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_map_named_with_a_comma_is_one_quoted_field_in_the_logs_and_the_curves_read_it() {
    let dir = tmp("comma");
    std::fs::create_dir_all(&dir).unwrap();
    let map = dir.join("room.toml");
    let text = std::fs::read_to_string("maps/env1.toml").unwrap();
    let renamed = text.replacen("name = \"Env-1\"", "name = \"Room, \\\"big\\\"\"", 1);
    assert_ne!(text, renamed);
    std::fs::write(&map, renamed).unwrap();
    let mut cfg = small(6);
    cfg.train.stages = vec![navtui::rl::config::StageConfig {
        map: map.to_str().unwrap().into(),
        episodes: 6,
    }];
    cfg.train.select_map = format!("env1+{}", map.display());
    cfg.train.select_episodes = 4;
    cfg.sim.max_steps = 60;
    let (whole, out) = train_into(&dir, cfg.clone(), 5, "whole", None);
    let csv = std::fs::read_to_string(out.csv()).unwrap();
    let row = csv.lines().nth(1).unwrap();
    assert!(row.starts_with("0,0,\"Room, \"\"big\"\"\","), "{row}");
    let fields = navtui::csv::fields(row).unwrap();
    assert_eq!(
        fields.len(),
        navtui::rl::train::CSV_HEADER.split(',').count()
    );
    assert_eq!(fields[2], "Room, \"big\"");
    let sel = std::fs::read_to_string(out.selections()).unwrap();
    let parts: Vec<_> = sel
        .lines()
        .skip(1)
        .map(|l| navtui::csv::fields(l).unwrap())
        .collect();
    assert_eq!(parts[1][1], "Room, \"big\"", "{sel}");
    assert!(parts.iter().all(|r| r.len() == 8), "{sel}");
    // The curves read the outcomes from the right column.
    let curve = navtui::report::success_curve(&csv, 3).unwrap();
    let reached = csv.lines().skip(1).take(1).any(|l| l.contains(",reach,"));
    assert_eq!(curve[0].1, if reached { 1.0 } else { 0.0 });
    // And a resume reads them back too (the rolling success it shows).
    let (part, out) = train_into(&dir, cfg, 5, "part", Some(3));
    assert_eq!((part.episode, whole.episode), (3, 6));
    let resumed = checkpoint::load(&out.checkpoint()).unwrap();
    let log = navtui::rl::run::RunLog::open(&resumed, out).unwrap();
    let want: Vec<String> = csv
        .lines()
        .skip(1)
        .take(3)
        .map(|l| navtui::csv::fields(l).unwrap()[5].to_string())
        .collect();
    let got: Vec<String> = log
        .outcomes
        .iter()
        .map(|e| format!("{e:?}").to_lowercase())
        .collect();
    assert!(
        want.iter().any(|o| o != "timeout"),
        "{want:?}: the test needs an ending"
    );
    assert_eq!(got, want);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Trains `c` to `stop` episodes under `stem`, resumes it from its checkpoint to the end, and
/// checks it is `whole` (trained without a stop under `whole_stem`), state and files.
fn resumes_into(dir: &Path, c: Config, seed: u64, whole: (&Trainer, &str), stem: &str) {
    let (part, out) = train_into(dir, c, seed, stem, Some(3));
    let mut resumed = checkpoint::load(&out.checkpoint()).unwrap();
    same_state(&part, &resumed);
    run(&mut resumed, &out, None, &AtomicBool::new(false), false).unwrap();
    same_state(whole.0, &resumed);
    same_files(dir, whole.1, stem, &["safetensors", "csv"], stem);
}

/// The policy metadata `dir/ON.toml` holds the line `set`, and `dir/OFF.toml` (a run at the
/// paper's value) does not mention `key` at all.
fn written_only_when_on(dir: &Path, (on, set): (&str, &str), (off, key): (&str, &str)) {
    let meta = |stem: &str| std::fs::read_to_string(dir.join(format!("{stem}.toml"))).unwrap();
    let m = meta(on);
    assert!(m.contains(set), "{on}.toml lacks `{set}`: {m}");
    let m = meta(off);
    assert!(!m.contains(key), "{off}.toml mentions `{key}`: {m}");
}

/// `navtui train --no-ui --episodes 1 --set SET --out dir/STEM`.
fn train_one_with(dir: &Path, set: &str, stem: &str) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_navtui"))
        .args(["train", "--no-ui", "--episodes", "1", "--set", set, "--out"])
        .arg(dir.join(stem))
        .output()
        .unwrap()
}

/// `navtui train --set KEY=V` refuses each of `bad` before training, saying `why`.
fn set_refused(dir: &Path, key: &str, bad: &[&str], why: &str) {
    for v in bad {
        let o = train_one_with(dir, &format!("{key}={v}"), "bad");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(why), "{key}={v}: {err}");
    }
}

#[test]
fn an_n_step_run_learns_from_n_step_returns_and_resumes_byte_identically() {
    let dir = tmp("nstep");
    let cfg = |n: usize| {
        let mut c = small(8);
        c.train.ddpg.n_step = n;
        c.train.ddpg.warmup = 40;
        c
    };
    let train = |c: Config, stem: &str, stop: Option<u64>| train_into(&dir, c, 5, stem, stop);
    let (one, _) = train(cfg(1), "one", None);
    let (full, _) = train(cfg(3), "full", None);
    // The same episodes' steps reach the memory as different transitions.
    assert!(one.replay.rew != full.replay.rew);
    assert!(one.agent.critic_p != full.agent.critic_p);
    // A resume is byte-identical, for DDPG and TD3 (the same γ^n in both targets).
    let td3 = || {
        let mut c = cfg(3);
        c.train.algo = navtui::rl::ddpg::Algo::Td3;
        c
    };
    let (full_td3, _) = train(td3(), "full-td3", None);
    resumes_into(&dir, cfg(3), 5, (&full, "full"), "part");
    resumes_into(&dir, td3(), 5, (&full_td3, "full-td3"), "part-td3");
    // The policy records it; the paper's 1 is not written at all.
    written_only_when_on(&dir, ("full", "n_step = 3"), ("one", "n_step"));
    // Out of range: a clear refusal before training.
    set_refused(
        &dir,
        "train.ddpg.n_step",
        &["0", "65"],
        "train.ddpg.n_step must be between 1 and 64",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_falling_actor_rate_ends_at_its_final_value_and_resumes_byte_identically() {
    let dir = tmp("actor-lr-final");
    let cfg = |last: f64| {
        let mut c = small(6);
        c.train.ddpg.actor_lr = 1e-3;
        c.train.ddpg.actor_lr_final = last;
        c.train.ddpg.warmup = 40;
        c
    };
    let train = |c: Config, stem: &str, stop: Option<u64>| train_into(&dir, c, 5, stem, stop);
    let (off, _) = train(cfg(0.0), "off", None);
    // A final rate equal to the first is the constant rate, byte for byte.
    let (level, _) = train(cfg(1e-3), "level", None);
    same_state(&off, &level);
    let (fall, _) = train(cfg(1e-4), "fall", None);
    assert!(fall.updates > 0 && fall.agent.actor_p != off.agent.actor_p);
    // The last episode trained at the final rate; the constant run never left its own.
    assert!(
        (fall.agent.actor_adam.lr - 1e-4).abs() < 1e-9,
        "{}",
        fall.agent.actor_adam.lr
    );
    assert_eq!(off.agent.actor_adam.lr, 1e-3);
    // Half way the rate is the run's, not a stage's: episode 2 of 6 (Env-1's last) is 2/5 of
    // the way, 6.4e-4; and the actor is still learning after it, so a resume that lost the
    // rate would show.
    let (half, _) = train(cfg(1e-4), "half", Some(3));
    let want = 1e-3 + (1e-4 - 1e-3) * 0.4;
    assert!(
        (half.agent.actor_adam.lr - want).abs() < 1e-9,
        "{}",
        half.agent.actor_adam.lr
    );
    assert!(half.updates > 0 && half.updates < fall.updates);
    // A checkpoint keeps no rate: the resumed run sets it from the episode, as the whole one
    // did; TD3's actor, which steps every second update, too.
    resumes_into(&dir, cfg(1e-4), 5, (&fall, "fall"), "part");
    let td3 = || {
        let mut c = cfg(1e-4);
        c.train.algo = navtui::rl::ddpg::Algo::Td3;
        c
    };
    let (fall_td3, _) = train(td3(), "fall-td3", None);
    resumes_into(&dir, td3(), 5, (&fall_td3, "fall-td3"), "part-td3");
    written_only_when_on(
        &dir,
        ("fall", "actor_lr_final = 0.0001"),
        ("off", "actor_lr_final"),
    );
    set_refused(
        &dir,
        "train.ddpg.actor_lr_final",
        &["-1e-5", "2", "nan", "inf", "1e-12"],
        "train.ddpg.actor_lr_final must be 0 (off) or in [1e-9, 1]",
    );
    // And a value in range reaches the run from the command line.
    let o = train_one_with(&dir, "train.ddpg.actor_lr_final=3e-6", "cli");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    written_only_when_on(
        &dir,
        ("cli", "actor_lr_final = 0.000003"),
        ("off", "actor_lr_final"),
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn updates_per_step_takes_that_many_updates_each_step_and_resumes_byte_identically() {
    let dir = tmp("updates-per-step");
    let cfg = |k: usize| {
        let mut c = small(6);
        c.train.ddpg.updates_per_step = k;
        c.train.ddpg.warmup = 40;
        c
    };
    let train = |c: Config, stem: &str, stop: Option<u64>| train_into(&dir, c, 5, stem, stop);
    let (one, _) = train(cfg(1), "one", None);
    let (two, _) = train(cfg(2), "two", None);
    // Every step from the one that fills the memory to `warmup` takes k updates.
    for (t, k) in [(&one, 1), (&two, 2)] {
        assert!(t.total_steps > 40 && t.replay.len as u64 == t.total_steps);
        assert_eq!(t.updates, k * (t.total_steps - 40 + 1), "k = {k}");
    }
    assert!(one.agent.critic_p != two.agent.critic_p);
    // A resume is the same run, for DDPG and TD3 (whose actor steps every second update,
    // counted over updates, not steps).
    let td3 = || {
        let mut c = cfg(3);
        c.train.algo = navtui::rl::ddpg::Algo::Td3;
        c
    };
    let (two_td3, _) = train(td3(), "two-td3", None);
    resumes_into(&dir, cfg(2), 5, (&two, "two"), "part");
    resumes_into(&dir, td3(), 5, (&two_td3, "two-td3"), "part-td3");
    // The policy records it; the paper's 1 is not written at all.
    written_only_when_on(
        &dir,
        ("two", "updates_per_step = 2"),
        ("one", "updates_per_step"),
    );
    // Out of range: a clear refusal before training.
    set_refused(
        &dir,
        "train.ddpg.updates_per_step",
        &["0", "17"],
        "train.ddpg.updates_per_step must be between 1 and 16",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_averaged_actor_is_what_the_run_selects_and_writes_and_training_is_unchanged() {
    let dir = tmp("actor-average");
    let cfg = |rate: f64| {
        let mut c = small(6);
        c.train.actor_average = rate;
        c.train.ddpg.warmup = 40;
        c
    };
    let train = |c: Config, stem: &str| train_into(&dir, c, 5, stem, None);
    let params = |stem: &str| {
        let p = dir.join(format!("{stem}.safetensors"));
        navtui::policy::Policy::load(p.to_str().unwrap(), &Config::default().sim)
            .unwrap()
            .params
    };
    let (off, _) = train(cfg(0.0), "off");
    let (avg, _) = train(cfg(0.05), "avg");
    // The same training: the online networks and the memory are those of the run without it.
    assert!(off.actor_avg.is_none());
    assert!(avg.agent.actor_p == off.agent.actor_p && avg.agent.critic_p == off.agent.critic_p);
    assert!(avg.replay == off.replay);
    // What it writes and selects is the average, which lags the online actor.
    let a = avg.actor_avg.as_ref().unwrap();
    assert!(*a != avg.agent.actor_p);
    assert_eq!(params("avg.last"), *a);
    assert_eq!(params("off.last"), off.agent.actor_p);
    assert!(
        avg.best.is_some()
            && avg.best.as_ref().unwrap().params != off.best.as_ref().unwrap().params
    );
    // Update by update, exactly: from the initial actor, a ← r·p + (1 − r)·a after each
    // update (not each step), and the controller that selection scores acts with it.
    let mut t = Trainer::new(cfg(0.25), 5).unwrap();
    let mut want = t.agent.actor_p.clone();
    while t.updates < 3 {
        let before = t.updates;
        t.step().unwrap();
        assert!(t.updates <= before + 1);
        if t.updates > before {
            for (a, &p) in want.iter_mut().zip(&t.agent.actor_p) {
                *a = p * 0.25 + *a * 0.75;
            }
        }
        assert_eq!(
            t.actor_avg.as_ref(),
            Some(&want),
            "after update {}",
            t.updates
        );
    }
    assert!(want != t.agent.actor_p);
    use navtui::controller::Controller;
    let obs = vec![0.5f32; t.cfg.sim.obs_len()];
    let of = |params: &[f32]| {
        navtui::policy::PolicyController::new("x".into(), t.agent.actor.clone(), params.to_vec())
            .act(&obs)
    };
    let shown = t.controller().act(&obs);
    assert!(
        shown == of(&want) && shown != of(&t.agent.actor_p),
        "{shown}"
    );
    // At rate 1 the average is the online actor after every update: the run selects and
    // writes what the run without it does.
    let (one, _) = train(cfg(1.0), "one");
    assert_eq!(one.actor_avg.as_ref(), Some(&one.agent.actor_p));
    assert_eq!(params("one"), params("off"));
    assert_eq!(params("one.last"), params("off.last"));
    // A resume restores the average with the rest.
    resumes_into(&dir, cfg(0.05), 5, (&avg, "avg"), "avg-part");
    // A checkpoint whose embedded config was edited to drop the average says so (rather than
    // failing the checksum as damage).
    let ckpt = dir.join("avg.ckpt.safetensors");
    let edited = dir.join("edited.ckpt.safetensors");
    edit_checkpoint_config(&ckpt, &edited, |c| c.replace("actor_average = 0.05\n", ""));
    let Err(e) = navtui::rl::checkpoint::load(&edited) else {
        panic!("an edited checkpoint loaded")
    };
    let e = e.to_string();
    assert!(
        e.contains("holds an averaged actor (`actor.average`), but its embedded config has"),
        "{e}"
    );
    // The policy records it; the paper's 0 is not written at all.
    written_only_when_on(
        &dir,
        ("avg", "actor_average = 0.05"),
        ("off", "actor_average"),
    );
    set_refused(
        &dir,
        "train.actor_average",
        &["-0.1", "1.5", "nan", "1e-7"],
        "train.actor_average must be 0 (off) or in [1e-6, 1]",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_layer_normalised_critic_trains_repeats_on_two_threads_and_resumes_byte_identically() {
    let dir = tmp("critic-norm");
    let cfg = |norm: navtui::nn::CriticNorm, bf16: bool, parallel: bool| {
        let mut c = if bf16 { small_bf16(6) } else { small(6) };
        c.train.net.critic_norm = norm;
        c.train.parallel_update = parallel;
        c
    };
    let train = |c: Config, stem: &str, stop: Option<u64>| train_into(&dir, c, 4, stem, stop);
    use navtui::nn::CriticNorm::{Layer, None as Plain};
    let bf16 = navtui::nn::amx::available_for_tests();
    for (b, stem) in [(false, "normed"), (true, "normed-bf16")] {
        if b && !bf16 {
            continue;
        }
        let (whole, _) = train(cfg(Layer, b, false), stem, None);
        // As many parameters (the normalisation has none), a different critic.
        let (plain, _) = train(cfg(Plain, b, false), &format!("plain-{stem}"), None);
        assert_eq!(plain.agent.critic_p.len(), whole.agent.critic_p.len());
        assert!(plain.agent.critic_p != whole.agent.critic_p);
        // Two threads: the same bits (the bf16 path steps the critic's layers on the
        // other thread beside the backward below them).
        let (two, _) = train(cfg(Layer, b, true), &format!("{stem}-two"), None);
        same_state(&whole, &two);
        let part_stem = format!("{stem}-part");
        let (part, out) = train(cfg(Layer, b, false), &part_stem, Some(3));
        let mut resumed = checkpoint::load(&out.checkpoint()).unwrap();
        same_state(&part, &resumed);
        run(&mut resumed, &out, None, &AtomicBool::new(false), false).unwrap();
        same_state(&whole, &resumed);
        same_files(&dir, stem, &part_stem, &["safetensors", "csv"], "resume");
    }
    // Written to the run's config only when on.
    written_only_when_on(
        &dir,
        ("normed", "critic_norm = \"layer\""),
        ("plain-normed", "critic_norm"),
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_actor_reading_past_scans_trains_resumes_and_its_policy_remembers_as_the_trainer_did() {
    use navtui::memory::ScanMemory;
    use navtui::sim::Env;
    let dir = tmp("past-scans");
    let mut cfg = small(6);
    cfg.train.net.past_scans = 2;
    cfg.train.net.past_stride = 3;
    let train = |c: Config, stem: &str, stop: Option<u64>| train_into(&dir, c, 4, stem, stop);
    let (whole, _) = train(cfg.clone(), "past", None);
    // The critic reads the scans too: 2 × 20 inputs more in its first layer.
    let (plain, _) = train(small(6), "plain", None);
    let first = cfg.train.net.critic[0];
    assert_eq!(
        whole.agent.critic_p.len() - plain.agent.critic_p.len(),
        40 * first
    );
    assert_eq!(whole.replay.obs_len, 23 + 40);
    // Two threads, and a resume: the same bits.
    let mut two = cfg.clone();
    two.train.parallel_update = true;
    same_state(&whole, &train(two, "past-two", None).0);
    let (part, out) = train(cfg.clone(), "past-part", Some(3));
    let mut resumed = checkpoint::load(&out.checkpoint()).unwrap();
    same_state(&part, &resumed);
    run(&mut resumed, &out, None, &AtomicBool::new(false), false).unwrap();
    same_state(&whole, &resumed);
    same_files(&dir, "past", "past-part", &["safetensors", "csv"], "resume");
    // Recorded (only when on), and the policy's controller keeps the same memory the trainer
    // does: started at the episode's first observation, pushed after each step, forgotten
    // at the next episode.
    let meta = std::fs::read_to_string(dir.join("past.toml")).unwrap();
    assert!(meta.contains("past_scans = 2") && meta.contains("past_stride = 3"));
    let plain_meta = std::fs::read_to_string(dir.join("plain.toml")).unwrap();
    assert!(!plain_meta.contains("past_scans") && !plain_meta.contains("past_stride"));
    let path = dir.join("past.safetensors");
    let p = Policy::load(path.to_str().unwrap(), &cfg.sim).unwrap();
    let mut ctrl = p.controller("p".into(), &cfg.sim);
    let map = navtui::map::Map::resolve("env2").unwrap();
    let mut drawer = navtui::sim::Drawer::new(&map, &cfg.sim).unwrap();
    let mut env = Env::new(&map, &cfg.sim);
    let mut memory = ScanMemory::new(20, 2, 3);
    let mut c = p.net.cache(1);
    let mut differs = false;
    for k in 0..3 {
        let spec = drawer.eval_episode(0, k).unwrap();
        memory.start(env.reset(&spec));
        ctrl.begin(&env);
        for _ in 0..30 {
            let want = f64::from(p.net.forward(&p.params, memory.input(), 1, &mut c)[0]);
            let got = ctrl.act(env.observation());
            assert_eq!(got, want);
            // The scans matter: the observation alone, as at a start, acts otherwise.
            let mut alone = ScanMemory::new(20, 2, 3);
            let fresh = p
                .net
                .forward(&p.params, alone.start(env.observation()), 1, &mut c)[0];
            differs |= f64::from(fresh) != want;
            if env.step(got).done() {
                break;
            }
            memory.push(env.observation());
        }
    }
    assert!(differs, "the earlier scans never changed an action");
    // A file whose network sizes and config disagree on the memory is not one run's.
    std::fs::write(
        dir.join("past.toml"),
        meta.replacen("past_stride = 3", "past_stride = 2", 1),
    )
    .unwrap();
    let e = Policy::load(path.to_str().unwrap(), &cfg.sim).unwrap_err();
    assert!(
        e.to_string().contains("contradict its config's train.net"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn prioritised_replay_ranks_by_td_error_and_resumes_byte_identically() {
    let dir = tmp("priority");
    let cfg = |alpha: f64| {
        let mut c = small(8);
        c.train.ddpg.priority_alpha = alpha;
        c.train.ddpg.warmup = 40;
        c
    };
    let train = |c: Config, stem: &str| train_into(&dir, c, 5, stem, None);
    let (off, _) = train(cfg(0.0), "off");
    let (on, _) = train(cfg(0.6), "on");
    assert!(off.replay.priorities.is_none());
    // The draws differ, and so does what is learned from them.
    assert!(on.agent.critic_p != off.agent.critic_p);
    // Every transition held has a priority; those drawn since took their error's, so they
    // are no longer all the starting one.
    let p = on.replay.priorities.as_ref().unwrap();
    let held = &p.leaf[..on.replay.len];
    assert!(held.iter().all(|&x| x > 0.0) && p.leaf[on.replay.len..].iter().all(|&x| x == 0.0));
    let distinct: std::collections::BTreeSet<u32> = held.iter().map(|x| x.to_bits()).collect();
    assert!(
        distinct.len() > held.len() / 2,
        "{} distinct of {}",
        distinct.len(),
        held.len()
    );
    // A resume restores the priorities with the memory, for DDPG and TD3.
    let td3 = || {
        let mut c = cfg(0.6);
        c.train.algo = navtui::rl::ddpg::Algo::Td3;
        c
    };
    let (on_td3, _) = train(td3(), "on-td3");
    resumes_into(&dir, cfg(0.6), 5, (&on, "on"), "part");
    resumes_into(&dir, td3(), 5, (&on_td3, "on-td3"), "part-td3");
    // A checkpoint whose embedded config was edited to sample uniformly says why it is refused.
    let ckpt = dir.join("on.ckpt.safetensors");
    let edited = dir.join("edited.ckpt.safetensors");
    edit_checkpoint_config(&ckpt, &edited, |c| c.replace("priority_alpha = 0.6\n", ""));
    let Err(e) = checkpoint::load(&edited) else {
        panic!("an edited checkpoint loaded")
    };
    assert!(e.to_string().contains("holds replay priorities"), "{e}");
    // A ring not yet full whose next slot is not the count held (a slot past it would be
    // drawn with priority 0) is refused.
    let state = |c: &str| {
        let v: serde_json::Value = serde_json::from_str(c).unwrap();
        (
            v["replay_len"].as_u64().unwrap(),
            v["replay_pos"].as_u64().unwrap(),
        )
    };
    edit_checkpoint(&ckpt, &edited, "state", |c| {
        let (len, pos) = state(c);
        assert_eq!(len, pos, "a small run's ring is not full");
        c.replace(
            &format!("\"replay_pos\":{pos}"),
            &format!("\"replay_pos\":{}", pos + 2),
        )
    });
    let Err(e) = checkpoint::load(&edited) else {
        panic!("an edited checkpoint loaded")
    };
    assert!(e.to_string().contains("is not one a run reaches"), "{e}");
    // The policy records it; the paper's uniform sampling writes nothing.
    written_only_when_on(&dir, ("on", "priority_alpha = 0.6"), ("off", "priority"));
    set_refused(
        &dir,
        "train.ddpg.priority_alpha",
        &["-0.1", "1.5", "nan"],
        "train.ddpg.priority_alpha must be in [0, 1]",
    );
    set_refused(
        &dir,
        "train.ddpg.priority_beta",
        &["0.5"],
        "weighs prioritised replay, which is off",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_auxiliary_clearance_head_trains_beside_q_and_resumes_byte_identically() {
    let dir = tmp("aux-clearance");
    let cfg = |w: f64| {
        let mut c = small(6);
        c.train.ddpg.aux_clearance = w;
        c.train.ddpg.warmup = 40;
        c
    };
    let train = |c: Config, stem: &str| train_into(&dir, c, 5, stem, None);
    let (off, _) = train(cfg(0.0), "off");
    let (on, _) = train(cfg(1.0), "on");
    assert_eq!(off.agent.critic.outputs, 1);
    assert_eq!(on.agent.critic.outputs, 2);
    // A resume is the same run, for DDPG and TD3 (whose twin has the head too), and with
    // past scans after the observation (the head reads the current scan only).
    let td3 = || {
        let mut c = cfg(1.0);
        c.train.algo = navtui::rl::ddpg::Algo::Td3;
        c
    };
    let past = || {
        let mut c = cfg(1.0);
        c.train.net.past_scans = 2;
        c
    };
    let (on_td3, _) = train(td3(), "on-td3");
    let (on_past, _) = train(past(), "on-past");
    resumes_into(&dir, cfg(1.0), 5, (&on, "on"), "part");
    resumes_into(&dir, td3(), 5, (&on_td3, "on-td3"), "part-td3");
    resumes_into(&dir, past(), 5, (&on_past, "on-past"), "part-past");
    // The policy file holds the actor alone: it loads and acts whatever trained it.
    let p = dir.join("on.safetensors");
    navtui::policy::Policy::load(p.to_str().unwrap(), &Config::default().sim).unwrap();
    // The policy records it; the paper's 0 is not written at all.
    written_only_when_on(
        &dir,
        ("on", "aux_clearance = 1.0"),
        ("off", "aux_clearance"),
    );
    set_refused(
        &dir,
        "train.ddpg.aux_clearance",
        &["-1", "101", "nan", "1e-9"],
        "train.ddpg.aux_clearance must be 0 or in [0.000001, 100]",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn hard_starts_train_resume_byte_identically_and_are_written_only_when_on() {
    let dir = tmp("hard-starts");
    let cfg = |share: f64| {
        let mut c = small(6);
        c.sim.hard_starts = share;
        c.train.ddpg.warmup = 40;
        c
    };
    let train = |c: Config, stem: &str| train_into(&dir, c, 5, stem, None);
    let (plain, _) = train(cfg(0.0), "plain");
    let (hard, _) = train(cfg(1.0), "hard");
    // Other starts, so another run (the targets are the same: the share moves starts only).
    assert!(plain.agent.actor_p != hard.agent.actor_p);
    let csv = |stem: &str| std::fs::read_to_string(dir.join(format!("{stem}.csv"))).unwrap();
    assert_ne!(csv("plain"), csv("hard"));
    resumes_into(&dir, cfg(1.0), 5, (&hard, "hard"), "part");
    written_only_when_on(&dir, ("hard", "hard_starts = 1.0"), ("plain", "hard_start"));
    set_refused(
        &dir,
        "sim.hard_starts",
        &["-0.5", "2", "nan"],
        "sim.hard_starts is a share of the training episodes",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn demos_drive_their_share_of_the_episodes_by_the_plan_and_resume_byte_identically() {
    use navtui::planner::{Planner, Verdict};
    use navtui::sim::{Drawer, Env, Event};
    let dir = tmp("demos");
    let cfg = |share: f64| {
        let mut c = small(6);
        c.train.demos = share;
        c.train.ddpg.warmup = 40;
        c
    };
    // The planner drives every episode it solves: a reach at noise 0 whose stored actions
    // are its plan, step for step, from the start the plain run draws too (episode 0 is on
    // Env-1 with no random obstacles).
    let mut t = Trainer::new(cfg(1.0), 5).unwrap();
    let first = t.run_episode().unwrap();
    let map = navtui::map::Map::resolve("env1").unwrap();
    let sim = &t.cfg.sim;
    let mut env = Env::new(&map, sim);
    env.reset(&Drawer::new(&map, sim).unwrap().train_episode(5, 0).unwrap());
    let mut planner = Planner::new(sim);
    planner.begin(&env);
    assert_eq!(planner.verdict(), Some(Verdict::Solved));
    assert!(first.demo && first.event == Event::Reach && first.sigma == 0.0);
    let plan: Vec<f32> = planner.plan().iter().map(|&a| a as f32).collect();
    assert_eq!(t.replay.act[..first.steps as usize], plan[..]);
    let mut demos = 1;
    for _ in 1..6 {
        let s = t.run_episode().unwrap();
        demos += u32::from(s.demo);
        assert!(
            !s.demo || (s.event == Event::Reach && s.sigma == 0.0),
            "{s:?}"
        );
    }
    assert!(demos >= 4, "{demos} of 6 episodes demonstrated");
    // At 0 no episode is; at a share, about that share (from a stream of its own).
    let train = |c: Config, stem: &str| train_into(&dir, c, 5, stem, None);
    let (plain, _) = train(cfg(0.0), "plain");
    let (half, _) = train(cfg(0.5), "half");
    assert!(plain.agent.actor_p != half.agent.actor_p);
    let noise0 = |stem: &str| {
        std::fs::read_to_string(dir.join(format!("{stem}.csv")))
            .unwrap()
            .lines()
            .skip(1)
            .filter(|r| r.split(',').nth(9) == Some("0"))
            .count()
    };
    assert_eq!(noise0("plain"), 0);
    assert!((1..6).contains(&noise0("half")), "{}", noise0("half"));
    // The memory marks the demonstrations' transitions, and only theirs.
    let demo_steps: u32 = std::fs::read_to_string(dir.join("half.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .filter(|r| r.split(',').nth(9) == Some("0"))
        .map(|r| r.split(',').nth(3).unwrap().parse::<u32>().unwrap())
        .sum();
    let marked = half.replay.demo.iter().filter(|&&d| d == 1.0).count();
    assert_eq!(marked, demo_steps as usize);
    assert_eq!(half.replay.demo.len(), half.replay.capacity);
    assert!(plain.replay.demo.is_empty());
    // n-step transitions carry the mark of their first step: a demonstration ends in a reach,
    // which flushes its window, so every one of its steps is stored and marked.
    let mut c = cfg(0.5);
    c.train.ddpg.n_step = 3;
    let mut t = Trainer::new(c, 5).unwrap();
    let mut steps = 0;
    while !t.finished() {
        let s = t.run_episode().unwrap();
        steps += if s.demo { s.steps as usize } else { 0 };
    }
    assert!(steps > 0);
    assert_eq!(t.replay.demo.iter().filter(|&&d| d == 1.0).count(), steps);
    resumes_into(&dir, cfg(0.5), 5, (&half, "half"), "part");
    written_only_when_on(&dir, ("half", "demos = 0.5"), ("plain", "demos"));
    // Cloning the demonstrations (the marks drive it) is another run, and resumes too.
    let with_bc = || {
        let mut c = cfg(0.5);
        c.train.ddpg.demo_bc = 1.0;
        c
    };
    let (bc, _) = train(with_bc(), "bc");
    assert!(bc.agent.actor_p != half.agent.actor_p);
    resumes_into(&dir, with_bc(), 5, (&bc, "bc"), "bc-part");
    written_only_when_on(&dir, ("bc", "demo_bc = 1.0"), ("half", "demo_bc"));
    // A checkpoint's marks must be marks, and agree with its config.
    let ckpt = dir.join("edited.ckpt.safetensors");
    let refused = |t: &Trainer, why: &str| {
        checkpoint::save(t, &ckpt, 0.0).unwrap();
        let e = checkpoint::load(&ckpt).err().expect("refused").to_string();
        assert!(e.contains(why), "{e}");
    };
    let mut t = half;
    t.replay.demo[1] = 0.5;
    refused(&t, "replay slot 1 is marked 0.5");
    t.cfg.train.demos = 0.0;
    refused(
        &t,
        "marks demonstrations in the replay memory, but its embedded config has train.demos = 0",
    );
    let mut t = plain;
    t.cfg.train.demos = 0.5;
    refused(&t, "holds no marks of which transitions are demonstrations");
    set_refused(
        &dir,
        "train.demos",
        &["-0.5", "2", "nan"],
        "train.demos is a share of the training episodes",
    );
    let _ = std::fs::remove_dir_all(&dir);
}
