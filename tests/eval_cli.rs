//! The headless evaluator end to end: report schema, trace format and determinism across
//! thread counts.

use std::process::Command;

mod common;

fn navtui(args: &[&str], threads: &str) -> std::process::Output {
    let out = Command::new(env!("CARGO_BIN_EXE_navtui"))
        .args(args)
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// `eval` of the `straight` controller on Env-2's first `episodes`, traced to `trace`.
fn straight_on_env2<'a>(episodes: &'a str, trace: &'a str) -> Vec<&'a str> {
    let args = [
        "eval",
        "--no-ui",
        "--map",
        "env2",
        "--controller",
        "straight",
    ];
    [&args[..], &["--episodes", episodes, "--trace", trace]].concat()
}

#[test]
fn json_report_has_the_documented_schema() {
    let out = navtui(
        &[
            "eval",
            "--no-ui",
            "--map",
            "all",
            "--controller",
            "apf",
            "--episodes",
            "20",
            "--json",
        ],
        "2",
    );
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let maps = doc["maps"].as_array().unwrap();
    let names: Vec<&str> = maps.iter().map(|m| m["map"].as_str().unwrap()).collect();
    assert_eq!(names, ["Env-1", "Env-2", "Env-3", "Env-4", "random20"]);
    for m in maps {
        assert_eq!(m["episodes"], 20);
        let (s, c, t) = (
            m["success"].as_f64().unwrap(),
            m["collision"].as_f64().unwrap(),
            m["timeout"].as_f64().unwrap(),
        );
        for r in [s, c, t] {
            assert!((0.0..=1.0).contains(&r));
        }
        assert!((s + c + t - 1.0).abs() < 1e-9);
        for key in ["mean_steps", "mean_path_length", "path_ratio"] {
            assert!(
                m[key].is_number() || (m[key].is_null() && s == 0.0),
                "{key}"
            );
        }
        if s > 0.0 {
            assert!(m["path_ratio"].as_f64().unwrap() >= 1.0 - 1e-9);
        }
    }
    assert_eq!(doc["controller"], "apf");
    assert_eq!(doc["seed"], 0);
    // The paper's reward, every key named (files leave the options at their off value out).
    let r = &doc["reward"];
    let keys: Vec<&str> = r.as_object().unwrap().keys().map(|k| k.as_str()).collect();
    let mut want = [
        "r_reach",
        "r_collision",
        "r_penalty",
        "n_need",
        "lambda_grow",
        "lambda_shrink",
        "r_proximity",
        "proximity_range",
        "distance",
        "geodesic_margin",
    ];
    want.sort();
    assert_eq!(keys, want);
    assert_eq!(r["distance"], "euclidean");
    assert_eq!(r["geodesic_margin"], 0.0);
    assert_eq!(r["r_collision"], -1.0);
    assert_eq!(r["r_proximity"], 0.0);
    assert_eq!(r["proximity_range"], 20.0);
}

#[test]
fn report_and_trace_name_the_reward_their_returns_follow() {
    let dir = std::env::temp_dir().join(format!("navtui-reward-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let run = |sets: &[&str], trace: &str| {
        let trace = dir.join(trace);
        let _ = std::fs::remove_file(&trace);
        let mut args = straight_on_env2("6", trace.to_str().unwrap());
        args.push("--json");
        for s in sets {
            args.extend(["--set", s]);
        }
        let doc: serde_json::Value = serde_json::from_slice(&navtui(&args, "2").stdout).unwrap();
        let text = std::fs::read_to_string(&trace).unwrap();
        let first: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
        assert_eq!(first["type"], "episode");
        assert_eq!(first["reward"], doc["reward"]);
        doc
    };
    let paper = run(&[], "paper.jsonl");
    let recipe = run(
        &[
            "sim.reward.r_collision=-5",
            "sim.reward.distance=geodesic",
            "sim.reward.geodesic_margin=15",
        ],
        "recipe.jsonl",
    );
    let r = &recipe["reward"];
    assert_eq!(r["distance"], "geodesic");
    assert_eq!(r["geodesic_margin"], 15.0);
    assert_eq!(r["r_collision"], -5.0);
    assert_eq!(paper["reward"]["distance"], "euclidean");
    // The same episodes (the straight line into Env-2's walls), two rewards: the returns are
    // the recorded reward's.
    let (p, q) = (&paper["maps"][0], &recipe["maps"][0]);
    assert_eq!(p["collision"], q["collision"]);
    assert!(p["collision"].as_f64().unwrap() > 0.0);
    assert!(q["mean_return"].as_f64().unwrap() < p["mean_return"].as_f64().unwrap());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn trace_is_identical_for_one_and_two_threads() {
    let dir = std::env::temp_dir().join(format!("navtui-trace-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut traces = Vec::new();
    for threads in ["1", "2"] {
        let path = dir.join(format!("t{threads}.jsonl"));
        let p = path.to_str().unwrap();
        let out = navtui(
            &[
                "eval",
                "--no-ui",
                "--map",
                "random20",
                "--controller",
                "apf",
                "--episodes",
                "40",
                "--seed",
                "7",
                "--json",
                "--trace",
                p,
            ],
            threads,
        );
        traces.push((std::fs::read(&path).unwrap(), out.stdout));
    }
    assert!(traces[0].0.len() > 10_000);
    assert!(
        traces[0].0 == traces[1].0,
        "trace bytes differ across thread counts"
    );
    assert_eq!(traces[0].1, traces[1].1);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn trace_lines_follow_the_format() {
    let dir = std::env::temp_dir().join(format!("navtui-fmt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("t.jsonl");
    navtui(&straight_on_env2("3", path.to_str().unwrap()), "2");
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let mut episode = None;
    let mut last_t = 0;
    let mut episodes_seen = 0;
    for l in &lines {
        match l["type"].as_str().unwrap() {
            "episode" => {
                assert_eq!(l["map"], "Env-2");
                assert_eq!(l["obs"].as_array().unwrap().len(), 23);
                assert_eq!(l["obs_layout"]["target"], "paper");
                assert_eq!(l["obs_layout"]["ranges"], "linear");
                assert_eq!(l["reward"]["distance"], "euclidean");
                assert_eq!(l["start"].as_array().unwrap().len(), 3);
                assert_eq!(l["target"].as_array().unwrap().len(), 2);
                assert_eq!(l["obstacles"].as_array().unwrap().len(), 18);
                assert!(l["obstacles"][0]["shape"] == "rect");
                assert_eq!(l["episode"], episodes_seen);
                episode = Some(l["episode"].as_u64().unwrap());
                episodes_seen += 1;
                last_t = 0;
            }
            "step" => {
                assert_eq!(l["episode"].as_u64(), episode);
                let t = l["t"].as_u64().unwrap();
                assert_eq!(t, last_t + 1);
                last_t = t;
                assert_eq!(l["pose"].as_array().unwrap().len(), 3);
                assert_eq!(l["obs"].as_array().unwrap().len(), 23);
                let a = l["action"].as_f64().unwrap();
                assert!((-1.0..=1.0).contains(&a));
                let ev = l["event"].as_str().unwrap();
                assert!(["none", "reach", "collision", "timeout"].contains(&ev));
            }
            other => panic!("unknown line type {other}"),
        }
    }
    assert_eq!(episodes_seen, 3);
    // Each episode's last step carries its outcome.
    let ends = lines
        .iter()
        .filter(|l| l["type"] == "step" && l["event"] != "none")
        .count();
    assert_eq!(ends, 3);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn apf_beats_straight_on_every_map() {
    let run = |c: &str| -> Vec<f64> {
        let out = navtui(
            &[
                "eval",
                "--no-ui",
                "--map",
                "all",
                "--controller",
                c,
                "--episodes",
                "100",
                "--json",
            ],
            "2",
        );
        let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        doc["maps"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["success"].as_f64().unwrap())
            .collect()
    };
    let (apf, straight) = (run("apf"), run("straight"));
    for (a, s) in apf.iter().zip(&straight) {
        assert!(a > s, "apf {apf:?} vs straight {straight:?}");
    }
}

#[test]
fn generated_maps_are_written_as_files_and_evaluated_one_map_per_episode() {
    let dir = std::env::temp_dir().join(format!("navtui-gen-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("rooms.toml");
    let f = file.to_str().unwrap();
    navtui(
        &[
            "maps", "generate", "--kind", "rooms", "--seed", "11", "-o", f,
        ],
        "1",
    );
    let first = std::fs::read_to_string(&file).unwrap();
    assert!(first.starts_with("# navtui maps generate --kind rooms --seed 11"));
    // Never replaced unasked; the same seed prints the same map.
    let again = Command::new(env!("CARGO_BIN_EXE_navtui"))
        .args([
            "maps", "generate", "--kind", "rooms", "--seed", "11", "-o", f,
        ])
        .output()
        .unwrap();
    assert_eq!(again.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&again.stderr).contains("exists (give --force"));
    let printed = navtui(
        &["maps", "generate", "--kind", "rooms", "--seed", "11"],
        "1",
    );
    assert_eq!(String::from_utf8_lossy(&printed.stdout), first);
    // The file is a map like any other.
    navtui(
        &[
            "eval",
            "--no-ui",
            "--map",
            f,
            "--controller",
            "apf",
            "--episodes",
            "5",
        ],
        "1",
    );
    // A held-out set: one generated map per episode, the same for any thread count.
    let set = |threads| {
        let out = navtui(
            &[
                "eval",
                "--no-ui",
                "--map",
                "gen:mixed",
                "--seed",
                "0",
                "--controller",
                "apf",
                "--episodes",
                "40",
                "--trace",
                "/dev/stdout",
            ],
            threads,
        );
        String::from_utf8(out.stdout).unwrap()
    };
    let (one, two) = (set("1"), set("2"));
    assert_eq!(one, two);
    let names: std::collections::BTreeSet<String> = one
        .lines()
        .filter(|l| l.contains("\"type\":\"episode\""))
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["map"].to_string())
        .collect();
    assert_eq!(names.len(), 40, "every episode on its own map");
    let bad = Command::new(env!("CARGO_BIN_EXE_navtui"))
        .args([
            "eval",
            "--no-ui",
            "--map",
            "gen:maze",
            "--controller",
            "apf",
        ])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("unknown map generator `maze`"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ctrl_c_removes_the_trace_it_interrupts() {
    interrupted_trace("interrupt", "INT", 130, "interrupted: the unfinished trace");
}

#[test]
fn sigterm_removes_the_trace_it_interrupts() {
    interrupted_trace(
        "term",
        "TERM",
        143,
        "interrupted by SIGTERM: the unfinished trace",
    );
}

#[test]
fn sighup_with_stderr_gone_removes_the_trace() {
    interrupted_trace("hup", "HUP", 129, "");
}

/// `signal` during `eval --trace` removes the trace and exits with `code`, saying `says`
/// (or, if `says` is empty, with its stderr closed: as on a terminal that has gone).
fn interrupted_trace(name: &str, signal: &str, code: i32, says: &str) {
    let dir = common::tmp_dir("trace", name);
    let trace = dir.join("t.jsonl");
    let t = trace.to_str().unwrap();
    // Long enough to be interrupted: minutes of episodes, stopped within a second.
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_navtui"));
    cmd.args(straight_on_env2("1000000", t))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped());
    let child = common::with_stop_signals(&mut cmd, &[]).spawn().unwrap();
    /// Kills the evaluation if the test fails before it ends (it would run for minutes).
    struct Reap(Option<std::process::Child>);
    impl Drop for Reap {
        fn drop(&mut self) {
            if let Some(c) = &mut self.0 {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }
    let mut child = Reap(Some(child));
    let started = std::time::Instant::now();
    // Written to once the handler is set.
    while std::fs::metadata(&trace).map_or(0, |m| m.len()) == 0 {
        assert!(started.elapsed().as_secs() < 20, "no trace written");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    if says.is_empty() {
        drop(child.0.as_mut().unwrap().stderr.take());
    }
    common::send(child.0.as_ref().unwrap().id(), signal);
    let out = child.0.take().unwrap().wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "{err}");
    assert!(err.contains(says), "{err}");
    assert!(!trace.exists(), "the partial trace is gone");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `eval --no-ui ARGS --json` on Env-1's first 30 episodes: each map's numbers, without the
/// controller's name.
fn env1_report(args: &[&str]) -> Vec<serde_json::Value> {
    let base = [
        "eval",
        "--no-ui",
        "--map",
        "env1",
        "--episodes",
        "30",
        "--json",
    ];
    let out = navtui(&[&base[..], args].concat(), "2");
    let mut doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let maps = doc["maps"].as_array_mut().unwrap();
    for m in maps.iter_mut() {
        m.as_object_mut().unwrap().remove("controller");
    }
    maps.clone()
}

#[test]
fn an_ensemble_of_one_policy_twice_drives_as_that_policy() {
    let alone = env1_report(&["--policy", "default"]);
    let twice = env1_report(&["--ensemble", "default,default"]);
    assert_eq!(alone, twice);
    // Another member changes the steering, so the episodes (the check is not vacuous).
    let mixed = env1_report(&["--ensemble", "default,exp4"]);
    assert_ne!(alone, mixed);
}

#[test]
fn an_ensemble_is_refused_where_it_cannot_be_one() {
    let many = vec!["default"; 17].join(",");
    for (args, says) in [
        (
            vec!["--no-ui", "--ensemble", "default"],
            "2 to 16 policies, comma-separated; got 1",
        ),
        (
            vec!["--no-ui", "--ensemble", &many],
            "2 to 16 policies, comma-separated; got 17",
        ),
        (
            vec!["--no-ui", "--ensemble", "default,,exp4"],
            "policy 2 of the list is empty",
        ),
        (
            vec![
                "--no-ui",
                "--ensemble",
                "default,exp4",
                "--policy",
                "default",
            ],
            "give --ensemble alone",
        ),
        (
            vec![
                "--no-ui",
                "--ensemble",
                "default,exp4",
                "--controller",
                "apf",
            ],
            "give --ensemble alone",
        ),
        (
            vec!["--no-ui", "--ensemble", "default,nosuch"],
            "nosuch: no such policy",
        ),
        (vec!["--ensemble", "default,exp4"], "--ensemble"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_navtui"))
            .arg("eval")
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} was accepted");
        assert!(err.contains(says), "{args:?}: {err}");
    }
}
