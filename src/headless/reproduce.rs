//! `navtui reproduce`: the paper's Table 2 by one command. Every (experiment, seed) pair is
//! one training run, exactly `navtui train --no-ui --experiment E --seed S --out
//! DIR/expE-seedS` with the same config, `--jobs` of them at a time; finished runs are
//! skipped and unfinished ones resumed from their checkpoints, so re-running the command
//! after a stop loses minutes. Then each run's selected actor, `apf`, `straight` and the
//! planner are evaluated on the paper's protocol (`--map all --seed 0`) and the table,
//! curves and trajectory pictures are written. `navtui plot` draws the same pictures from
//! files a user already has.

use super::train::{Outputs, Progress, run_with};
use crate::cli::{ConfigArgs, PlotArgs, PlotWhat, ReproduceArgs, SessionArgs, TrainArgs};
use crate::config::Config;
use crate::controller::Controller;
use crate::eval::MapReport;
use crate::fsio::write_atomic;
use crate::policy::PolicyMeta;
use crate::report::{self, RunResult, plot};
use anyhow::{Context, bail};
use std::collections::VecDeque;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

/// One training run of the study.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunSpec {
    pub experiment: u8,
    pub seed: u64,
}

impl RunSpec {
    pub fn name(&self) -> String {
        format!("exp{}-seed{}", self.experiment, self.seed)
    }
    fn outputs(&self, dir: &Path) -> Outputs {
        Outputs {
            stem: dir.join(self.name()),
        }
    }
}

/// Where a run stands.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Status {
    Finished,
    /// A checkpoint to go on from.
    Resume(PathBuf),
    /// Nothing usable yet (no files, or a start killed before its first checkpoint).
    Fresh,
}

/// Runs trained at once at most (each holds its replay memory).
const MAX_JOBS: usize = 64;

pub fn reproduce(session: &SessionArgs, args: &ReproduceArgs) -> anyhow::Result<i32> {
    session
        .refuse_unused("reproduce", &["--config", "--set"])
        .map_err(anyhow::Error::msg)?;
    let runs = runs(args)?;
    let cfg_of = |e: u8| -> anyhow::Result<Config> {
        let mut cfg = Config::load_with_experiment(session.files.config.as_deref(), Some(e))?;
        if let Some(n) = args.episodes {
            cfg.train.episodes = n;
        }
        let cfg = cfg.with_sets(&session.files.set)?;
        cfg.validate().map_err(anyhow::Error::msg)?;
        Ok(cfg)
    };
    if args.collect && (session.files.config.is_some() || !session.files.set.is_empty()) {
        bail!(
            "--collect evaluates each run under its own recorded config: drop --config and --set"
        );
    }
    // Checked before --plan prints commands that would fail.
    if let Some(j) = args.jobs
        && !(1..=MAX_JOBS).contains(&j)
    {
        bail!("--jobs must be between 1 and {MAX_JOBS}, not {j}");
    }
    check_eval_episodes(args)?;
    if !args.collect {
        for e in &args.experiments {
            cfg_of(*e)?;
        }
    }
    if args.plan {
        for r in &runs {
            println!("{}", command_line(r, args, session));
        }
        return Ok(0);
    }
    let dir = &args.out;
    if args.collect {
        if !dir.is_dir() {
            bail!("{}: no such study directory", dir.display());
        }
        if args.episodes.is_some() || args.jobs.is_some() {
            bail!("--collect trains nothing: drop --episodes and --jobs");
        }
        let found = finished_runs(dir)?;
        if found.is_empty() {
            bail!(
                "{}: holds no finished run (files expE-seedS.*)",
                dir.display()
            );
        }
        collect(dir, &found, args)?;
        return Ok(0);
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let jobs = args.jobs.unwrap_or(cores);
    if dir.exists() && !dir.is_dir() {
        bail!("{}: not a directory (the study's directory)", dir.display());
    }
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    // Decide every run's status before training any, so a mismatch stops the study at once.
    let mut todo = VecDeque::new();
    for r in &runs {
        let cfg = cfg_of(r.experiment)?;
        let status = status(&r.outputs(dir), &cfg)?;
        if status != Status::Finished {
            todo.push_back((*r, status));
        }
    }
    let threads2 = jobs.min(todo.len().max(1)) < cores;
    let stop = super::train::interrupt_flag()?;
    let interrupted = stop.raised();
    let terminal = std::io::stderr().is_terminal();
    let multi = indicatif::MultiProgress::new();
    if !terminal {
        multi.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let queue = Mutex::new(todo);
    let errors = Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| {
                loop {
                    if interrupted.load(Ordering::SeqCst) {
                        return;
                    }
                    let Some((r, status)) = queue.lock().expect("queue").pop_front() else {
                        return;
                    };
                    let bar = multi.add(indicatif::ProgressBar::new(0));
                    bar.set_style(
                        indicatif::ProgressStyle::with_template(
                            "{prefix:>14} {bar:24} {pos}/{len}  {msg}  eta {eta}",
                        )
                        .expect("a valid template"),
                    );
                    bar.set_prefix(r.name());
                    let progress = Progress { bar, lines: false };
                    match train_one(
                        &r,
                        &status,
                        dir,
                        session,
                        args,
                        threads2,
                        interrupted,
                        &progress,
                    ) {
                        Ok(Some(line)) => {
                            multi.remove(&progress.bar);
                            if terminal {
                                let _ = multi.println(&line);
                            } else {
                                crate::say!("{line}");
                            }
                        }
                        Ok(None) => multi.remove(&progress.bar),
                        Err(e) => {
                            multi.remove(&progress.bar);
                            crate::say!("{}: {e:#}", r.name());
                            errors.lock().expect("errors").push(r.name());
                        }
                    }
                }
            });
        }
    });
    if interrupted.load(Ordering::SeqCst) {
        crate::say!("interrupted: checkpoints saved; run the same command again to go on");
        return Ok(crate::signals::exit_code());
    }
    // The evaluations and tables that follow are made again by the same command.
    stop.nothing_to_save();
    let errors = errors.into_inner().expect("errors");
    if !errors.is_empty() {
        bail!("{} run(s) failed: {}", errors.len(), errors.join(", "));
    }
    collect(dir, &runs, args)?;
    Ok(0)
}

/// The study's runs in order: experiments outer, seeds inner.
fn runs(args: &ReproduceArgs) -> anyhow::Result<Vec<RunSpec>> {
    let mut out = Vec::new();
    for &e in &args.experiments {
        for &s in &args.seeds {
            let r = RunSpec {
                experiment: e,
                seed: s,
            };
            if out.contains(&r) {
                bail!("{} is listed twice (--experiments/--seeds)", r.name());
            }
            out.push(r);
        }
    }
    Ok(out)
}

/// The `navtui train` command a run is (for `--plan`), shell-quoted.
fn command_line(r: &RunSpec, args: &ReproduceArgs, session: &SessionArgs) -> String {
    let mut words = vec![
        "navtui".to_string(),
        "train".into(),
        "--no-ui".into(),
        "--experiment".into(),
        r.experiment.to_string(),
        "--seed".into(),
        r.seed.to_string(),
        "--out".into(),
        r.outputs(&args.out).stem.display().to_string(),
    ];
    if let Some(n) = args.episodes {
        words.extend(["--episodes".into(), n.to_string()]);
    }
    if let Some(c) = &session.files.config {
        words.extend(["--config".into(), c.display().to_string()]);
    }
    for s in &session.files.set {
        words.extend(["--set".into(), s.clone()]);
    }
    words
        .iter()
        .map(|w| shell_quote(w))
        .collect::<Vec<_>>()
        .join(" ")
}

fn shell_quote(w: &str) -> String {
    if !w.is_empty()
        && w.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=,:+@".contains(c))
    {
        w.to_string()
    } else {
        format!("'{}'", w.replace('\'', "'\\''"))
    }
}

/// Episodes the config's schedule has in all.
fn total_episodes(cfg: &Config) -> u64 {
    cfg.train.stage_plan().iter().map(|s| s.episodes).sum()
}

fn status(out: &Outputs, cfg: &Config) -> anyhow::Result<Status> {
    let any = out.all().iter().any(|p| p.exists());
    if !any {
        return Ok(Status::Fresh);
    }
    // The run's own record of its config must be this study's: a study never mixes runs
    // made under different settings (the two-thread switch aside, which changes no result).
    let recorded = out.config();
    if recorded.exists() {
        let mut theirs = Config::load(&recorded)?;
        theirs.train.parallel_update = cfg.train.parallel_update;
        if &theirs != cfg {
            bail!(
                "{}: this run was made with another config than the study's (compare it with the flags given); move it away or use another --out",
                recorded.display()
            );
        }
    }
    let done = PolicyMeta::read(&out.last())
        .is_ok_and(|m| m.episodes_trained >= total_episodes(cfg))
        && PolicyMeta::read(&out.policy()).is_ok();
    if done {
        return Ok(Status::Finished);
    }
    if out.checkpoint().exists() {
        return Ok(Status::Resume(out.checkpoint()));
    }
    Ok(Status::Fresh)
}

/// Trains (or resumes) one run. Returns its one-line summary when it finished.
#[allow(clippy::too_many_arguments)]
fn train_one(
    r: &RunSpec,
    status: &Status,
    dir: &Path,
    session: &SessionArgs,
    args: &ReproduceArgs,
    threads2: bool,
    interrupted: &AtomicBool,
    progress: &Progress,
) -> anyhow::Result<Option<String>> {
    let out = r.outputs(dir);
    let (mut t, out) = match status {
        Status::Resume(ckpt) => super::train::build(
            &SessionArgs::default(),
            &TrainArgs {
                no_ui: true,
                experiment: None,
                seed: None,
                out: None,
                episodes: None,
                resume: Some(ckpt.clone()),
                threads2,
                precision: None,
                stop_after: None,
                fork: None,
                force: false,
                files: ConfigArgs::default(),
                mouse: false,
            },
        )?,
        _ => super::train::build(
            session,
            &TrainArgs {
                threads2,
                // What is there is this study's own unfinished start (its config was checked).
                force: true,
                ..train_args(r, &out, args)
            },
        )?,
    };
    let started = std::time::Instant::now();
    let ended = run_with(&mut t, &out, None, interrupted, progress)?;
    // The run's wall time, over this process and any it resumed from.
    let seconds = t.prior_seconds + started.elapsed().as_secs_f64();
    if ended != super::train::Ended::Finished {
        return Ok(None);
    }
    let sel = t.best.as_ref().map_or("no selection".to_string(), |b| {
        format!(
            "selected at episode {} ({} {:.1}%)",
            b.episode,
            b.report.map,
            100.0 * b.report.success
        )
    });
    Ok(Some(format!(
        "{}: finished, {} episodes, {} steps, {:.0} s; {sel}",
        r.name(),
        t.episode,
        t.total_steps,
        seconds
    )))
}

fn train_args(r: &RunSpec, out: &Outputs, args: &ReproduceArgs) -> TrainArgs {
    TrainArgs {
        no_ui: true,
        experiment: Some(r.experiment),
        seed: Some(r.seed),
        out: Some(out.stem.clone()),
        episodes: args.episodes,
        resume: None,
        threads2: false,
        precision: None,
        stop_after: None,
        fork: None,
        force: false,
        files: ConfigArgs::default(),
        mouse: false,
    }
}

/// The finished runs a directory holds (`expE-seedS.last.toml` saying all episodes done).
fn finished_runs(dir: &Path) -> anyhow::Result<Vec<RunSpec>> {
    let mut found = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("{}: cannot list", dir.display()))? {
        let name = e?.file_name().to_string_lossy().into_owned();
        let Some(stem) = name.strip_suffix(".config.toml") else {
            continue;
        };
        let Some((e, s)) = stem.strip_prefix("exp").and_then(|x| x.split_once("-seed")) else {
            continue;
        };
        let (Ok(experiment), Ok(seed)) = (e.parse::<u8>(), s.parse::<u64>()) else {
            continue;
        };
        let r = RunSpec { experiment, seed };
        let out = r.outputs(dir);
        let cfg = Config::load(&out.config())?;
        if matches!(status(&out, &cfg)?, Status::Finished) {
            found.push(r);
        } else {
            crate::say!("{}: not finished, left out", out.stem.display());
        }
    }
    found.sort_by_key(|r| (r.experiment, r.seed));
    Ok(found)
}

/// Evaluates (or reuses the evaluation of) every run and the baselines, then writes the
/// tables and pictures.
fn collect(dir: &Path, runs: &[RunSpec], args: &ReproduceArgs) -> anyhow::Result<()> {
    let mut maps = super::resolve_maps("all")?;
    if args.held_out {
        maps.extend(super::resolve_maps("gen:mixed")?);
    }
    check_eval_episodes(args)?;
    let n = args.eval_episodes;
    // The runs' sim config (all runs of a study share it); baselines run under the same.
    let first = runs.first().context("no runs")?.outputs(dir);
    let sim = Config::load(&first.config())?.sim;
    let (mut results, mut ensembles) = (Vec::new(), Vec::new());
    for r in runs {
        let out = r.outputs(dir);
        let cfg = Config::load(&out.config())?;
        if cfg.sim != sim {
            bail!(
                "{}: its [sim] differs from {}'s; a table compares runs under one world",
                out.config().display(),
                first.config().display()
            );
        }
        let path = dir.join(format!("{}.eval.json", r.name()));
        let weights = out.policy();
        let bytes = policy_bytes(&weights)?;
        let reports = cached_eval(&path, &maps, &sim, n, &bytes, || {
            crate::policy::load_controller(&weights.display().to_string(), &sim)
        })?;
        let meta = PolicyMeta::read(&out.policy())?;
        let last = PolicyMeta::read(&out.last())?;
        let csv =
            crate::fsio::read_text_limited(&out.csv(), crate::fsio::LOG_LIMIT, "a training log")
                .with_context(|| format!("{}: cannot read", out.csv().display()))?;
        let result = RunResult {
            experiment: r.experiment,
            seed: r.seed,
            selected_at: meta.evaluation.as_ref().map(|e| e.at_episode),
            episodes: last.episodes_trained,
            steps: last.steps_trained,
            wall_time_s: last.wall_time_s,
            curriculum_switch: curriculum_switch(&cfg),
            curve: report::success_curve(&csv, 100)
                .with_context(|| format!("{}", out.csv().display()))?,
            reports,
        };
        // A run with shadow actors: its best ensemble too, on the same maps.
        let shadows = cfg.train.shadow_actors;
        if shadows > 0 {
            let members: Vec<PathBuf> = (1..=shadows + 1).map(|i| out.member(i)).collect();
            let mut bytes = Vec::new();
            for m in &members {
                bytes.extend(policy_bytes(m)?);
            }
            let path = dir.join(format!("{}.ensemble.eval.json", r.name()));
            let reports = cached_eval(&path, &maps, &sim, n, &bytes, || {
                let members = members
                    .iter()
                    .map(|m| crate::policy::load_controller(&m.display().to_string(), &sim))
                    .collect::<anyhow::Result<Vec<_>>>()?;
                Ok(Box::new(crate::controller::Ensemble::new(members)) as Box<dyn Controller>)
            })?;
            ensembles.push(RunResult {
                selected_at: Some(PolicyMeta::read(&members[0])?.episodes_trained),
                reports,
                ..result.clone()
            });
        }
        results.push(result);
    }
    let mut baselines = Vec::new();
    for name in ["apf", "straight", "planner"] {
        let path = dir.join(format!("{name}.eval.json"));
        let reports = cached_eval(&path, &maps, &sim, n, name.as_bytes(), || {
            crate::controller::classical(name, &sim).context("a known controller")
        })?;
        baselines.push((name.to_string(), reports));
    }
    let table = report::Table2::build(&results, &ensembles, &baselines);
    for (name, text) in [
        ("table2.md", table.markdown()),
        ("table2.json", serde_json::to_string_pretty(&table)?),
    ] {
        let p = dir.join(name);
        write_atomic(&p, text.as_bytes())
            .with_context(|| format!("{}: cannot write", p.display()))?;
    }
    let curves = report::experiment_curves(&results);
    for ext in ["png", "svg"] {
        plot::curves(&curves, &dir.join(format!("curves.{ext}")))?;
    }
    // Trajectories: the first 10 evaluation episodes of the best run on every map.
    if let Some(best) = table.best_run() {
        let out = RunSpec {
            experiment: best.0,
            seed: best.1,
        }
        .outputs(dir);
        let ctrl = crate::policy::load_controller(&out.policy().display().to_string(), &sim)?;
        for (map, _) in &maps {
            let crate::mapgen::MapSource::Fixed(map) = map else {
                continue;
            };
            let mut buf = Vec::new();
            crate::eval::evaluate(map, &sim, ctrl.as_ref(), 10, 0, Some(&mut buf))?;
            let episodes = plot::parse_trace(&String::from_utf8_lossy(&buf), "trace")?;
            let key = map_key(&map.name);
            let title = format!(
                "{}: experiment {} seed {}, evaluation episodes 0-9 (seed 0)",
                map.name, best.0, best.1
            );
            plot::trajectories(
                &episodes,
                &title,
                &dir.join(format!("trajectories-{key}.png")),
            )?;
        }
    }
    crate::say!(
        "wrote {}, {}, {} and the trajectory pictures",
        dir.join("table2.md").display(),
        dir.join("table2.json").display(),
        dir.join("curves.png").display()
    );
    Ok(())
}

/// A policy file's bytes (what its cached evaluation is keyed by), bounded in size.
fn policy_bytes(path: &Path) -> anyhow::Result<Vec<u8>> {
    crate::fsio::read_limited(path, crate::fsio::POLICY_LIMIT, "a policy")
        .map_err(|e| anyhow::anyhow!("{}: cannot read: {e}", path.display()))
}

fn check_eval_episodes(args: &ReproduceArgs) -> anyhow::Result<()> {
    if let Some(n) = args.eval_episodes
        && !(1..=super::MAX_EVAL_EPISODES).contains(&n)
    {
        bail!(
            "--eval-episodes must be between 1 and {} per map, not {n}",
            super::MAX_EVAL_EPISODES
        );
    }
    Ok(())
}

/// The bundled key (`env1`, `random20`) of a map's display name.
fn map_key(name: &str) -> String {
    name.to_lowercase().replace('-', "")
}

/// The episode the curriculum moves to its second stage, if the run has stages.
fn curriculum_switch(cfg: &Config) -> Option<u64> {
    let plan = cfg.train.stage_plan();
    (plan.len() > 1).then(|| plan[0].episodes)
}

/// An evaluation on the protocol, read back from `path` when an earlier invocation wrote it
/// for the same thing (`what`: the policy file's bytes, or a controller's name), world and
/// navtui version, with the same episode counts; else run and written there with that key.
fn cached_eval(
    path: &Path,
    maps: &[(crate::mapgen::MapSource, u64)],
    sim: &crate::sim::SimConfig,
    episodes: Option<u64>,
    what: &[u8],
    ctrl: impl FnOnce() -> anyhow::Result<Box<dyn Controller>>,
) -> anyhow::Result<Vec<MapReport>> {
    let want: Vec<u64> = maps.iter().map(|(_, d)| episodes.unwrap_or(*d)).collect();
    let mut keyed = format!(
        "navtui {}\n{}\n",
        env!("CARGO_PKG_VERSION"),
        toml::to_string(sim)?
    )
    .into_bytes();
    keyed.extend_from_slice(what);
    let key = format!("{:016x}", crate::seed::hash_bytes(&keyed));
    // The maps an earlier invocation evaluated, in order, with the same episode counts, are
    // kept: adding a map (`--held-out`) evaluates only that one.
    let mut kept: Vec<MapReport> = Vec::new();
    if let Ok(text) =
        crate::fsio::read_text_limited(path, crate::fsio::CONFIG_LIMIT, "an evaluation report")
        && let Ok(doc) = serde_json::from_str::<serde_json::Value>(&text)
        && doc["key"] == key.as_str()
        && let Ok(reports) = serde_json::from_value::<Vec<MapReport>>(doc["maps"].clone())
    {
        kept = reports
            .into_iter()
            .zip(maps.iter().zip(&want))
            .take_while(|(r, ((m, _), n))| r.map == m.name() && r.episodes == **n && r.seed == 0)
            .map(|(r, _)| r)
            .collect();
    }
    if kept.len() == maps.len() {
        return Ok(kept);
    }
    let ctrl = ctrl()?;
    let mut reports = kept;
    reports.extend(super::evaluate_maps(
        &maps[reports.len()..],
        sim,
        ctrl.as_ref(),
        episodes,
        0,
        None,
    )?);
    let mut doc = super::report_json(&ctrl.name(), 0, &sim.reward, &reports);
    doc["key"] = key.into();
    write_atomic(path, serde_json::to_string_pretty(&doc)?.as_bytes())
        .with_context(|| format!("{}: cannot write", path.display()))?;
    Ok(reports)
}

/// `navtui plot`: the pictures from files a user already has.
pub fn plot(session: &SessionArgs, args: &PlotArgs) -> anyhow::Result<()> {
    session
        .refuse_unused("plot", &[])
        .map_err(anyhow::Error::msg)?;
    match &args.what {
        PlotWhat::Curves {
            files,
            out,
            window,
            force,
        } => {
            refuse_existing(out, *force)?;
            if !(1..=100_000).contains(window) {
                bail!("--window must be between 1 and 100000 episodes, not {window}");
            }
            let mut series = Vec::new();
            for f in files {
                let text =
                    crate::fsio::read_text_limited(f, crate::fsio::LOG_LIMIT, "a training log")
                        .map_err(|e| anyhow::anyhow!("{}: cannot read: {e}", f.display()))?;
                let curve = report::success_curve(&text, *window)
                    .with_context(|| f.display().to_string())?;
                let label = f.file_name().map_or(f.display().to_string(), |n| {
                    n.to_string_lossy().into_owned()
                });
                series.push(report::single_curve(&label, &curve));
            }
            plot::curves(&series, out)
        }
        PlotWhat::Trace {
            file,
            out,
            episodes,
            force,
        } => {
            refuse_existing(out, *force)?;
            if *episodes == 0 {
                bail!("--episodes must be at least 1");
            }
            let text = crate::fsio::read_text_limited(file, crate::fsio::LOG_LIMIT, "a trace")
                .map_err(|e| anyhow::anyhow!("{}: cannot read: {e}", file.display()))?;
            let mut eps = plot::parse_trace(&text, &file.display().to_string())?;
            eps.truncate(*episodes);
            if eps.is_empty() {
                bail!("{}: holds no episode", file.display());
            }
            let title = format!("{}: {} episode(s)", eps[0].map, eps.len());
            plot::trajectories(&eps, &title, out)
        }
    }
}

/// A picture the user names is not replaced unasked (a study's own pictures, which
/// `reproduce` draws again from its runs, are).
fn refuse_existing(out: &Path, force: bool) -> anyhow::Result<()> {
    // Anything else there (a directory, a link) is refused with or without --force, by
    // `plot`'s own check of the target.
    if !force && std::fs::symlink_metadata(out).is_ok_and(|m| m.is_file()) {
        bail!("{}: exists (give --force to replace it)", out.display());
    }
    Ok(())
}
