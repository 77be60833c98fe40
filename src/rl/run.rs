//! A training run's files and its per-episode bookkeeping, shared by `navtui train --no-ui`
//! and the live session so that both make the same run: the CSV log, the selection
//! evaluations (the best actor saved as the policy), checkpoints, and the final saves.

use super::checkpoint;
use super::train::{CSV_HEADER, EpisodeSummary, Selection, Trainer};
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
    /// The checkpoint kept at the end of the stage that ends at `episode`
    /// (`train.stage_checkpoints`).
    pub fn stage_checkpoint(&self, episode: u64) -> PathBuf {
        with_suffix(&self.stem, &format!(".ep{episode}.ckpt.safetensors"))
    }
    /// The stage checkpoints on disk (a directory that cannot be read has none).
    pub fn stage_checkpoints(&self) -> Vec<PathBuf> {
        let Some(name) = self.stem.file_name() else {
            return Vec::new();
        };
        let dir = crate::fsio::dir_of(&self.stem);
        let name = name.to_string_lossy();
        let Ok(entries) = std::fs::read_dir(dir) else {
            return Vec::new();
        };
        let mut found: Vec<PathBuf> = entries
            .filter_map(Result::ok)
            .filter(|e| {
                let n = e.file_name().to_string_lossy().into_owned();
                n.strip_suffix(".ckpt.safetensors")
                    .and_then(run_of_stage_stem)
                    .is_some_and(|run| run == name)
            })
            .map(|e| self.stem.with_file_name(e.file_name()))
            .collect();
        found.sort();
        found
    }
    pub fn config(&self) -> PathBuf {
        with_suffix(&self.stem, ".config.toml")
    }
    /// Every selection evaluation's result, one row per part of the set.
    pub fn selections(&self) -> PathBuf {
        with_suffix(&self.stem, ".selections.csv")
    }

    /// Member `i` (from 1: the actor, then the shadows) of the best ensemble
    /// (`train.shadow_actors`).
    pub fn member(&self, i: usize) -> PathBuf {
        with_suffix(&self.stem, &format!(".ensemble-{i}.safetensors"))
    }
    /// Every selection evaluation of the ensemble (`train.shadow_actors`), as `selections`.
    pub fn ensemble_selections(&self) -> PathBuf {
        with_suffix(&self.stem, ".ensemble-selections.csv")
    }

    /// Every file a run writes.
    pub fn all(&self) -> Vec<PathBuf> {
        let meta = |p: PathBuf| p.with_extension("toml");
        let members = (1..=crate::rl::config::MAX_SHADOW_ACTORS + 1)
            .flat_map(|i| [self.member(i), meta(self.member(i))]);
        let ensemble = std::iter::once(self.ensemble_selections()).chain(members);
        let mut files = vec![
            self.csv(),
            self.selections(),
            self.checkpoint(),
            self.policy(),
            meta(self.policy()),
            self.last(),
            meta(self.last()),
            self.config(),
        ];
        files.extend(ensemble);
        files
    }

    /// The files of the run here that exist: its stage checkpoints and checkpoint first, then
    /// the others (the order [`Outputs::remove_existing`] removes them in).
    pub fn existing(&self) -> Vec<PathBuf> {
        let mut files = self.stage_checkpoints();
        files.push(self.checkpoint());
        files.extend(self.all().into_iter().filter(|p| *p != self.checkpoint()));
        files.retain(|p| std::fs::symlink_metadata(p).is_ok());
        files
    }

    /// Removes the files of the run `--force` replaces, once the new run is made and before
    /// it writes any: a replacement killed early must not leave its first files beside the
    /// old run's checkpoint (a `--resume` of which would go on with the other run's log), nor
    /// the old run's stage checkpoints to be forked by mistake. The checkpoints go first, so
    /// that a kill in the middle leaves no checkpoint without its log.
    pub fn remove_existing(&self) -> anyhow::Result<()> {
        for p in self.existing() {
            std::fs::remove_file(&p).with_context(|| {
                format!("{}: cannot remove the replaced run's file", p.display())
            })?;
        }
        Ok(())
    }
}

/// The run `STEM` of a stage checkpoint's stem `STEM.epE`. Run stems may not end so
/// (`headless::train::check_stem`), so that the name is never another run's.
pub fn run_of_stage_stem(stem: &str) -> Option<&str> {
    let (run, e) = stem.rsplit_once(".ep")?;
    (!run.is_empty() && !e.is_empty() && e.bytes().all(|b| b.is_ascii_digit())).then_some(run)
}

/// Saves the best actor (or the current one before any selection) as the policy, the
/// current one as `.last`, and the ensemble's members (`train.shadow_actors`).
pub fn save_policies(t: &Trainer, out: &Outputs, seconds: f64) -> anyhow::Result<()> {
    save_actor(t, out, seconds)?;
    save_members(t, out, seconds)
}

/// The best actor (or the current one) as the policy and the current one as `.last`.
fn save_actor(t: &Trainer, out: &Outputs, seconds: f64) -> anyhow::Result<()> {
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

/// The best ensemble's members (or the current ones before any selection); none without
/// shadow actors.
fn save_members(t: &Trainer, out: &Outputs, seconds: f64) -> anyhow::Result<()> {
    for (i, member) in t.ensemble_policies(seconds).iter().enumerate() {
        member.save(&out.member(i + 1))?;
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
        for (i, r) in rows.into_iter().enumerate() {
            text.push_str(r);
            text.push('\n');
            let fields = crate::csv::fields(r);
            let word = fields.as_ref().and_then(|f| f.get(5));
            outcomes.push(
                match word.and_then(|w| crate::rl::train::outcome_event(w)) {
                    Some(event) => event,
                    None => bail!(
                        "{}:{}: not a training log row (no outcome in its 6th field): {}",
                        path.display(),
                        i + 2,
                        crate::csv::excerpt(r)
                    ),
                },
            );
        }
    }
    Ok((restart_log(path, &text, "training log")?, outcomes))
}

/// Writes a log's kept `text` whole (write, then rename: a crash leaves the old or the new)
/// and opens it to append the rows that follow.
fn restart_log(
    path: &Path,
    text: &str,
    what: &str,
) -> anyhow::Result<std::io::BufWriter<std::fs::File>> {
    write_atomic(path, text.as_bytes())
        .with_context(|| format!("{}: cannot write the {what}", path.display()))?;
    let f = std::fs::OpenOptions::new()
        .append(true)
        .open(path)
        .with_context(|| format!("{}: cannot open the {what}", path.display()))?;
    Ok(std::io::BufWriter::new(f))
}

/// The selections log's columns: `set` is a part's map (`Env-2`, `gen:mixed`) or, after the
/// parts of a set of several, the set itself (`env2+gen:mixed`: what the choice compares);
/// `best` is 1 on every row of a selection whose actor became the best so far.
pub const SELECTIONS_HEADER: &str = "episode,set,episodes,seed,success,collision,timeout,best";

/// Opens a selections log: fresh, or (resuming at episode `keep`) cut back to the rows of
/// the selections made by then. A run from before the log existed resumes with it empty.
fn open_selections(path: &Path, keep: u64) -> anyhow::Result<std::io::BufWriter<std::fs::File>> {
    let mut text = format!("{SELECTIONS_HEADER}\n");
    if keep > 0 && path.exists() {
        let old = crate::fsio::read_text_limited(path, crate::fsio::LOG_LIMIT, "a selections log")
            .with_context(|| format!("{}: cannot read the run's selections", path.display()))?;
        let mut lines = old.split_inclusive('\n');
        if lines.next().map(str::trim_end) != Some(SELECTIONS_HEADER) {
            bail!(
                "{}:1: not a selections log (its header is not `{SELECTIONS_HEADER}`)",
                path.display()
            );
        }
        for (i, line) in lines.enumerate() {
            // A last row without its line break is one the run's end cut short: never kept.
            let Some(row) = line.strip_suffix('\n') else {
                break;
            };
            let episode: u64 = crate::csv::fields(row)
                .filter(|f| f.len() == SELECTIONS_HEADER.split(',').count())
                .and_then(|f| f[0].parse().ok())
                .with_context(|| {
                    format!(
                        "{}:{}: not a selection row: {}",
                        path.display(),
                        i + 2,
                        crate::csv::excerpt(row)
                    )
                })?;
            // The rows are in episode order: the first past the checkpoint ends what is kept.
            if episode > keep {
                break;
            }
            text.push_str(row);
            text.push('\n');
        }
    }
    restart_log(path, &text, "selections log")
}

/// Appends `rows` to a log and flushes it, an error naming the file.
fn append(
    w: &mut std::io::BufWriter<std::fs::File>,
    rows: &str,
    path: &Path,
) -> anyhow::Result<()> {
    w.write_all(rows.as_bytes())
        .and_then(|()| w.flush())
        .with_context(|| format!("{}: cannot write", path.display()))
}

/// A selection's rows: each part's (when the set has several), then the set's.
fn selection_rows(episode: u64, report: &MapReport, parts: &[MapReport], better: bool) -> String {
    let parts = if parts.len() > 1 { parts } else { &[] };
    let mut rows = String::new();
    for r in parts.iter().chain([report]) {
        rows += &selection_row(episode, &r.map, r, better);
        rows.push('\n');
    }
    rows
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
    /// The ensemble's selections (`train.shadow_actors`).
    ensemble_selections: Option<std::io::BufWriter<std::fs::File>>,
    /// Outcomes of the log's episodes so far, newest last (for a rolling success).
    pub outcomes: Vec<Event>,
}

impl RunLog {
    /// Writes the run's config and opens its log (cut back to `t`'s episodes when resuming).
    pub fn open(t: &Trainer, out: Outputs) -> anyhow::Result<RunLog> {
        // The logs first: a resume refused for a missing or short log writes nothing.
        let (csv, outcomes) = open_csv(&out.csv(), t.episode)?;
        let selections = open_selections(&out.selections(), t.episode)?;
        let ensemble_selections = if t.agent.shadows.is_empty() {
            None
        } else {
            Some(open_selections(&out.ensemble_selections(), t.episode)?)
        };
        write_atomic(&out.config(), t.cfg.to_toml().as_bytes()).with_context(|| {
            format!("{}: cannot write the run's config", out.config().display())
        })?;
        Ok(RunLog {
            out,
            csv,
            selections,
            ensemble_selections,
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
    ) -> anyhow::Result<Option<Selection>> {
        append(
            &mut self.csv,
            &format!("{}\n", s.csv_row()),
            &self.out.csv(),
        )?;
        self.outcomes.push(s.event);
        let mut selection = None;
        if t.selection_due() {
            let sel = t.select(seconds)?;
            // Each best is saved when it is new, and only then: the actor's files are
            // written when they would be without the shadows.
            if sel.better {
                save_actor(t, &self.out, seconds)?;
            }
            if sel.ensemble.as_ref().is_some_and(|e| e.better) {
                save_members(t, &self.out, seconds)?;
            }
            let rows = selection_rows(t.episode, &sel.report, &sel.parts, sel.better);
            append(&mut self.selections, &rows, &self.out.selections())?;
            if let (Some(e), Some(w)) = (&sel.ensemble, &mut self.ensemble_selections) {
                let rows = selection_rows(t.episode, &e.report, &e.parts, e.better);
                append(w, &rows, &self.out.ensemble_selections())?;
            }
            selection = Some(sel);
        }
        if t.checkpoint_due() {
            checkpoint::save(t, &self.out.checkpoint(), seconds)?;
        }
        if t.cfg.train.stage_checkpoints && t.stage_end() {
            checkpoint::save(t, &self.out.stage_checkpoint(t.episode), seconds)?;
        }
        Ok(selection)
    }

    /// The end of this invocation (finished, stopped or interrupted): a checkpoint and the
    /// policy files.
    pub fn close(&mut self, t: &Trainer, seconds: f64) -> anyhow::Result<()> {
        append(&mut self.csv, "", &self.out.csv())?;
        append(&mut self.selections, "", &self.out.selections())?;
        if let Some(w) = &mut self.ensemble_selections {
            append(w, "", &self.out.ensemble_selections())?;
        }
        checkpoint::save(t, &self.out.checkpoint(), seconds)?;
        save_policies(t, &self.out, seconds)
    }
}

/// What the log prints of a selection: [`selection_line`], and the ensemble's (with
/// `train.shadow_actors`) as "episode N: ensemble on MAP ...".
pub fn selection_lines(episode: u64, sel: &Selection) -> Vec<String> {
    let mut lines = vec![selection_line(episode, &sel.report, sel.better)];
    if let Some(e) = &sel.ensemble {
        let r = &e.report;
        lines.push(format!(
            "episode {episode}: ensemble on {} ({} episodes, seed {}): success {:.1}%{}",
            r.map,
            r.episodes,
            r.seed,
            100.0 * r.success,
            if e.better {
                "  (best so far, saved)"
            } else {
                ""
            }
        ));
    }
    lines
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
