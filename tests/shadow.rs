//! Shadow actors (`train.shadow_actors`) through the library API and the binary: the run's
//! own episodes, critic and actor are unchanged by them, a run with them resumes and forks
//! byte for byte, and the ensemble's files steer exactly as the ensemble its selection scored.

mod common;
use common::{edit_checkpoint, same_files, succeeds};

use navtui::config::Config;
use navtui::controller::{Controller, Ensemble};
use navtui::headless::train::{Outputs, run};
use navtui::mapgen::MapSource;
use navtui::policy::Policy;
use navtui::rl::train::Trainer;
use std::path::Path;
use std::process::Command;
use std::sync::atomic::AtomicBool;

/// `common::small`'s run of 8 episodes with `shadows` shadow actors, selecting often.
fn small(shadows: usize) -> Config {
    let mut c = common::small(8);
    c.train.select_every = 2;
    c.train.select_episodes = 6;
    c.train.ddpg.warmup = 60;
    c.train.actor_average = 1e-2;
    c.train.shadow_actors = shadows;
    c.sim.max_steps = 60;
    c
}

fn train(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_navtui"));
    c.args(["train", "--no-ui"]).args(args);
    c
}

fn params(path: &Path) -> Vec<f32> {
    Policy::load(path.to_str().unwrap(), &Config::default().sim)
        .unwrap()
        .params
}

#[test]
fn shadow_actors_change_nothing_of_the_run_and_it_resumes_byte_for_byte() {
    let dir = common::tmp_dir("shadow", "resume");
    let conf = |name: &str, shadows| {
        let p = dir.join(name);
        std::fs::write(&p, small(shadows).to_toml()).unwrap();
        p.to_str().unwrap().to_string()
    };
    let (plain, shadowed) = (conf("plain-cfg.toml", 0), conf("shadowed-cfg.toml", 2));
    let at = |stem: &str| dir.join(stem).to_str().unwrap().to_string();
    let run = |conf: &str, stem: &str, extra: &[&str]| {
        succeeds(train(&["--config", conf, "--seed", "3", "--out", &at(stem)]).args(extra));
    };
    run(&plain, "plain", &[]);
    run(&shadowed, "whole", &[]);
    run(&shadowed, "part", &["--stop-after", "3"]);
    succeeds(&mut train(&["--resume", &at("part.ckpt.safetensors")]));
    let members: Vec<String> = (1..=3)
        .map(|i| format!("ensemble-{i}.safetensors"))
        .collect();
    let mut exts = vec![
        "safetensors",
        "last.safetensors",
        "csv",
        "selections.csv",
        "ensemble-selections.csv",
    ];
    exts.extend(members.iter().map(String::as_str));
    same_files(&dir, "whole", "part", &exts, "stopped and resumed");
    // The run's own files are the plain run's: the shadows never act nor feed the critic.
    same_files(&dir, "plain", "whole", &exts[..4], "with shadows");
    assert!(!dir.join("plain.ensemble-1.safetensors").exists());
    assert!(!dir.join("plain.ensemble-selections.csv").exists());
    assert!(!dir.join("whole.ensemble-4.safetensors").exists());
    // Each member is its own actor.
    let m: Vec<Vec<f32>> = (1..=3)
        .map(|i| params(&dir.join(format!("whole.ensemble-{i}.safetensors"))))
        .collect();
    assert!(m[0] != m[1] && m[1] != m[2] && m[0] != m[2]);
    let log = std::fs::read_to_string(dir.join("whole.ensemble-selections.csv")).unwrap();
    assert_eq!(log.lines().count(), 1 + 4, "{log}");
}

#[test]
fn the_ensembles_files_steer_as_the_ensemble_its_selection_scored() {
    let dir = common::tmp_dir("shadow", "files");
    let mut t = Trainer::new(small(2), 5).unwrap();
    let out = Outputs {
        stem: dir.join("run"),
    };
    run(&mut t, &out, None, &AtomicBool::new(false), false).unwrap();
    let best = t.best_ensemble.clone().expect("a best ensemble");
    let members: Vec<Box<dyn Controller>> = (1..=3)
        .map(|i| {
            let path = out.member(i);
            let p = Policy::load(path.to_str().unwrap(), &t.cfg.sim).unwrap();
            let member: Box<dyn Controller> =
                Box::new(p.controller(format!("member {i}"), &t.cfg.sim));
            member
        })
        .collect();
    let set = MapSource::resolve_set(&t.cfg.train.select_map, "select_map").unwrap();
    let report = navtui::eval::evaluate_source(
        &set[0],
        &t.cfg.sim,
        &Ensemble::new(members),
        t.cfg.train.select_episodes,
        t.cfg.train.select_seed,
        None,
        &|_| {},
    )
    .unwrap();
    assert_eq!(report, best.report);
    // Member 1 is the actor as the ensemble was taken; the members' files say when.
    let meta = navtui::policy::PolicyMeta::read(&out.member(2)).unwrap();
    assert_eq!(meta.episodes_trained, best.episode);
    assert!(
        meta.evaluation.is_none(),
        "it scored the ensemble, not the member"
    );
    assert!(params(&out.member(1)) == best.params[..t.agent.actor.n_params]);
}

#[test]
fn a_fork_that_adds_shadows_leaves_the_runs_own_episodes_as_they_were() {
    let dir = common::tmp_dir("shadow", "fork");
    let mut cfg = small(0);
    cfg.train.episodes = 10;
    cfg.train.stages = vec![
        navtui::rl::train::StageConfig {
            map: "env1".into(),
            episodes: 4,
        },
        navtui::rl::train::StageConfig {
            map: "env2".into(),
            episodes: 6,
        },
    ];
    cfg.train.stage_checkpoints = true;
    let conf = dir.join("cfg.toml");
    std::fs::write(&conf, cfg.to_toml()).unwrap();
    let at = |stem: &str| dir.join(stem).to_str().unwrap().to_string();
    let conf = conf.to_str().unwrap();
    succeeds(&mut train(&[
        "--config",
        conf,
        "--seed",
        "2",
        "--out",
        &at("parent"),
    ]));
    let ep4 = at("parent.ep4.ckpt.safetensors");
    let add = ["--set", "train.shadow_actors=2"];
    succeeds(train(&["--fork", &ep4, "--out", &at("fork"), "--stop-after", "3"]).args(add));
    succeeds(&mut train(&["--resume", &at("fork.ckpt.safetensors")]));
    same_files(
        &dir,
        "parent",
        "fork",
        &["safetensors", "last.safetensors", "csv", "selections.csv"],
        "a fork adding shadows",
    );
    // The ensemble is chosen from the fork's episode on.
    let log = std::fs::read_to_string(dir.join("fork.ensemble-selections.csv")).unwrap();
    let episodes: Vec<&str> = log
        .lines()
        .skip(1)
        .map(|l| &l[..l.find(',').unwrap()])
        .collect();
    assert_eq!(episodes, ["6", "8", "10"], "{log}");
    let meta = navtui::policy::PolicyMeta::read(&dir.join("fork.ensemble-3.safetensors")).unwrap();
    assert_eq!(meta.forks[0].changes, ["train.shadow_actors: 0 → 2"]);
    // A fork of the fork with fewer shadows keeps the first ones' training and chooses its
    // ensemble afresh; one with more starts the new ones from their own initialisation.
    let ckpt = at("part.ckpt.safetensors");
    succeeds(
        train(&[
            "--fork",
            &at("parent.ep4.ckpt.safetensors"),
            "--out",
            &at("part"),
        ])
        .args(["--stop-after", "2"])
        .args(add),
    );
    for (n, stem) in [(1, "fewer"), (3, "more")] {
        let set = format!("train.shadow_actors={n}");
        succeeds(&mut train(&[
            "--fork",
            &ckpt,
            "--out",
            &at(stem),
            "--set",
            &set,
        ]));
        let log =
            std::fs::read_to_string(dir.join(format!("{stem}.ensemble-selections.csv"))).unwrap();
        // Its own log: the rows before the fork scored the other ensemble.
        let row = log.lines().nth(1).unwrap();
        assert!(
            row.starts_with("8,") && row.ends_with(",1"),
            "{stem}: {log}"
        );
        assert!(
            dir.join(format!("{stem}.ensemble-{}.safetensors", n + 1))
                .exists()
        );
        assert!(
            !dir.join(format!("{stem}.ensemble-{}.safetensors", n + 2))
                .exists()
        );
        same_files(&dir, "parent", stem, &["csv", "selections.csv"], stem);
    }
}

#[test]
fn a_checkpoint_whose_shadow_records_do_not_add_up_is_refused_with_the_reason() {
    let dir = common::tmp_dir("shadow", "hostile");
    let mut t = Trainer::new(small(2), 1).unwrap();
    let out = Outputs {
        stem: dir.join("run"),
    };
    run(&mut t, &out, Some(4), &AtomicBool::new(false), false).unwrap();
    let (ckpt, edited) = (out.checkpoint(), dir.join("edited.ckpt.safetensors"));
    let refused = |key: &str, edit: &dyn Fn(&str) -> String, why: &str| {
        edit_checkpoint(&ckpt, &edited, key, edit);
        let Err(e) = navtui::rl::checkpoint::load(&edited) else {
            panic!("{why}: an edited checkpoint loaded")
        };
        assert!(e.to_string().contains(why), "{e}");
    };
    fn state(f: impl Fn(&mut serde_json::Value)) -> impl Fn(&str) -> String {
        move |c: &str| {
            let mut v: serde_json::Value = serde_json::from_str(c).unwrap();
            f(&mut v);
            v.to_string()
        }
    }
    let counts = |v: &mut serde_json::Value, n: usize| {
        let t = v["shadow_adam_t"][0].clone();
        v["shadow_adam_t"] = vec![t; n].into();
    };
    refused(
        "state",
        &state(|v| counts(v, 3)),
        "holds 3 shadow actors' states",
    );
    refused(
        "state",
        &state(|v| counts(v, 1_000_000)),
        "holds 1000000 shadow",
    );
    refused(
        "state",
        &state(|v| v["shadow_adam_t"][1] = u64::MAX.into()),
        "an optimiser's step count 18446744073709551615 is over",
    );
    refused(
        "state",
        &state(|v| v["actor_adam_t"] = (v["updates"].as_u64().unwrap() + 1).into()),
        "is over the run's",
    );
    refused(
        "state",
        &state(|v| {
            v.as_object_mut()
                .unwrap()
                .remove("best_ensemble")
                .map(drop)
                .unwrap()
        }),
        "holds a best ensemble's weights, but no record of it",
    );
    refused(
        "config",
        &|c: &str| c.replace("shadow_actors = 2", "shadow_actors = 3"),
        "train.shadow_actors = 3",
    );
    let _ = std::fs::remove_dir_all(&dir);
}
