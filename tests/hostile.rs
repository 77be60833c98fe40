//! Careless and hostile input through the binary: each case exits 1 with a message that
//! names the file or flag and what is wrong, in under a second, and writes nothing it should not.
//! (The map-file cases live in `tests/invalid_maps`.)

use std::process::Command;
use std::time::{Duration, Instant};

fn navtui(args: &[&str]) -> (i32, String) {
    let started = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_navtui"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        started.elapsed() < Duration::from_secs(1),
        "{args:?} took {:?}",
        started.elapsed()
    );
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn refused(args: &[&str], want: &str) {
    let (code, err) = navtui(args);
    assert_eq!(code, 1, "{args:?}: {err}");
    assert!(err.contains(want), "{args:?}: expected {want:?} in: {err}");
    assert!(
        !err.contains(":0:0:"),
        "{args:?}: a position that is not one: {err}"
    );
}

#[test]
fn devices_directories_and_endless_files_are_refused_at_once() {
    let dir = std::env::temp_dir().join(format!("navtui-hostile-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let d = dir.to_str().unwrap();
    refused(
        &["eval", "--no-ui", "--map", "/dev/zero"],
        "/dev/zero: cannot read: not a regular file",
    );
    refused(
        &["eval", "--no-ui", "--config", "/dev/zero"],
        "/dev/zero: cannot read: not a regular file",
    );
    refused(
        &["eval", "--no-ui", "--map", d],
        "cannot read: is a directory",
    );
    refused(
        &["eval", "--no-ui", "--config", d],
        "cannot read: is a directory",
    );
    let big = dir.join("big.toml");
    std::fs::write(&big, vec![b'#'; (16 << 20) + 1]).unwrap();
    refused(
        &["eval", "--no-ui", "--map", big.to_str().unwrap()],
        "over the 16777216-byte limit for a map",
    );
    refused(
        &["eval", "--no-ui", "--config", big.to_str().unwrap()],
        "over the 1048576-byte limit for a config",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn counts_outside_their_range_are_refused_not_crashed_on() {
    for n in ["0", "18446744073709551615", "1000000000"] {
        refused(
            &["eval", "--no-ui", "--episodes", n],
            "--episodes must be between 1 and 10000000",
        );
    }
    refused(
        &["train", "--no-ui", "--stop-after", "0"],
        "--stop-after must be at least 1",
    );
    refused(
        &["train", "--no-ui", "--out", "some/dir/"],
        "give a file stem (e.g. runs/exp4), not a directory",
    );
}

#[test]
fn a_missing_policy_says_what_is_wrong_once() {
    let (code, err) = navtui(&["eval", "--no-ui", "--policy", "/nonexistent/p.safetensors"]);
    assert_eq!(code, 1);
    assert_eq!(err.matches("no such policy").count(), 1, "said once: {err}");
    assert!(!err.contains("os error"), "{err}");
}

#[test]
fn a_policy_is_found_by_its_run_stem_and_a_missing_one_lists_the_choices() {
    let (code, err) = navtui(&["eval", "--no-ui", "--episodes", "1", "--policy", "nosuch"]);
    assert_eq!(code, 1);
    assert!(
        err.contains("nosuch: no such policy (tried policies/nosuch.safetensors, nosuch.safetensors); in policies/: default"),
        "{err}"
    );
    // `train --out STEM` then `--policy STEM`, as the README says.
    let dir = std::env::temp_dir().join(format!("navtui-stem-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("c.toml");
    std::fs::write(
        &cfg,
        "[train]\nepisodes = 1\nselect_every = 0\n[train.net]\ntrunk = [8]\ncritic = [8]\nobstacle = [8]\ngoal = [8]\n",
    )
    .unwrap();
    let stem = dir.join("run");
    let (s, c) = (stem.to_str().unwrap(), cfg.to_str().unwrap());
    let (code, err) = navtui(&["train", "--no-ui", "--config", c, "--out", s]);
    assert_eq!(code, 0, "{err}");
    let (code, err) = navtui(&["eval", "--no-ui", "--episodes", "2", "--policy", s]);
    assert_eq!(code, 0, "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn flags_a_command_does_not_use_are_refused_not_ignored() {
    // Parsed by eval and train (they are the session's), used by only some of their modes.
    refused(
        &[
            "--map",
            "/nonexistent.toml",
            "train",
            "--no-ui",
            "--episodes",
            "1",
        ],
        "train --no-ui does not use --map",
    );
    refused(
        &[
            "--policy",
            "default",
            "--controller",
            "apf",
            "train",
            "--no-ui",
        ],
        "does not use --policy, --controller",
    );
    refused(
        &["eval", "--no-ui", "--mouse"],
        "eval --no-ui does not use --mouse",
    );
    // Given before the subcommand, they are the top level's and checked against it.
    refused(
        &["--config", "c.toml", "maps", "env2"],
        "maps does not use --config",
    );
    refused(&["--map", "env1", "info"], "info does not use --map");
    refused(
        &["--map", "env1", "eval", "--no-ui", "--map", "env2"],
        "--map is given both before and after the subcommand",
    );
    // The interactive modes check theirs before they need the terminal (these tests have
    // none: a flag that passed would end in exit 2, "needs a terminal").
    refused(
        &["eval", "--json", "--seed", "3"],
        "does not use --seed, --json",
    );
    refused(
        &["--controller", "apf", "--policy", "default"],
        "give either --controller or --policy",
    );
    refused(&["--mouse", "eval", "--mouse"], "--mouse is given both");
    refused(
        &["--map", "all"],
        "`all` and `gen:KIND` are for eval --no-ui",
    );
    refused(
        &["eval", "--controller", "bogus"],
        "unknown controller `bogus`",
    );
    refused(&["--map", "/nonexistent.toml"], "/nonexistent.toml");
    // The default policy, taken when none is named, is checked against the world as a
    // named one is; a controller or a training run does not load it.
    refused(
        &["--set", "sim.beams=30"],
        "trained with 20 beams, the simulator has 30\n(policies/default is the session's policy when none is named",
    );
    // After it, a command that has no use for them does not parse them at all, and its help
    // does not list them.
    for args in [
        &["maps", "env2", "--config", "c.toml"][..],
        &["info", "--map", "env1"],
        &[
            "plot", "curves", "x.csv", "-o", "x.png", "--policy", "default",
        ],
    ] {
        let (code, err) = navtui(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains("unexpected argument '--"), "{args:?}: {err}");
    }
    for (command, not_listed) in [
        (
            "info",
            &["--map", "--policy", "--controller", "--set", "--mouse"][..],
        ),
        (
            "maps",
            &["--map", "--policy", "--controller", "--set", "--mouse"],
        ),
        (
            "plot curves",
            &["--map", "--policy", "--controller", "--set", "--mouse"],
        ),
        (
            "reproduce",
            &["--map", "--policy", "--controller", "--mouse"],
        ),
        ("train", &["--map", "--policy", "--controller"]),
    ] {
        let mut args: Vec<&str> = command.split(' ').collect();
        args.push("--help");
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_navtui"))
            .args(&args)
            .output()
            .unwrap();
        let help = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success() && help.contains("Usage: navtui"),
            "{command}: {help}"
        );
        for flag in not_listed {
            assert!(
                !help.contains(flag),
                "{command} --help lists {flag}: {help}"
            );
        }
    }
    refused(
        &["--map", "env3", "train", "--episodes", "2"],
        "train without --no-ui does not use --map",
    );
    let (code, err) = navtui(&["train", "--policy", "default", "--episodes", "2"]);
    assert!(
        code == 2 && err.contains("unexpected argument '--policy'"),
        "{err}"
    );
    // --resume continues the checkpoint's own run: its seed and stem are not the flags'.
    for extra in [["--seed", "3"], ["--out", "elsewhere"]] {
        let mut args = vec!["train", "--no-ui", "--resume", "r.ckpt.safetensors"];
        args.extend(extra);
        refused(&args, "--resume continues the checkpoint's own run");
    }
}

#[test]
fn a_grid_finer_than_its_budget_and_a_link_loop_are_refused_with_reasons() {
    refused(
        &[
            "eval",
            "--no-ui",
            "--episodes",
            "1",
            "--set",
            "sim.grid_cell=0.001",
        ],
        "over the budget of 16000000; raise sim.grid_cell",
    );
    let dir = std::env::temp_dir().join(format!("navtui-hostile-loop-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (a, b) = (dir.join("a"), dir.join("b"));
    let _ = std::fs::remove_file(&a);
    let _ = std::fs::remove_file(&b);
    std::os::unix::fs::symlink(&b, &a).unwrap();
    std::os::unix::fs::symlink(&a, &b).unwrap();
    // Not "no such map file": the link is there, and the OS says what is wrong with it.
    refused(
        &[
            "eval",
            "--no-ui",
            "--episodes",
            "1",
            "--map",
            a.to_str().unwrap(),
        ],
        "cannot read: Too many levels of symbolic links",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sizes_that_would_exhaust_memory_are_refused_before_allocation() {
    for (set, want) in [
        (
            "sim.beams=100000000",
            "sim.beams must be between 2 and 1000",
        ),
        (
            "train.net.trunk=[100000000, 100000000]",
            "at most 16 layers of at most 4096 units",
        ),
        (
            "train.net.critic=[4096, 4096, 4096, 4096, 4096]",
            "weights between hidden layers, over the budget of 16000000",
        ),
        (
            "train.ddpg.replay_capacity=100000000000",
            "GiB of replay memory, over the 2 GiB budget",
        ),
    ] {
        refused(&["train", "--no-ui", "--episodes", "1", "--set", set], want);
    }
    refused(
        &[
            "train",
            "--no-ui",
            "--episodes",
            "1",
            "--set",
            "train.ddpg.replay_capacity=10000000",
            "--set",
            "train.ddpg.batch=10000000",
            "--set",
            "train.ddpg.warmup=10000000",
        ],
        "GiB of update buffers with these layer sizes, over the 2 GiB budget",
    );
}

#[test]
fn too_many_obstacles_and_a_huge_drawing_width_are_refused() {
    let dir = std::env::temp_dir().join(format!("navtui-hostile-many-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("many.toml");
    let mut text = String::from("name = \"many\"\n");
    for i in 0..10_001 {
        text += &format!(
            "[[obstacle]]\nshape = \"circle\"\nx = {}\ny = {}\nr = 1\n",
            10 + (i % 100) * 7,
            10 + (i / 100) * 7
        );
    }
    std::fs::write(&path, text).unwrap();
    refused(
        &[
            "eval",
            "--no-ui",
            "--episodes",
            "1",
            "--map",
            path.to_str().unwrap(),
        ],
        "10001 obstacles, over the limit of 10000",
    );
    // A usage error (clap's exit 2), not a crash.
    let out = Command::new(env!("CARGO_BIN_EXE_navtui"))
        .args(["maps", "env3", "--width", "18446744073709551615"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--width"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_checkpoint_with_flipped_tensor_bytes_is_refused_at_resume() {
    let dir = std::env::temp_dir().join(format!("navtui-hostile-ckpt-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("c.toml");
    std::fs::write(
        &cfg,
        "[train]\nselect_every = 0\ncheckpoint_every = 0\n[train.net]\nobstacle = [8]\ngoal = [8]\ntrunk = [8]\ncritic = [16]\n",
    )
    .unwrap();
    let stem = dir.join("r");
    let out = Command::new(env!("CARGO_BIN_EXE_navtui"))
        .args([
            "train",
            "--no-ui",
            "--episodes",
            "4",
            "--stop-after",
            "2",
            "--config",
        ])
        .arg(&cfg)
        .arg("--out")
        .arg(&stem)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ckpt = dir.join("r.ckpt.safetensors");
    let mut bytes = std::fs::read(&ckpt).unwrap();
    let n = bytes.len();
    for b in &mut bytes[n - 4096..] {
        *b ^= 0x5a;
    }
    std::fs::write(&ckpt, bytes).unwrap();
    refused(
        &["train", "--no-ui", "--resume", ckpt.to_str().unwrap()],
        "the tensor data does not match its checksum",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_policy_refuses_a_simulator_it_was_not_trained_for_and_the_session_needs_a_terminal() {
    refused(
        &[
            "eval",
            "--no-ui",
            "--policy",
            "default",
            "--episodes",
            "1",
            "--set",
            "sim.max_turn_deg=30",
        ],
        "trained with a turn of 6° per action unit, the simulator has sim.max_turn_deg = 30",
    );
    refused(
        &[
            "eval",
            "--no-ui",
            "--policy",
            "default",
            "--episodes",
            "1",
            "--set",
            "sim.max_range=100",
        ],
        "trained with a lidar range of 150, the simulator has sim.max_range = 100",
    );
    // The test harness gives no terminal: the session says so instead of an OS error, and
    // exits 2 (a usage error).
    for args in [
        &["eval"][..],
        &["--map", "env2"],
        &["train", "--experiment", "4"],
        &["--controller", "apf", "--set", "sim.beams=30"],
        &["train", "--set", "sim.beams=30"],
    ] {
        let (code, err) = navtui(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(
            err.contains("the interactive session needs a terminal")
                && err.contains("for a headless run add --no-ui"),
            "{args:?}: {err}"
        );
    }
}

#[test]
fn write_errors_name_the_file_and_what_was_being_done() {
    refused(
        &["eval", "--no-ui", "--episodes", "2", "--trace", "/dev/full"],
        "/dev/full: writing the trace: No space left on device",
    );
    refused(
        &[
            "train",
            "--no-ui",
            "--episodes",
            "1",
            "--out",
            "/dev/null/run",
        ],
        // The log comes first: a resume refused for its log writes nothing.
        "/dev/null/run.csv: cannot write the training log",
    );
}

/// Each file in tests/hostile/configs, named for its failure, and what `train --config` says.
const CONFIGS: [(&str, &str); 11] = [
    (
        "draw_tries_huge.toml",
        "sim.max_draw_tries must be at most 1000000",
    ),
    (
        "select_episodes_huge.toml",
        "train.select_episodes must be at most 1000000",
    ),
    ("actor_lr_inf.toml", "learning rates must be in (0, 1]"),
    (
        "reward_nan.toml",
        "sim.reward.r_reach must be finite and within ±1e6, got NaN",
    ),
    ("beams_huge.toml", "sim.beams must be between 2 and 1000"),
    ("trunk_huge.toml", "at most 16 layers of at most 4096 units"),
    (
        "replay_huge.toml",
        "GiB of replay memory, over the 2 GiB budget",
    ),
    (
        "grid_cell_tiny.toml",
        "over the budget of 16000000; raise sim.grid_cell",
    ),
    (
        "min_distance_negative.toml",
        "sim.min_start_target_distance must be finite and >= 0",
    ),
    ("unknown_key.toml", ":2:1: unknown field `episdoes`"),
    ("wrong_type.toml", ":2:9: invalid type: string \"big\""),
];

#[test]
fn hostile_config_files_are_refused_with_the_file_and_the_reason() {
    let out = std::env::temp_dir().join(format!("navtui-hostile-cfg-{}", std::process::id()));
    for (file, want) in CONFIGS {
        let path = format!("tests/hostile/configs/{file}");
        let stem = out.join(file);
        refused(
            &[
                "train",
                "--no-ui",
                "--episodes",
                "1",
                "--config",
                &path,
                "--out",
                stem.to_str().unwrap(),
            ],
            want,
        );
        // The grid's budget depends on the map as well, so that message names the map and
        // the key (`sim.grid_cell`) instead of the file.
        if file != "grid_cell_tiny.toml" {
            let (_, err) = navtui(&[
                "train",
                "--no-ui",
                "--config",
                &path,
                "--out",
                stem.to_str().unwrap(),
            ]);
            assert!(
                err.contains(&path),
                "{file}: the message lacks the file: {err}"
            );
        }
    }
    for entry in std::fs::read_dir("tests/hostile/configs").unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        assert!(
            CONFIGS.iter().any(|(f, _)| *f == name),
            "{name} has no test"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// Each policy in tests/hostile/policies (a tiny real one, then damaged as its name says).
const POLICIES: [(&str, &str); 6] = [
    (
        "format_version_string",
        "format_version must be an integer, not a string",
    ),
    (
        "future_format",
        "format version 99, this navtui reads version 1",
    ),
    ("nan_weight", "holds a non-finite value (NaN or inf)"),
    ("truncated_weights", "not a safetensors file"),
    ("trunk_huge", "at most 16 layers of at most 4096 units"),
    (
        "turn_scale_30",
        "trained with a turn of 30° per action unit",
    ),
];

/// Each checkpoint in tests/hostile/checkpoints, and what `train --resume` says.
const CHECKPOINTS: [(&str, &str); 3] = [
    ("a_policy", "not a navtui checkpoint"),
    (
        "flipped_bytes",
        "the tensor data does not match its checksum",
    ),
    ("truncated", "not a safetensors file"),
];

#[test]
fn hostile_policy_and_checkpoint_files_are_refused_with_the_file_and_the_reason() {
    for (name, want) in POLICIES {
        let path = format!("tests/hostile/policies/{name}.safetensors");
        refused(
            &["eval", "--no-ui", "--episodes", "1", "--policy", &path],
            want,
        );
        let (_, err) = navtui(&["eval", "--no-ui", "--episodes", "1", "--policy", &path]);
        assert!(
            err.contains(&format!("tests/hostile/policies/{name}.")),
            "{err}"
        );
    }
    for (name, want) in CHECKPOINTS {
        let path = format!("tests/hostile/checkpoints/{name}.ckpt.safetensors");
        refused(&["train", "--no-ui", "--resume", &path], want);
        let (_, err) = navtui(&["train", "--no-ui", "--resume", &path]);
        assert!(err.contains(&path), "{err}");
    }
    for (dir, known) in [
        ("policies", POLICIES.map(|p| p.0).to_vec()),
        ("checkpoints", CHECKPOINTS.map(|p| p.0).to_vec()),
    ] {
        for entry in std::fs::read_dir(format!("tests/hostile/{dir}")).unwrap() {
            let name = entry.unwrap().file_name().into_string().unwrap();
            let stem = name.split('.').next().unwrap();
            assert!(
                known.contains(&stem),
                "tests/hostile/{dir}/{name} has no case"
            );
        }
    }
}

#[test]
fn control_characters_in_errors_are_escaped_not_sent_to_the_terminal() {
    let (code, err) = navtui(&["eval", "--no-ui", "--map", "x\u{1b}[2Jy"]);
    assert_eq!(code, 1);
    assert!(!err.contains('\u{1b}'), "{err:?}");
    assert!(err.contains("x\\u{1b}[2Jy: no such map file"), "{err}");
    // A name from a config value, reported in an error.
    let out = std::env::temp_dir().join(format!("navtui-hostile-bell-{}", std::process::id()));
    let (code, err) = navtui(&[
        "train",
        "--no-ui",
        "--episodes",
        "1",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "train.select_map=\"b\u{7}\"",
    ]);
    assert_eq!(code, 1);
    assert!(!err.contains('\u{7}') && err.contains("b\\u{7}"), "{err:?}");
}

#[test]
fn integers_beyond_what_files_can_hold_are_refused_not_panicked_on() {
    let out = std::env::temp_dir().join(format!("navtui-hostile-big-{}", std::process::id()));
    let o = out.to_str().unwrap();
    refused(
        &[
            "train",
            "--no-ui",
            "--episodes",
            "9223372036854775808",
            "--set",
            "train.checkpoint_every=1",
            "--out",
            o,
        ],
        "integers in a config are at most 9223372036854775807",
    );
    refused(
        &[
            "train",
            "--no-ui",
            "--episodes",
            "18446744073709551615",
            "--out",
            o,
        ],
        "train.episodes must be at most 1000000000",
    );
    refused(
        &[
            "train",
            "--no-ui",
            "--set",
            "train.stages=[{map=\"env1\", episodes=9000000000000000000}, {map=\"env2\", episodes=3}]",
            "--out",
            o,
        ],
        "at most 1000000000 a stage",
    );
    refused(
        &[
            "train",
            "--no-ui",
            "--set",
            "train.select_episodes=0",
            "--out",
            o,
        ],
        "train.select_episodes must be at least 1",
    );
    // A seed files cannot record is a usage error (clap, exit 2).
    let r = Command::new(env!("CARGO_BIN_EXE_navtui"))
        .args([
            "train",
            "--no-ui",
            "--seed",
            "18446744073709551615",
            "--out",
            o,
        ])
        .output()
        .unwrap();
    assert_eq!(r.status.code(), Some(2));
    assert!(!out.exists());
}

#[test]
fn a_trace_or_a_picture_never_replaces_an_input_and_odd_stems_are_refused() {
    let dir = std::env::temp_dir().join(format!("navtui-hostile-trace-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let map = dir.join("m.toml");
    std::fs::write(&map, "name = \"m\"\n").unwrap();
    let m = map.to_str().unwrap();
    refused(
        &[
            "eval",
            "--no-ui",
            "--episodes",
            "1",
            "--map",
            m,
            "--trace",
            m,
        ],
        "exists; a trace never replaces a file",
    );
    assert_eq!(std::fs::read_to_string(&map).unwrap(), "name = \"m\"\n");
    // A stem that is a directory in disguise.
    let dot = format!("{}/.", dir.display());
    refused(
        &["train", "--no-ui", "--episodes", "1", "--out", &dot],
        "give a file stem",
    );
    assert!(!dir.join("..csv").exists());
    // A picture into a directory that cannot be made or onto a directory: plain words, no
    // temp left; a missing directory is made.
    let trace = dir.join("t.jsonl");
    let t = trace.to_str().unwrap();
    let (code, _) = navtui(&["eval", "--no-ui", "--episodes", "1", "--trace", t]);
    assert_eq!(code, 0);
    let under_file = format!("{t}/p.png");
    refused(
        &["plot", "trace", t, "-o", &under_file],
        "cannot create its directory",
    );
    let made = dir.join("new/sub/p.png");
    let (code, err) = navtui(&["plot", "trace", t, "-o", made.to_str().unwrap()]);
    assert!(code == 0 && made.is_file(), "{err}");
    std::fs::remove_dir_all(dir.join("new")).unwrap();
    let d = dir.join("d.png");
    std::fs::create_dir_all(&d).unwrap();
    refused(
        &["plot", "trace", t, "-o", d.to_str().unwrap()],
        "is a directory",
    );
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.contains(".tmp"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn messages_name_the_key_the_value_and_the_missing_file() {
    for (set, want) in [
        (
            "train.ddpg.gamma=2",
            "train.ddpg.gamma must be in [0, 1], got 2",
        ),
        (
            "train.ddpg.warmup=1",
            "train.ddpg.warmup must be at least the batch (32), got 1",
        ),
        (
            "train.noise.sigma_end=-1",
            "train.noise.sigma_end must be finite and >= 0, got -1",
        ),
        (
            "sim.target_redraw_every=0",
            "sim.target_redraw_every must be positive, got 0",
        ),
        (
            "sim.max_turn_deg=181",
            "sim.max_turn_deg must be at most 180, got 181",
        ),
        (
            "sim.agent_length=1e9",
            "sim.agent_length must be at most 100000 units (a map's largest side), got 1000000000",
        ),
        ("=5", "`=5`: the key before `=` is empty"),
        (
            "train.select_seed=9223372036854775808",
            "train.select_seed: integers are at most 9223372036854775807",
        ),
    ] {
        // eval takes no train.* value (it trains nothing): those go to train, refused
        // before it claims its --out.
        let command = if set.starts_with("train.") {
            ["train", "--no-ui", "--out", "/nonexistent/never"]
        } else {
            ["eval", "--no-ui", "--episodes", "1"]
        };
        refused(&[&command[..], &["--set", set]].concat(), want);
    }
    refused(
        &[
            "eval",
            "--no-ui",
            "--policy",
            "default",
            "--episodes",
            "1",
            "--set",
            "sim.fov_deg=90",
        ],
        "trained with a lidar field of view of 180°, the simulator has sim.fov_deg = 90",
    );
    let dir = std::env::temp_dir().join(format!("navtui-hostile-meta-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let w = dir.join("lone.safetensors");
    std::fs::copy("policies/default.safetensors", &w).unwrap();
    let eval_w = [
        "eval",
        "--no-ui",
        "--episodes",
        "1",
        "--policy",
        w.to_str().unwrap(),
    ];
    refused(
        &eval_w,
        "lone.toml (the policy's metadata, which must sit beside its weights)",
    );
    // The metadata's beams and its config's must agree (a converting controller reads both).
    let meta = std::fs::read_to_string("policies/default.toml").unwrap();
    let at = meta.find("[config.sim]").unwrap();
    let (head, tail) = meta.split_at(at);
    std::fs::write(
        dir.join("lone.toml"),
        format!("{head}{}", tail.replacen("beams = 20", "beams = 2", 1)),
    )
    .unwrap();
    refused(&eval_w, "beams = 20 contradicts its config's sim.beams = 2");
    refused(
        &[
            "plot",
            "trace",
            "tests/hostile.rs",
            "-o",
            "x.png",
            "--episodes",
            "0",
        ],
        "--episodes must be at least 1",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn values_from_configs_and_odd_outputs_are_named_in_refusals() {
    let dir = std::env::temp_dir().join(format!("navtui-hostile-named-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let o = dir.join("r");
    let o = o.to_str().unwrap();
    refused(
        &[
            "train",
            "--no-ui",
            "--episodes",
            "1",
            "--out",
            o,
            "--set",
            "train.select_map=all",
        ],
        "train.select_map: all: no such map file",
    );
    refused(
        &[
            "train",
            "--no-ui",
            "--episodes",
            "4",
            "--out",
            o,
            "--set",
            "train.stages=[{map=\"env1\", episodes=2}]",
        ],
        "--episodes scales the paper's schedule; train.stages gives each stage its own episodes",
    );
    let file = dir.join("afile");
    std::fs::write(&file, "x").unwrap();
    refused(
        &[
            "reproduce",
            "--out",
            file.to_str().unwrap(),
            "--experiments",
            "1",
            "--seeds",
            "1",
        ],
        "afile: not a directory",
    );
    let csv = dir.join("empty.csv");
    std::fs::write(&csv, format!("{}\n", navtui::rl::train::CSV_HEADER)).unwrap();
    refused(
        &[
            "plot",
            "curves",
            csv.to_str().unwrap(),
            "-o",
            dir.join("c.png").to_str().unwrap(),
        ],
        "holds no episode (only its header)",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn saves_replace_only_regular_files_and_a_trace_never_writes_through_a_link() {
    let dir = std::env::temp_dir().join(format!("navtui-hostile-kinds-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let at = |n: &str| dir.join(n).to_str().unwrap().to_string();
    let kept = dir.join("kept.toml");
    std::fs::write(&kept, "name = \"kept\"\n").unwrap();
    std::os::unix::fs::symlink(&kept, dir.join("link.toml")).unwrap();
    // A socket stands in for a device: as root, a rename over /dev/null replaced it.
    let _socket = std::os::unix::net::UnixListener::bind(dir.join("sock.toml")).unwrap();
    for (name, says) in [
        ("link.toml", "is a symbolic link"),
        ("sock.toml", "not a regular file"),
    ] {
        let generate = [
            "maps",
            "generate",
            "--kind",
            "rooms",
            "--seed",
            "3",
            "-o",
            &at(name),
            "--force",
        ];
        refused(&generate, says);
    }
    assert!(
        std::fs::symlink_metadata(dir.join("link.toml"))
            .unwrap()
            .file_type()
            .is_symlink()
    );
    // A trace through a link to a file would overwrite the file (here the map it evaluates).
    let eval = |trace: &str, extra: &[&str]| {
        let args = [
            &["eval", "--no-ui", "--episodes", "1", "--controller", "apf"][..],
            &["--trace", trace],
            extra,
        ]
        .concat();
        navtui(&args)
    };
    let (code, err) = eval(&at("link.toml"), &[]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("exists; a trace never replaces a file"),
        "{err}"
    );
    std::os::unix::fs::symlink(dir.join("nowhere"), dir.join("dangling.jsonl")).unwrap();
    let (code, err) = eval(&at("dangling.jsonl"), &[]);
    assert_eq!(code, 1, "{err}");
    assert!(!dir.join("nowhere").exists());
    assert_eq!(std::fs::read_to_string(&kept).unwrap(), "name = \"kept\"\n");
    // An evaluation that fails takes its unfinished trace with it: the same command, fixed,
    // is not refused for a file the failure left.
    let t = at("t.jsonl");
    let (code, err) = eval(&t, &["--set", "sim.min_start_target_distance=1e9"]);
    assert_eq!(code, 1, "{err}");
    assert!(!dir.join("t.jsonl").exists(), "{err}");
    assert_eq!(eval(&t, &[]).0, 0);
    // A descriptor the caller opened is written to, though it leads to a file.
    let redirected = dir.join("redirected.jsonl");
    let status = Command::new(env!("CARGO_BIN_EXE_navtui"))
        .args([
            "eval",
            "--no-ui",
            "--episodes",
            "1",
            "--trace",
            "/dev/stdout",
            "--json",
        ])
        .stdout(std::fs::File::create(&redirected).unwrap())
        .stderr(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    let text = std::fs::read_to_string(&redirected).unwrap();
    assert!(text.starts_with("{\"type\":\"episode\""), "{text}");
    // A picture the user names is not replaced unasked; --force replaces it.
    let png = at("p.png");
    let plot = |extra: &[&str]| navtui(&[&["plot", "trace", &t, "-o", &png][..], extra].concat());
    assert_eq!(plot(&[]).0, 0);
    let (code, err) = plot(&[]);
    assert_eq!(code, 1);
    assert!(
        err.contains("p.png: exists (give --force to replace it)"),
        "{err}"
    );
    assert_eq!(plot(&["--force"]).0, 0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_run_stem_that_is_a_directory_and_files_that_are_not_files_are_refused_before_training() {
    let dir = std::env::temp_dir().join(format!("navtui-hostile-stem-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("run.safetensors")).unwrap();
    let d = dir.to_str().unwrap();
    refused(
        &["train", "--no-ui", "--episodes", "1", "--out", d],
        "give a file stem (e.g. runs/exp4), not a directory",
    );
    let run = dir.join("run");
    refused(
        &[
            "train",
            "--no-ui",
            "--episodes",
            "1",
            "--force",
            "--out",
            run.to_str().unwrap(),
        ],
        "run.safetensors: is a directory; only a regular file is replaced (the run at --out",
    );
    assert!(!dir.join("run.csv").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_config_value_an_experiment_would_replace_is_refused_at_its_line() {
    let dir = std::env::temp_dir().join(format!("navtui-hostile-preset-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("c.toml");
    let c = cfg.to_str().unwrap();
    let out = dir.join("r");
    let train = |exp: &str| {
        [
            "train",
            "--no-ui",
            "--experiment",
            exp,
            "--config",
            c,
            "--out",
            out.to_str().unwrap(),
            "--set",
            "sim.max_steps=0",
        ]
        .map(String::from)
    };
    fn args(v: &[String; 10]) -> Vec<&str> {
        v.iter().map(String::as_str).collect()
    }
    std::fs::write(
        &cfg,
        "[train]\nactor = \"flat\"\n[train.ddpg]\ngamma = 0.5\n",
    )
    .unwrap();
    refused(
        &args(&train("4")),
        "c.toml:2: train.actor = \"flat\" is what --experiment 4 sets to \"hierarchical\"",
    );
    std::fs::write(&cfg, "[sim]\nbeams = 20\n[train.ddpg]\ngamma = 0.5\n").unwrap();
    refused(
        &args(&train("5")),
        "c.toml:4: train.ddpg.gamma = 0.5 is what --experiment 5 sets to 0.97",
    );
    // A value the preset agrees with, or one it does not set, passes (on to the --set's
    // refusal, which shows that the file and the preset were both taken).
    std::fs::write(
        &cfg,
        "[train]\nactor = \"hierarchical\"\n[sim]\nbeams = 20\n",
    )
    .unwrap();
    refused(&args(&train("4")), "sim.max_steps must be positive, got 0");
    // A value out of range in a file is named with its line.
    std::fs::write(&cfg, "[train]\nepisodes = 10\n\n[sim]\nbeams = 1\n").unwrap();
    refused(
        &["eval", "--no-ui", "--config", c],
        "c.toml:5: sim.beams must be between 2 and",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn endless_episodes_empty_stages_and_evaluations_given_training_values_are_refused() {
    for (args, want) in [
        (
            &["eval", "--no-ui", "--set", "sim.max_steps=4000000000"][..],
            "sim.max_steps must be at most 100000, got 4000000000",
        ),
        (
            &[
                "train",
                "--no-ui",
                "--out",
                "/nonexistent/never",
                "--set",
                "train.stages=[{map=\"env1\", episodes=0}]",
            ],
            "train.stages: 0 episodes on env1, at least 1 a stage",
        ),
        (
            &[
                "train",
                "--no-ui",
                "--out",
                "/nonexistent/never",
                "--set",
                "train.stages=[]",
            ],
            "train.stages = [] names no stage",
        ),
        (
            &["eval", "--no-ui", "--set", "train.ddpg.gamma=0.5"],
            "eval --no-ui does not use train.* (--set train.ddpg.gamma)",
        ),
        (
            &["eval", "--no-ui", "--set", "sim.grid_cell=1e-300"],
            "cells of 1e-300 units",
        ),
        (
            &[
                "train",
                "--no-ui",
                "--out",
                "/nonexistent/never",
                "--set",
                "train.actor_average=1e-300",
            ],
            "in [1e-6, 1], got 1e-300",
        ),
    ] {
        refused(args, want);
    }
    // Every range error writes a huge or tiny value with an exponent, not 300 digits.
    for (set, want) in [
        ("sim.max_turn_deg=1e300", "at most 180, got 1e300"),
        ("sim.fov_deg=1e300", "at most 360, got 1e300"),
        ("sim.hard_starts=1e300", "between 0 and 1, got 1e300"),
        (
            "sim.reward.geodesic_margin=1e-300",
            "geodesic_margin = 1e-300 needs",
        ),
        ("train.demos=1e300", "between 0 and 1, got 1e300"),
        ("train.ddpg.demo_bc=1e300", "got 1e300"),
        ("train.ddpg.pre_tanh_cost=1e300", "got 1e300"),
        ("train.ddpg.actor_lr=1e300", "got actor_lr 1e300"),
        ("train.ddpg.priority_beta=1e-300", "priority_beta (1e-300)"),
    ] {
        // One episode into a temp stem, should a value ever pass.
        let out = std::env::temp_dir().join(format!("navtui-range-{}", std::process::id()));
        refused(
            &[
                "train",
                "--no-ui",
                "--episodes",
                "1",
                "--out",
                out.join("x").to_str().unwrap(),
                "--set",
                set,
            ],
            want,
        );
        assert!(!out.exists(), "{set}: nothing written");
    }
}
