//! `navtui reproduce` end to end on a tiny budget (2 experiments × 2 seeds): the table lists
//! every run; a study killed mid-way and run again ends byte-identical to an uninterrupted
//! one; `--plan` prints the train commands that, run by hand, give the same files; and
//! `--collect` rebuilds the same table. And `navtui plot`: real PNG and SVG pictures.

mod common;
use common::succeeds;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_navtui");

fn tmp(name: &str) -> PathBuf {
    common::tmp_dir("repro", name)
}

/// Small networks, frequent selection and checkpoints: a real run in well under a second.
fn tiny_config(dir: &Path) -> PathBuf {
    let p = dir.join("tiny.toml");
    std::fs::write(
        &p,
        "[train]\nselect_every = 5\nselect_episodes = 4\ncheckpoint_every = 2\n\
         [train.net]\nobstacle = [16, 8]\ngoal = [16, 8]\ntrunk = [16, 16]\ncritic = [32, 16]\n",
    )
    .unwrap();
    p
}

fn study_args(out: &Path, cfg: &Path) -> Vec<String> {
    [
        "reproduce",
        "--no-ui",
        "--out",
        out.to_str().unwrap(),
        "--experiments",
        "1,4",
        "--seeds",
        "1,2",
        "--episodes",
        "30",
        "--jobs",
        "2",
        "--eval-episodes",
        "3",
        "--config",
        cfg.to_str().unwrap(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

const RUNS: [&str; 4] = ["exp1-seed1", "exp1-seed2", "exp4-seed1", "exp4-seed2"];

/// The run files that must match byte for byte (the `.toml` metadata hold wall times).
fn same_runs(a: &Path, b: &Path) {
    for r in RUNS {
        for ext in [
            ".csv",
            ".selections.csv",
            ".safetensors",
            ".last.safetensors",
            ".config.toml",
        ] {
            let (x, y) = (a.join(format!("{r}{ext}")), b.join(format!("{r}{ext}")));
            let norm = |p: &Path| {
                // The two-thread switch changes no result; where jobs < cores it is on.
                String::from_utf8_lossy(&std::fs::read(p).unwrap())
                    .replace("parallel_update = true", "parallel_update = false")
            };
            assert!(norm(&x) == norm(&y), "{} differs", y.display());
        }
    }
}

/// table2.json without its wall times.
fn table(dir: &Path) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("table2.json")).unwrap()).unwrap();
    for e in v["experiments"].as_array_mut().unwrap() {
        for s in e["seeds"].as_array_mut().unwrap() {
            s["wall_time_s"] = serde_json::Value::Null;
        }
    }
    v
}

#[test]
fn reproduce_resumes_plans_and_collects_to_the_same_files() {
    let root = tmp("study");
    let cfg = tiny_config(&root);
    let (a, b, c) = (root.join("a"), root.join("b"), root.join("c"));

    succeeds(Command::new(BIN).args(study_args(&a, &cfg)));
    let md = std::fs::read_to_string(a.join("table2.md")).unwrap();
    for r in RUNS {
        assert!(md.contains(&format!("| {r} |")), "{r} missing:\n{md}");
    }
    for row in [
        "`apf` controller",
        "`straight` controller",
        "planner ceiling",
        "paper, experiment 4",
    ] {
        assert!(md.contains(row), "{row} missing:\n{md}");
    }
    for f in [
        "curves.png",
        "curves.svg",
        "trajectories-env1.png",
        "trajectories-random20.png",
    ] {
        assert!(a.join(f).is_file(), "{f}");
    }

    // Killed (SIGKILL) as soon as its first checkpoint is on disk, then run again.
    let mut child = Command::new(BIN)
        .args(study_args(&b, &cfg))
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    while !b.join("exp1-seed1.ckpt.safetensors").exists()
        && !b.join("exp1-seed2.ckpt.safetensors").exists()
        && started.elapsed().as_secs() < 60
    {
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let killed_early = !b.join("table2.md").exists();
    succeeds(Command::new(BIN).args(study_args(&b, &cfg)));
    same_runs(&a, &b);
    assert_eq!(table(&a), table(&b));
    assert!(killed_early, "the kill came too late to test a resume");

    // --plan: one train command per run; run by hand, then --collect.
    let plan = succeeds(Command::new(BIN).args(study_args(&c, &cfg)).arg("--plan"));
    let lines: Vec<String> = String::from_utf8(plan.stdout)
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect();
    assert_eq!(lines.len(), 4, "{lines:?}");
    assert!(!c.exists(), "--plan writes nothing");
    std::fs::create_dir_all(&c).unwrap();
    for l in &lines {
        let words: Vec<&str> = l.split(' ').collect();
        assert_eq!(&words[..3], ["navtui", "train", "--no-ui"], "{l}");
        succeeds(Command::new(BIN).args(&words[1..]));
    }
    succeeds(Command::new(BIN).args([
        "reproduce",
        "--collect",
        "--out",
        c.to_str().unwrap(),
        "--eval-episodes",
        "3",
    ]));
    same_runs(&a, &c);
    assert_eq!(table(&a), table(&c));

    // And --collect on a finished study rebuilds the same table.
    std::fs::remove_file(a.join("table2.json")).unwrap();
    succeeds(
        Command::new(BIN)
            .args(["reproduce", "--collect", "--eval-episodes", "3", "--out"])
            .arg(&a),
    );
    assert_eq!(table(&a), table(&b));
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn reproduce_refuses_what_it_cannot_use() {
    let root = tmp("refuse");
    let out = root.join("s");
    let o = out.to_str().unwrap();
    for (args, want) in [
        (vec!["--map", "env2"], "unexpected argument '--map'"),
        (
            vec!["--policy", "default"],
            "unexpected argument '--policy'",
        ),
        (vec!["--experiments", "1,1"], "listed twice"),
        (vec!["--jobs", "0"], "--jobs must be between 1 and 64"),
        (vec!["--experiments", "6"], "6 is not in 1..=5"),
    ] {
        let r = Command::new(BIN)
            .args(["reproduce", "--out", o])
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success() && err.contains(want), "{args:?}: {err}");
    }
    let r = Command::new(BIN)
        .args(["reproduce", "--collect", "--out", o])
        .output()
        .unwrap();
    assert_eq!(r.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&r.stderr).contains("no such study directory"));
    for (args, want) in [
        (
            vec!["--collect", "--set", "sim.max_steps=50"],
            "drop --config and --set",
        ),
        (
            vec!["--plan", "--jobs", "0"],
            "--jobs must be between 1 and 64",
        ),
        (
            vec!["--plan", "--eval-episodes", "0"],
            "--eval-episodes must be between 1",
        ),
        (
            vec!["--plan", "--set", "sim.beams=10000"],
            "sim.beams must be between 2 and 1000",
        ),
    ] {
        let r = Command::new(BIN)
            .args(["reproduce", "--out", o])
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(
            r.status.code() == Some(1) && err.contains(want),
            "{args:?}: {err}"
        );
        assert!(r.stdout.is_empty(), "{args:?} printed a plan");
    }
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn an_evaluation_is_reused_only_for_the_same_policy_and_world() {
    let root = tmp("cache");
    let cfg = tiny_config(&root);
    let s = root.join("s");
    let run = |extra: &[&str]| {
        succeeds(
            Command::new(BIN)
                .args([
                    "reproduce",
                    "--out",
                    s.to_str().unwrap(),
                    "--config",
                    cfg.to_str().unwrap(),
                ])
                .args([
                    "--experiments",
                    "1",
                    "--seeds",
                    "1",
                    "--episodes",
                    "6",
                    "--eval-episodes",
                    "2",
                ])
                .args(extra),
        );
    };
    let key = |name: &str| -> serde_json::Value {
        let doc: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(s.join(name)).unwrap()).unwrap();
        doc["key"].clone()
    };
    run(&[]);
    let (run_key, apf_key) = (key("exp1-seed1.eval.json"), key("apf.eval.json"));
    assert!(run_key.is_string() && apf_key.is_string());
    // The same study again: everything reused.
    run(&[]);
    assert_eq!(
        (key("exp1-seed1.eval.json"), key("apf.eval.json")),
        (run_key.clone(), apf_key.clone())
    );
    // The run retrained under another world, its old evaluation left behind: not reused.
    for f in std::fs::read_dir(&s).unwrap() {
        let p = f.unwrap().path();
        let n = p.file_name().unwrap().to_string_lossy().into_owned();
        if n.starts_with("exp1-seed1.") && !n.ends_with(".eval.json") {
            std::fs::remove_file(p).unwrap();
        }
    }
    run(&["--set", "sim.max_steps=50"]);
    assert_ne!(key("exp1-seed1.eval.json"), run_key);
    assert_ne!(key("apf.eval.json"), apf_key);
    let _ = std::fs::remove_dir_all(&root);
}

/// A decoded PNG: width, height and RGB(A) pixels.
fn decode(path: &Path) -> (u32, u32, usize, Vec<u8>) {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    (info.width, info.height, info.color_type.samples(), buf)
}

#[test]
fn plot_draws_paths_where_the_trace_says_and_curves_as_svg() {
    let dir = tmp("plot");
    let trace = dir.join("t.jsonl");
    succeeds(
        Command::new(BIN)
            .args([
                "eval",
                "--no-ui",
                "--map",
                "env1",
                "--controller",
                "apf",
                "--episodes",
                "3",
                "--trace",
            ])
            .arg(&trace),
    );
    let png = dir.join("paths.png");
    succeeds(
        Command::new(BIN)
            .args(["plot", "trace"])
            .arg(&trace)
            .arg("-o")
            .arg(&png),
    );
    let (w, h, samples, px) = decode(&png);
    let size = [800.0, 800.0];
    assert_eq!((w, h), navtui::report::plot::trajectory_size(size));
    let at = |x: u32, y: u32| {
        let i = (y as usize * w as usize + x as usize) * samples;
        px[i..i + 3].to_vec()
    };
    // Background: a free corner of the map's interior.
    let (bx, by) = navtui::report::plot::trajectory_pixel(size, [400.0, 790.0]);
    assert_eq!(at(bx, by), vec![255, 255, 255]);
    // Points along every path (skipping the start, drawn in black) are coloured.
    let text = std::fs::read_to_string(&trace).unwrap();
    let mut checked = 0;
    for (i, line) in text.lines().enumerate() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        if v["type"] != "step" || i % 7 != 0 {
            continue;
        }
        let p = [
            v["pose"][0].as_f64().unwrap(),
            v["pose"][1].as_f64().unwrap(),
        ];
        let (x, y) = navtui::report::plot::trajectory_pixel(size, p);
        let coloured = (x.saturating_sub(1)..=x + 1)
            .flat_map(|x| (y.saturating_sub(1)..=y + 1).map(move |y| (x, y)))
            .any(|(x, y)| at(x, y) != vec![255, 255, 255]);
        assert!(coloured, "no path drawn at {p:?} (pixel {x}, {y})");
        checked += 1;
    }
    assert!(checked > 5);

    // Curves from a training log, as SVG: a well-formed document.
    let cfg = tiny_config(&dir);
    let run = dir.join("r");
    succeeds(
        Command::new(BIN)
            .args([
                "train",
                "--no-ui",
                "--experiment",
                "2",
                "--episodes",
                "12",
                "--config",
            ])
            .arg(&cfg)
            .arg("--out")
            .arg(&run),
    );
    let svg = dir.join("c.svg");
    succeeds(
        Command::new(BIN)
            .args(["plot", "curves"])
            .arg(dir.join("r.csv"))
            .arg("-o")
            .arg(&svg),
    );
    let s = std::fs::read_to_string(&svg).unwrap();
    assert!(
        s.trim_start().starts_with("<svg") && s.trim_end().ends_with("</svg>"),
        "{s:.200}"
    );
    let opened = s.matches("<g").count() + s.matches("<svg").count();
    let closed = s.matches("</g>").count() + s.matches("</svg>").count();
    assert_eq!(opened, closed, "unbalanced groups");
    assert!(
        s.contains("<polyline") || s.contains("<path"),
        "no line drawn"
    );

    // Refusals: a wrong extension, a file that is not a log, a flag plot does not use.
    for (args, want) in [
        (
            vec!["plot", "curves", trace.to_str().unwrap(), "-o", "x.png"],
            "not a training log",
        ),
        (
            vec!["plot", "trace", trace.to_str().unwrap(), "-o", "x.jpg"],
            "must end in .png or .svg",
        ),
        (
            vec!["plot", "trace", cfg.to_str().unwrap(), "-o", "x.png"],
            "not JSON",
        ),
        (
            vec![
                "--map",
                "env1",
                "plot",
                "trace",
                trace.to_str().unwrap(),
                "-o",
                "x.png",
            ],
            "plot does not use --map",
        ),
    ] {
        let r = Command::new(BIN)
            .args(&args)
            .current_dir(&dir)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(
            r.status.code() == Some(1) && err.contains(want),
            "{args:?}: {err}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_signal_once_the_runs_are_trained_ends_the_study_at_once() {
    // Nothing is left to save: the evaluations and tables are made again by the same command.
    let root = tmp("signal");
    let cfg = tiny_config(&root);
    let out = root.join("s");
    let mut cmd = Command::new(BIN);
    cmd.args([
        "reproduce",
        "--no-ui",
        "--out",
        out.to_str().unwrap(),
        "--experiments",
        "1",
        "--seeds",
        "1",
        "--episodes",
        "10",
        // Evaluations of minutes.
        "--eval-episodes",
        "1000000",
        "--config",
        cfg.to_str().unwrap(),
    ])
    .stderr(Stdio::piped());
    let mut child = common::with_stop_signals(&mut cmd, &[]).spawn().unwrap();
    let err = std::io::BufReader::new(child.stderr.take().unwrap());
    let mut said = Vec::new();
    for line in std::io::BufRead::lines(err) {
        let line = line.unwrap();
        let trained = line.contains("exp1-seed1: finished");
        said.push(line);
        if trained {
            break;
        }
    }
    common::send(child.id(), "TERM");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("still evaluating 20 s after SIGTERM: {said:?}");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    assert_eq!(status.code(), Some(143), "{said:?}");
    assert!(out.join("exp1-seed1.safetensors").is_file());
    assert!(!out.join("table2.md").exists());
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn runs_with_shadow_actors_add_their_ensembles_to_the_table() {
    let dir = tmp("shadows");
    let cfg = tiny_config(&dir);
    let out = dir.join("study");
    let mut args = study_args(&out, &cfg);
    let at = args.iter().position(|a| a == "1,4").unwrap();
    args[at] = "4".into();
    args.extend(["--set".into(), "train.shadow_actors=1".into()]);
    succeeds(Command::new(BIN).args(&args));
    let t = table(&out);
    let rows = t["ensembles"].as_array().expect("ensemble rows");
    assert_eq!(rows.len(), 1);
    assert!(rows[0]["label"].as_str().unwrap().contains("ensemble"));
    let seeds = rows[0]["seeds"].as_array().unwrap();
    assert_eq!(seeds.len(), 2);
    let md = std::fs::read_to_string(out.join("table2.md")).unwrap();
    assert!(md.contains("| exp4-seed2 ensemble |"), "{md}");
    // Each seed's row is the members' ensemble on the protocol, as `eval --ensemble` reads it.
    for (i, s) in [1, 2].iter().enumerate() {
        let members = format!(
            "{0}/exp4-seed{s}.ensemble-1.safetensors,{0}/exp4-seed{s}.ensemble-2.safetensors",
            out.display()
        );
        let json = succeeds(Command::new(BIN).args([
            "eval",
            "--no-ui",
            "--json",
            "--map",
            "all",
            "--episodes",
            "3",
            "--ensemble",
            &members,
        ]))
        .stdout;
        let v: serde_json::Value = serde_json::from_slice(&json).unwrap();
        let success: Vec<f64> = v["maps"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["success"].as_f64().unwrap())
            .collect();
        let row: Vec<f64> = seeds[i]["maps"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m[0].as_f64().unwrap())
            .collect();
        assert_eq!(row, success, "seed {s}");
        let selected = seeds[i]["selected_at"].as_u64().unwrap();
        assert!(selected > 0 && selected.is_multiple_of(5), "{selected}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
