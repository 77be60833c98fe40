//! A training run's files and its per-episode bookkeeping, shared by `navtui train --no-ui`
//! and the live session so that both make the same run: the CSV log, the selection
//! evaluations (the best actor saved as the policy), checkpoints, and the final saves.

use super::checkpoint;
use super::train::{CSV_HEADER, EpisodeSummary, Trainer};
use crate::eval::MapReport;
use crate::fsio::{with_suffix, write_atomic};
use crate::sim::Event;
use anyhow::{Context, bail};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The output files of a run with stem `policies/NAME`.
#[derive(Debug, Clone, PartialEq)]
pub struct Outputs {
    pub stem: PathBuf,
}

impl Outputs {
    pub fn policy(&self) -> PathBuf {
        with_suffix(&self.stem, ".safetensors")
    }
    pub fn last(&self) -> PathBuf {
        with_suffix(&self.stem, ".last.safetensors")
    }
    pub fn csv(&self) -> PathBuf {
        with_suffix(&self.stem, ".csv")
    }
    pub fn checkpoint(&self) -> PathBuf {
        with_suffix(&self.stem, ".ckpt.safetensors")
    }
    pub fn config(&self) -> PathBuf {
        with_suffix(&self.stem, ".config.toml")
    }
    /// Every selection evaluation's result, one row per part of the set.
    pub fn selections(&self) -> PathBuf {
        with_suffix(&self.stem, ".selections.csv")
    }

    /// Every file a run writes.
    pub fn all(&self) -> Vec<PathBuf> {
        let meta = |p: PathBuf| p.with_extension("toml");
        vec![
            self.csv(),
            self.selections(),
            self.checkpoint(),
            self.policy(),
            meta(self.policy()),
            self.last(),
            meta(self.last()),
            self.config(),
        ]
    }
}

/// Saves the best actor (or the current one before any selection) as the policy, and the
/// current one as `.last`.
pub fn save_policies(t: &Trainer, out: &Outputs, seconds: f64) -> anyhow::Result<()> {
    let last = t.to_policy(t.actor_params().to_vec(), seconds, false);
    last.save(&out.last())?;
    match &t.best {
        Some(b) => t
            .to_policy(b.params.clone(), seconds, true)
            .save(&out.policy())?,
        None => last.save(&out.policy())?,
    }
    Ok(())
}

/// Opens the CSV log: fresh with its header, or (resuming) cut back to the checkpoint's
/// episodes so that the log matches the state. Returns the kept outcomes, newest last.
fn open_csv(
    path: &Path,
    keep: u64,
) -> anyhow::Result<(std::io::BufWriter<std::fs::File>, Vec<Event>)> {
    let mut outcomes = Vec::new();
    let mut text = format!("{CSV_HEADER}\n");
    if keep > 0 {
        let old = crate::fsio::read_text_limited(path, crate::fsio::LOG_LIMIT, "a training log")
            .with_context(|| format!("{}: the run's log is needed to resume", path.display()))?;
        let rows: Vec<&str> = old.lines().skip(1).take(keep as usize).collect();
        if rows.len() as u64 != keep {
            bail!(
                "{}: has {} episodes, the checkpoint {keep}",
                path.display(),
                rows.len()
            );
        }
        for r in rows {
            text.push_str(r);
            text.push('\n');
            let fields = crate::csv::fields(r);
            outcomes.push(match fields.as_ref().and_then(|f| f.get(5)).map(|o| &**o) {
                Some("reach") => Event::Reach,
                Some("collision") => Event::Collision,
                _ => Event::Timeout,
            });
        }
    }
    write_atomic(path, text.as_bytes())
        .with_context(|| format!("{}: cannot write the training log", path.display()))?;
    let f = std::fs::OpenOptions::new()
        .append(true)
        .open(path)
        .with_context(|| format!("{}: cannot open the training log", path.display()))?;
    Ok((std::io::BufWriter::new(f), outcomes))
}

/// The selections log's columns: `set` is a part's map (`Env-2`, `gen:mixed`) or, after the
/// parts of a set of several, the set itself (`env2+gen:mixed`: what the choice compares);
/// `best` is 1 on every row of a selection whose actor became the best so far.
pub const SELECTIONS_HEADER: &str = "episode,set,episodes,seed,success,collision,timeout,best";

/// Opens the selections log: fresh, or (resuming at episode `keep`) cut back to the rows of
/// the selections made by then. A run from before the log existed resumes with it empty.
fn open_selections(path: &Path, keep: u64) -> anyhow::Result<std::io::BufWriter<std::fs::File>> {
    let mut text = format!("{SELECTIONS_HEADER}\n");
    if keep > 0 && path.exists() {
        let old = crate::fsio::read_text_limited(path, crate::fsio::LOG_LIMIT, "a selections log")?;
        for (i, row) in old.lines().enumerate().skip(1) {
            let episode: u64 = crate::csv::fields(row)
                .and_then(|f| f.first()?.parse().ok())
                .with_context(|| {
                    format!("{}:{}: not a selection row: {row:?}", path.display(), i + 1)
                })?;
            if episode <= keep {
                text.push_str(row);
                text.push('\n');
            }
        }
    }
    write_atomic(path, text.as_bytes())
        .with_context(|| format!("{}: cannot write the selections log", path.display()))?;
    let f = std::fs::OpenOptions::new()
        .append(true)
        .open(path)
        .with_context(|| format!("{}: cannot open the selections log", path.display()))?;
    Ok(std::io::BufWriter::new(f))
}

fn selection_row(episode: u64, set: &str, r: &MapReport, better: bool) -> String {
    format!(
        "{episode},{},{},{},{},{},{},{}",
        crate::csv::field(set),
        r.episodes,
        r.seed,
        r.success,
        r.collision,
        r.timeout,
        u8::from(better)
    )
}

/// A run's open log and what it does after every episode.
pub struct RunLog {
    pub out: Outputs,
    csv: std::io::BufWriter<std::fs::File>,
    selections: std::io::BufWriter<std::fs::File>,
    /// Outcomes of the log's episodes so far, newest last (for a rolling success).
    pub outcomes: Vec<Event>,
}

impl RunLog {
    /// Writes the run's config and opens its log (cut back to `t`'s episodes when resuming).
    pub fn open(t: &Trainer, out: Outputs) -> anyhow::Result<RunLog> {
        write_atomic(&out.config(), t.cfg.to_toml().as_bytes()).with_context(|| {
            format!("{}: cannot write the run's config", out.config().display())
        })?;
        let (csv, outcomes) = open_csv(&out.csv(), t.episode)?;
        let selections = open_selections(&out.selections(), t.episode)?;
        Ok(RunLog {
            out,
            csv,
            selections,
            outcomes,
        })
    }

    /// After episode `s`: its log row, the selection evaluation when one is due (a new best
    /// saved as the policy at once), and a checkpoint when one is due. Returns the
    /// selection's report and whether it was a new best.
    pub fn episode_done(
        &mut self,
        t: &mut Trainer,
        s: &EpisodeSummary,
        seconds: f64,
    ) -> anyhow::Result<Option<(MapReport, bool)>> {
        writeln!(self.csv, "{}", s.csv_row())?;
        self.csv.flush()?;
        self.outcomes.push(s.event);
        let mut selection = None;
        if t.selection_due() {
            let sel = t.select(seconds)?;
            if sel.better {
                save_policies(t, &self.out, seconds)?;
            }
            if sel.parts.len() > 1 {
                for p in &sel.parts {
                    writeln!(
                        self.selections,
                        "{}",
                        selection_row(t.episode, &p.map, p, sel.better)
                    )?;
                }
            }
            let r = &sel.report;
            writeln!(
                self.selections,
                "{}",
                selection_row(t.episode, &r.map, r, sel.better)
            )?;
            self.selections.flush()?;
            selection = Some((sel.report, sel.better));
        }
        if t.checkpoint_due() {
            checkpoint::save(t, &self.out.checkpoint(), seconds)?;
        }
        Ok(selection)
    }

    /// The end of this invocation (finished, stopped or interrupted): a checkpoint and the
    /// policy files.
    pub fn close(&mut self, t: &Trainer, seconds: f64) -> anyhow::Result<()> {
        self.csv.flush()?;
        self.selections.flush()?;
        checkpoint::save(t, &self.out.checkpoint(), seconds)?;
        save_policies(t, &self.out, seconds)
    }
}

/// "episode N: selection on MAP (K episodes, seed S): success X%", as the log prints it.
pub fn selection_line(episode: u64, r: &MapReport, better: bool) -> String {
    format!(
        "episode {episode}: selection on {} ({} episodes, seed {}): success {:.1}%{}",
        r.map,
        r.episodes,
        r.seed,
        100.0 * r.success,
        if better { "  (best so far, saved)" } else { "" }
    )
}
