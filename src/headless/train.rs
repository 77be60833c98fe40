//! `navtui train --no-ui`: the training loop with its logs, progress bar, selection, policy
//! files and checkpoints, stoppable with Ctrl-C, SIGTERM or SIGHUP (checkpoint saved, exit 130, 143, 129).

use crate::cli::{SessionArgs, TrainArgs};
use crate::config::Config;
use crate::rl::checkpoint;
pub use crate::rl::run::{Outputs, RunLog, save_policies, selection_line, selection_lines};
use crate::rl::train::Trainer;
use crate::sim::Event;
use anyhow::{Context, bail};
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// How a training invocation ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ended {
    Finished,
    /// `--stop-after` reached.
    Stopped,
    /// Ctrl-C: checkpoint saved.
    Interrupted,
}

/// The trainer a command line asks for: fresh from flags and config, or resumed.
pub fn build(session: &SessionArgs, args: &TrainArgs) -> anyhow::Result<(Trainer, Outputs)> {
    if args.stop_after == Some(0) {
        bail!("--stop-after must be at least 1 episode");
    }
    if let Some(out) = &args.out {
        check_stem(out)?;
    }
    if let Some(ckpt) = &args.fork {
        return fork(session, args, ckpt);
    }
    if let Some(ckpt) = &args.resume {
        if args.experiment.is_some()
            || args.seed.is_some()
            || args.out.is_some()
            || args.episodes.is_some()
            || args.precision.is_some()
            || args.force
            || session.files.config.is_some()
            || !session.files.set.is_empty()
        {
            bail!(
                "--resume continues the checkpoint's own run (its seed, stem and config): drop --experiment, --seed, --out, --episodes, --precision, --force, --config and --set"
            );
        }
        let name = ckpt.to_string_lossy();
        let stem = checkpoint_stem(&name)?;
        if let Some(run) = crate::rl::run::run_of_stage_stem(stem) {
            bail!(
                "{name}: a stage's checkpoint of the run {run}, which goes on from its own {run}.ckpt.safetensors; branch a new run from this one with --fork {name} --out STEM"
            );
        }
        let mut t = checkpoint::load(ckpt)?;
        let out = Outputs {
            stem: PathBuf::from(stem),
        };
        // Its files are saved as the run goes: one that is not a regular file would be
        // found at the first save, and the episodes since the checkpoint lost.
        for p in out.existing() {
            crate::fsio::check_replaceable(&p)
                .map_err(|e| anyhow::anyhow!("{}: {e} (the run could not save it)", p.display()))?;
        }
        let saved = || {
            crate::policy::PolicyMeta::read(&out.last())
                .is_ok_and(|m| m.episodes_trained >= t.episode)
                && crate::policy::PolicyMeta::read(&out.policy()).is_ok()
                && out.last().is_file()
                && out.policy().is_file()
        };
        // Going on would only write its files again (and its wall time). A run killed
        // between its last checkpoint and its policies does go on: that writes them.
        if t.finished() && saved() {
            bail!(
                "{name}: its run has trained all its {} episodes: nothing to resume (evaluate it with --policy {stem}; branch from a stage's checkpoint with --fork)",
                t.episode
            );
        }
        if args.threads2 {
            // The mode changes speed only, never results, so a resumed run may pick it.
            t.set_parallel(true)?;
        }
        return Ok((t, out));
    }
    let mut cfg = Config::load_with_experiment(session.files.config.as_deref(), args.experiment)?;
    if let Some(e) = args.episodes {
        cfg.train.episodes = e;
    }
    if args.threads2 {
        cfg.train.parallel_update = true;
    }
    if let Some(p) = &args.precision {
        cfg.train.precision = precision(p)?;
    }
    let cfg = cfg.with_sets(&session.files.set)?;
    cfg.validate().map_err(anyhow::Error::msg)?;
    if args.episodes.is_some() && !cfg.train.stages.is_empty() {
        // Explicit stages set their own episodes; --episodes would be silently ignored.
        bail!(
            "--episodes scales the paper's schedule; train.stages gives each stage its own episodes: drop one"
        );
    }
    let stem = args.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "policies/exp{}-seed{}",
            args.experiment.map_or("x".to_string(), |e| e.to_string()),
            args.seed.unwrap_or(1)
        ))
    });
    let out = claim(stem, args.force)?;
    let t = Trainer::new(cfg, args.seed.unwrap_or(1))?;
    if args.force {
        out.remove_existing()?;
    }
    Ok((t, out))
}

/// `train --fork CKPT --out STEM`: a new run at STEM that begins as the checkpoint's run
/// (its state and its log up to the checkpoint) and goes on under the checkpoint's config
/// with `--set`'s changes, which `fork::changes` allows only where they change what comes
/// after the checkpoint. The change is recorded in the fork's checkpoints and policy files.
fn fork(
    session: &SessionArgs,
    args: &TrainArgs,
    ckpt: &std::path::Path,
) -> anyhow::Result<(Trainer, Outputs)> {
    if args.resume.is_some()
        || args.experiment.is_some()
        || args.seed.is_some()
        || args.episodes.is_some()
        || session.files.config.is_some()
    {
        bail!(
            "--fork continues the checkpoint's run (its seed and config) with --set's changes: drop --resume, --experiment, --seed, --episodes and --config"
        );
    }
    let Some(stem) = &args.out else {
        bail!("--fork makes a new run: give its --out stem");
    };
    let name = ckpt.to_string_lossy();
    let parent = checkpoint_stem(&name)?;
    check_stem(stem)?;
    // A stage's checkpoint, STEM.epE, belongs to the run at STEM.
    let parent = Outputs {
        stem: PathBuf::from(crate::rl::run::run_of_stage_stem(parent).unwrap_or(parent)),
    };
    if same_file_stem(&parent.stem, stem) {
        // Even with --force: replacing it would delete the checkpoint being forked.
        bail!(
            "--out {}: that is the run forked from; a fork is a new run",
            stem.display()
        );
    }
    let (mut record, mut reselect, mut shadows_then) = (None, false, 0);
    let mut t = checkpoint::load_as(ckpt, |cfg, episode| {
        shadows_then = cfg.train.shadow_actors;
        let mut new = cfg.clone();
        if let Some(p) = &args.precision {
            new.train.precision = precision(p)?;
        }
        let new = new.with_sets(&session.files.set)?;
        let changes = crate::rl::fork::changes(&cfg, &new, episode)
            .map_err(|e| anyhow::anyhow!("--fork {name}: {e}"))?;
        reselect = crate::rl::fork::reselects(&cfg, &new);
        record = Some(crate::rl::fork::Fork {
            from: name.to_string(),
            episode,
            changes,
        });
        Ok(new)
    })?;
    if t.finished() {
        bail!(
            "{name}: its run has trained all its {} episodes, and a fork keeps the run's length: fork from a stage's checkpoint (train.stage_checkpoints)",
            t.episode
        );
    }
    if args.threads2 {
        t.set_parallel(true)?;
    }
    if reselect {
        // The parent's best was scored on another set: the fork chooses afresh.
        t.best = None;
        t.best_ensemble = None;
        t.last_selection = None;
    }
    t.forks.extend(record);
    // The fork's log begins as the parent's (the run resumed cuts it to the checkpoint).
    let logs = [
        (parent.csv(), true, "training log"),
        (parent.selections(), false, "selections log"),
        (
            parent.ensemble_selections(),
            false,
            "ensemble's selections log",
        ),
    ];
    let mut texts = Vec::new();
    for (i, (path, needed, what)) in logs.iter().enumerate() {
        // The ensemble's log goes on only where the fork trains the same ensemble: one of
        // another size starts its own.
        let unused = i == 2 && t.agent.shadows.len() != shadows_then;
        if unused || (!needed && !path.exists()) {
            texts.push(None);
            continue;
        }
        let text = crate::fsio::read_text_limited(path, crate::fsio::LOG_LIMIT, what)
            .with_context(|| {
                format!(
                    "{}: the forked run's {what}, which the fork's begins with",
                    path.display()
                )
            })?;
        let rows = text.lines().skip(1).count() as u64;
        if *needed && rows < t.episode {
            bail!(
                "{}: the forked run's {what} has {rows} episodes, the checkpoint {}",
                path.display(),
                t.episode
            );
        }
        texts.push(Some(text));
    }
    let out = claim(stem.clone(), args.force)?;
    if args.force {
        out.remove_existing()?;
    }
    let logs = [out.csv(), out.selections(), out.ensemble_selections()];
    for (to, text) in logs.iter().zip(texts) {
        if let Some(text) = text {
            crate::fsio::write_atomic(to, text.as_bytes())
                .with_context(|| format!("{}: cannot write", to.display()))?;
        }
    }
    Ok((t, out))
}

/// The run stem of a checkpoint's name (`STEM.ckpt.safetensors`).
fn checkpoint_stem(name: &str) -> anyhow::Result<&str> {
    name.strip_suffix(".ckpt.safetensors")
        .ok_or_else(|| anyhow::anyhow!("{name}: a checkpoint's name ends in .ckpt.safetensors"))
}

/// Whether two stems name the same files (their directories resolved; one that does not exist
/// yet is no other's).
fn same_file_stem(a: &std::path::Path, b: &std::path::Path) -> bool {
    let resolved = |p: &std::path::Path| {
        let dir = crate::fsio::dir_of(p);
        Some(dir.canonicalize().ok()?.join(p.file_name()?))
    };
    match (resolved(a), resolved(b)) {
        (Some(x), Some(y)) => x == y,
        _ => a == b,
    }
}

/// Refuses an `--out` that names a directory rather than a file stem, or one that reads as a
/// stage checkpoint's (`STEM.epE`, see `train.stage_checkpoints`).
pub fn check_stem(out: &std::path::Path) -> anyhow::Result<()> {
    if let Some(run) = out
        .file_name()
        .and_then(|n| n.to_str())
        .and_then(crate::rl::run::run_of_stage_stem)
    {
        bail!(
            "--out {}: a stem ending in .ep and digits names the stage checkpoints of run {run}; choose another",
            out.display()
        );
    }
    if out.as_os_str().is_empty()
        || out.is_dir()
        || out.file_name().is_none()
        || matches!(
            out.components().next_back(),
            Some(std::path::Component::CurDir | std::path::Component::ParentDir)
        )
        || out.as_os_str().to_string_lossy().ends_with("/.")
        || out
            .as_os_str()
            .to_string_lossy()
            .ends_with(std::path::MAIN_SEPARATOR)
    {
        bail!(
            "--out {}: give a file stem (e.g. runs/exp4), not a directory",
            out.display()
        );
    }
    Ok(())
}

/// The outputs of a new run at `stem`, refused when a run is there already (unless `force`),
/// and always when one of its files is not a regular file (a directory, link or device:
/// found only when the run saves, the training would be lost). With `force`, call
/// [`Outputs::remove_existing`] once the new run is made.
pub fn claim(stem: PathBuf, force: bool) -> anyhow::Result<Outputs> {
    let out = Outputs { stem };
    let existing = out.existing();
    for p in &existing {
        crate::fsio::check_replaceable(p).map_err(|e| {
            anyhow::anyhow!(
                "{}: {e} (the run at --out {} could not save it)",
                p.display(),
                out.stem.display()
            )
        })?;
    }
    if !existing.is_empty() && !force {
        // A run can hold hours of training: never replace one unasked. Only a checkpoint can
        // be resumed (and only while the run has episodes to go: --resume says so if not).
        let resume = if out.checkpoint().is_file() {
            format!(
                "continue it with `navtui train --no-ui --resume {}` (if it is unfinished), ",
                out.checkpoint().display()
            )
        } else {
            String::new()
        };
        bail!(
            "{}: a run with this stem exists ({}); {resume}give another --out, or replace it with --force",
            out.stem.display(),
            existing
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
        );
    }
    Ok(out)
}

/// The `--precision` flag's value as the config's.
pub fn precision(flag: &str) -> anyhow::Result<crate::nn::Precision> {
    match flag {
        "f32" => Ok(crate::nn::Precision::F32),
        "bf16" => Ok(crate::nn::Precision::Bf16),
        other => bail!("--precision must be f32 or bf16, not {other}"),
    }
}

pub fn train(session: &SessionArgs, args: &TrainArgs) -> anyhow::Result<Ended> {
    let (mut t, out) = build(session, args)?;
    let stop = interrupt_flag()?;
    let ended = run(&mut t, &out, args.stop_after, stop.raised(), true);
    stop.nothing_to_save();
    ended
}

/// How a run shows itself: its progress bar (hidden, alone, or one line of `reproduce`'s
/// display) and whether it prints its selection lines and final summary.
pub struct Progress {
    pub bar: indicatif::ProgressBar,
    pub lines: bool,
}

impl Progress {
    /// The command's own display: a bar on a terminal, and the lines.
    pub fn single(visible: bool) -> Progress {
        let bar = if visible {
            indicatif::ProgressBar::new(0)
        } else {
            indicatif::ProgressBar::hidden()
        };
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:30} {pos}/{len} episodes  {msg}  eta {eta}",
            )
            .expect("a valid template"),
        );
        Progress { bar, lines: true }
    }
}

/// What a stop signal (Ctrl-C, SIGTERM, SIGHUP: `crate::signals`) does to a command that
/// trains: while it trains, the first raises [`StopFlag::raised`] (runs finish their episode,
/// save a checkpoint and stop) and a second SIGINT or SIGTERM exits at once without one; once
/// [`StopFlag::nothing_to_save`] says the training is over, any signal exits at once.
pub struct StopFlag {
    raised: Arc<AtomicBool>,
    training: Arc<AtomicBool>,
}

impl StopFlag {
    pub fn raised(&self) -> &AtomicBool {
        &self.raised
    }

    pub fn nothing_to_save(&self) {
        self.training.store(false, Ordering::SeqCst);
    }
}

pub fn interrupt_flag() -> anyhow::Result<StopFlag> {
    let flag = StopFlag {
        raised: Arc::new(AtomicBool::new(false)),
        training: Arc::new(AtomicBool::new(true)),
    };
    let (raised, training) = (Arc::clone(&flag.raised), Arc::clone(&flag.training));
    crate::signals::watch(move |stop| {
        let by = stop.by();
        if !training.load(Ordering::SeqCst) {
            crate::say!("\ninterrupted{by}");
            std::process::exit(crate::signals::exit_code());
        }
        if raised.swap(true, Ordering::SeqCst) {
            if stop.repeats() {
                return;
            }
            crate::say!("\ninterrupted again{by}: exiting without a checkpoint");
            std::process::exit(crate::signals::exit_code());
        }
        crate::say!(
            "\ninterrupted{by}: finishing the episode, then saving a checkpoint (a second Ctrl-C or SIGTERM exits at once, without one)"
        );
    })?;
    Ok(flag)
}

/// The loop, shared by the command and the tests.
pub fn run(
    t: &mut Trainer,
    out: &Outputs,
    stop_after: Option<u64>,
    interrupted: &AtomicBool,
    progress: bool,
) -> anyhow::Result<Ended> {
    run_with(t, out, stop_after, interrupted, &Progress::single(progress))
}

/// The loop with a given display (`reproduce` runs several at once).
pub fn run_with(
    t: &mut Trainer,
    out: &Outputs,
    stop_after: Option<u64>,
    interrupted: &AtomicBool,
    progress: &Progress,
) -> anyhow::Result<Ended> {
    let mut log = RunLog::open(t, out.clone())?;
    let mut recent: VecDeque<Event> = log.outcomes.iter().rev().take(100).rev().copied().collect();
    let total = t.total_episodes();
    let pb = &progress.bar;
    pb.set_length(total);
    pb.set_position(t.episode);
    let started = Instant::now();
    let (start_steps, start_episode) = (t.total_steps, t.episode);
    let seconds = |t: &Trainer| t.prior_seconds + started.elapsed().as_secs_f64();
    let mut ended = Ended::Finished;
    while !t.finished() {
        let s = t.run_episode()?;
        recent.push_back(s.event);
        if recent.len() > 100 {
            recent.pop_front();
        }
        let success =
            recent.iter().filter(|e| **e == Event::Reach).count() as f64 / recent.len() as f64;
        let sps = (t.total_steps - start_steps) as f64 / started.elapsed().as_secs_f64().max(1e-9);
        pb.set_position(t.episode);
        pb.set_message(format!(
            "stage {} ({})  success/100 {:>5.1}%  {:>6.0} steps/s",
            s.stage + 1,
            s.map,
            100.0 * success,
            sps
        ));
        if let Some(sel) = log.episode_done(t, &s, seconds(t))? {
            for line in selection_lines(t.episode, &sel) {
                // A hidden bar (stderr not a terminal) drops `println`; logs still want it.
                if !progress.lines {
                } else if pb.is_hidden() {
                    crate::say!("{line}");
                } else {
                    pb.println(line);
                }
            }
        }
        // A signal during the last episode (or its selection) stops nothing: the run is whole.
        if interrupted.load(Ordering::SeqCst) && !t.finished() {
            ended = Ended::Interrupted;
            break;
        }
        if stop_after.is_some_and(|n| t.episode - start_episode >= n) && !t.finished() {
            ended = Ended::Stopped;
            break;
        }
    }
    pb.finish_and_clear();
    log.close(t, seconds(t))?;
    if !progress.lines {
        return Ok(ended);
    }
    crate::say!(
        "{} after {} episodes ({} steps, {} updates, {:.0} s); policy {}, log {}, checkpoint {}",
        match ended {
            Ended::Finished => "finished",
            Ended::Stopped => "stopped",
            Ended::Interrupted => "interrupted",
        },
        t.episode,
        t.total_steps,
        t.updates,
        seconds(t),
        out.policy().display(),
        out.csv().display(),
        out.checkpoint().display()
    );
    let n = t.agent.shadows.len();
    if n > 0 {
        let members: Vec<String> = (1..=n + 1)
            .map(|i| out.member(i).display().to_string())
            .collect();
        crate::say!(
            "the ensemble's members: {} (navtui eval --no-ui --ensemble {})",
            members.join(", "),
            members.join(",")
        );
    }
    Ok(ended)
}
