//! Checkpoints: everything a run needs to continue exactly where it stopped (all four
//! networks, both Adam states, the replay memory, the counters, the best actor and the merged
//! config), in one safetensors file written atomically. Taken between episodes only, where
//! every random stream restarts from its episode key, so no RNG state needs saving.

use super::config::MAX_SHADOW_ACTORS;
use super::shadow::Shadow;
use super::train::{Best, Trainer};
use crate::config::Config;
use crate::eval::MapReport;
use crate::fsio::write_atomic;
use crate::nn::io::{Loaded, Out, named, serialize};
use anyhow::{Context, anyhow, bail};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

pub const FORMAT_VERSION: u32 = 1;

#[derive(Debug, Serialize, Deserialize)]
struct State {
    seed: u64,
    episode: u64,
    total_steps: u64,
    updates: u64,
    actor_adam_t: u64,
    critic_adam_t: u64,
    /// TD3's second critic's Adam step count.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    twin_adam_t: Option<u64>,
    replay_len: usize,
    replay_pos: usize,
    /// Prioritised replay's largest priority so far (what a new transition gets).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    replay_max_priority: Option<f32>,
    best_episode: Option<u64>,
    best_report: Option<MapReport>,
    #[serde(default)]
    best_steps: u64,
    #[serde(default)]
    best_updates: u64,
    #[serde(default)]
    best_wall_time_s: f64,
    last_selection: Option<MapReport>,
    elapsed_s: f64,
    /// The run's branch points (`train --fork`); none for a run that is no fork.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    forks: Vec<super::fork::Fork>,
    /// Each shadow actor's Adam step count (`train.shadow_actors`), in order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    shadow_adam_t: Vec<u64>,
    /// When the best ensemble was taken and its score (its weights: `best.ensemble`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    best_ensemble: Option<Taken>,
}

/// A best actor's or ensemble's record beside its weights.
#[derive(Debug, Serialize, Deserialize)]
struct Taken {
    episode: u64,
    steps: u64,
    updates: u64,
    wall_time_s: f64,
    report: MapReport,
}

impl Taken {
    fn of(b: &Best) -> Taken {
        Taken {
            episode: b.episode,
            steps: b.steps,
            updates: b.updates,
            wall_time_s: b.wall_time_s,
            report: b.report.clone(),
        }
    }

    fn with(self, params: Vec<f32>) -> Best {
        Best {
            params,
            episode: self.episode,
            steps: self.steps,
            updates: self.updates,
            wall_time_s: self.wall_time_s,
            report: self.report,
        }
    }
}

fn flat<'a>(name: &str, data: &'a [f32]) -> Out<'a> {
    Out {
        name: name.to_string(),
        shape: vec![data.len()],
        data,
    }
}

/// Every tensor a checkpoint holds, in the order it is written: the run's, then its shadow
/// actors' and best ensemble's (last, so that a run without them writes the file, and the
/// checksum, it always did).
fn tensors(t: &Trainer) -> Vec<Out<'_>> {
    let mut out = run_tensors(t);
    out.extend(ensemble_tensors(
        t,
        &t.agent.shadows,
        t.best_ensemble.as_ref(),
    ));
    out
}

/// The shadow actors' tensors (weights and Adam moments) and the best ensemble's weights.
fn ensemble_tensors<'a>(
    t: &Trainer,
    shadows: &'a [Shadow],
    best: Option<&'a Best>,
) -> Vec<Out<'a>> {
    let al = t.agent.actor.tensors();
    let mut out = Vec::new();
    for (i, s) in shadows.iter().enumerate() {
        out.extend(named(&format!("shadow{i}."), &al, &s.p));
        out.push(flat(&format!("adam.shadow{i}.m"), &s.adam.m));
        out.push(flat(&format!("adam.shadow{i}.v"), &s.adam.v));
        if let Some(avg) = &s.avg {
            out.push(flat(&format!("shadow{i}.average"), avg));
        }
    }
    if let Some(b) = best {
        out.push(flat("best.ensemble", &b.params));
    }
    out
}

fn run_tensors(t: &Trainer) -> Vec<Out<'_>> {
    let a = &t.agent;
    let (al, cl) = (a.actor.tensors(), a.critic.tensors());
    let mut out = named("", &al, &a.actor_p);
    out.extend(named("", &cl, &a.critic_p));
    out.extend(named("target.", &al, &a.actor_t));
    out.extend(named("target.", &cl, &a.critic_t));
    out.push(flat("adam.actor.m", &a.actor_adam.m));
    out.push(flat("adam.actor.v", &a.actor_adam.v));
    out.push(flat("adam.critic.m", &a.critic_adam.m));
    out.push(flat("adam.critic.v", &a.critic_adam.v));
    if let Some(tw) = &a.twin {
        out.extend(named("twin.", &cl, &tw.p));
        out.extend(named("target.twin.", &cl, &tw.t));
        out.push(flat("adam.twin.m", &tw.adam.m));
        out.push(flat("adam.twin.v", &tw.adam.v));
    }
    if let Some(b) = &t.best {
        out.push(flat("best.actor", &b.params));
    }
    if let Some(avg) = &t.actor_avg {
        out.push(flat("actor.average", avg));
    }
    let r = &t.replay;
    for (name, data, w) in [
        ("replay.obs", &r.obs, r.obs_len),
        ("replay.next", &r.next, r.obs_len),
        ("replay.act", &r.act, 1),
        ("replay.rew", &r.rew, 1),
        ("replay.term", &r.term, 1),
    ] {
        out.push(Out {
            name: name.into(),
            shape: vec![r.capacity, w],
            data,
        });
    }
    if let Some(p) = &r.priorities {
        out.push(flat("replay.priority", &p.leaf));
    }
    if !r.demo.is_empty() {
        out.push(flat("replay.demo", &r.demo));
    }
    out
}

/// FNV-1a over every tensor's name and f32 bit patterns: a flipped byte anywhere in the
/// tensor data (or a tensor renamed) changes it. Written at save, recomputed at load from
/// what was restored.
fn checksum(out: &[Out]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut mix = |x: u64| {
        h ^= x;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    };
    for o in out {
        for b in o.name.bytes() {
            mix(u64::from(b));
        }
        for v in o.data {
            mix(u64::from(v.to_bits()));
        }
    }
    h
}

/// Writes the trainer's state; it must be between episodes.
pub fn save(t: &Trainer, path: &Path, elapsed_s: f64) -> anyhow::Result<()> {
    if t.in_episode() {
        bail!("a checkpoint is taken between episodes");
    }
    let a = &t.agent;
    let r = &t.replay;
    let out = tensors(t);
    let state = State {
        seed: t.seed,
        episode: t.episode,
        total_steps: t.total_steps,
        updates: t.updates,
        actor_adam_t: a.actor_adam.t,
        critic_adam_t: a.critic_adam.t,
        twin_adam_t: a.twin.as_ref().map(|t| t.adam.t),
        replay_len: r.len,
        replay_pos: r.pos,
        replay_max_priority: r.priorities.as_ref().map(|p| p.max),
        best_episode: t.best.as_ref().map(|b| b.episode),
        best_report: t.best.as_ref().map(|b| b.report.clone()),
        best_steps: t.best.as_ref().map_or(0, |b| b.steps),
        best_updates: t.best.as_ref().map_or(0, |b| b.updates),
        best_wall_time_s: t.best.as_ref().map_or(0.0, |b| b.wall_time_s),
        last_selection: t.last_selection.clone(),
        elapsed_s,
        forks: t.forks.clone(),
        shadow_adam_t: a.shadows.iter().map(|s| s.adam.t).collect(),
        best_ensemble: t.best_ensemble.as_ref().map(Taken::of),
    };
    let mut md = BTreeMap::new();
    md.insert("format".into(), "navtui-checkpoint".into());
    md.insert("format_version".into(), FORMAT_VERSION.to_string());
    md.insert("state".into(), serde_json::to_string(&state)?);
    md.insert("config".into(), t.cfg.to_toml());
    md.insert("checksum".into(), format!("{:016x}", checksum(&out)));
    let bytes = serialize(&out, &md).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    write_atomic(path, &bytes)
        .with_context(|| format!("{}: cannot write checkpoint", path.display()))
}

/// Rebuilds a trainer from a checkpoint.
pub fn load(path: &Path) -> anyhow::Result<Trainer> {
    load_as(path, |cfg, _| Ok(cfg))
}

/// Rebuilds a trainer from a checkpoint under the config `config` makes of its embedded one,
/// given that and the checkpoint's episode (a fork's: `train --fork`).
pub fn load_as(
    path: &Path,
    config: impl FnOnce(Config, u64) -> anyhow::Result<Config>,
) -> anyhow::Result<Trainer> {
    let shown = path.display().to_string();
    let bytes = crate::fsio::read_limited(path, crate::fsio::CHECKPOINT_LIMIT, "a checkpoint")
        .map_err(|e| anyhow!("{shown}: cannot read: {e}"))?;
    let file = Loaded::parse(&bytes).map_err(|e| anyhow!("{shown}: {e}"))?;
    let md = &file.metadata;
    if md.get("format").map(String::as_str) != Some("navtui-checkpoint") {
        bail!("{shown}: not a navtui checkpoint");
    }
    if md.get("format_version") != Some(&FORMAT_VERSION.to_string()) {
        bail!(
            "{shown}: checkpoint format version {}, this navtui reads {FORMAT_VERSION}",
            md.get("format_version").map_or("?", String::as_str)
        );
    }
    let state: State = serde_json::from_str(
        md.get("state")
            .ok_or_else(|| anyhow!("{shown}: no state"))?,
    )
    .with_context(|| format!("{shown}: bad state"))?;
    if !(state.elapsed_s.is_finite() && state.elapsed_s >= 0.0) {
        bail!(
            "{shown}: the recorded wall time {} is not a duration",
            state.elapsed_s
        );
    }
    let cfg = Config::parse(
        md.get("config")
            .ok_or_else(|| anyhow!("{shown}: no config"))?,
        &format!("{shown} (embedded config)"),
    )?;
    // Adam's bias correction reads its step count as an i32, and no optimiser steps more
    // often than the run updates.
    let steps = [state.actor_adam_t, state.critic_adam_t]
        .into_iter()
        .chain(state.twin_adam_t)
        .chain(state.shadow_adam_t.iter().copied());
    for t in steps {
        if t > state.updates || t > i32::MAX as u64 {
            bail!(
                "{shown}: an optimiser's step count {t} is over the run's {} updates (or {})",
                state.updates,
                i32::MAX
            );
        }
    }
    let shadows_then = cfg.train.shadow_actors;
    let mut t = Trainer::new(config(cfg, state.episode)?, state.seed)?;
    let err = |e: String| anyhow!("{shown}: {e}");
    {
        let a = &mut t.agent;
        let (al, cl) = (a.actor.tensors(), a.critic.tensors());
        file.read_layout("", &al, &mut a.actor_p).map_err(err)?;
        file.read_layout("", &cl, &mut a.critic_p).map_err(err)?;
        file.read_layout("target.", &al, &mut a.actor_t)
            .map_err(err)?;
        file.read_layout("target.", &cl, &mut a.critic_t)
            .map_err(err)?;
        let (na, nc) = (a.actor_p.len(), a.critic_p.len());
        file.read_into("adam.actor.m", &[na], &mut a.actor_adam.m)
            .map_err(err)?;
        file.read_into("adam.actor.v", &[na], &mut a.actor_adam.v)
            .map_err(err)?;
        file.read_into("adam.critic.m", &[nc], &mut a.critic_adam.m)
            .map_err(err)?;
        file.read_into("adam.critic.v", &[nc], &mut a.critic_adam.v)
            .map_err(err)?;
        a.actor_adam.t = state.actor_adam_t;
        a.critic_adam.t = state.critic_adam_t;
        match (&mut a.twin, state.twin_adam_t) {
            (Some(tw), Some(t)) => {
                file.read_layout("twin.", &cl, &mut tw.p).map_err(err)?;
                file.read_layout("target.twin.", &cl, &mut tw.t)
                    .map_err(err)?;
                file.read_into("adam.twin.m", &[nc], &mut tw.adam.m)
                    .map_err(err)?;
                file.read_into("adam.twin.v", &[nc], &mut tw.adam.v)
                    .map_err(err)?;
                tw.adam.t = t;
            }
            (None, None) => {}
            (Some(_), None) => bail!("{shown}: a TD3 run's checkpoint without its second critic"),
            (None, Some(_)) => bail!("{shown}: a second critic in a DDPG run's checkpoint"),
        }
        // The bf16 copies follow the weights just read (bf16 runs only).
        a.repack();
    }
    {
        let r = &mut t.replay;
        let (cap, w) = (r.capacity, r.obs_len);
        file.read_into("replay.obs", &[cap, w], &mut r.obs)
            .map_err(err)?;
        file.read_into("replay.next", &[cap, w], &mut r.next)
            .map_err(err)?;
        file.read_into("replay.act", &[cap, 1], &mut r.act)
            .map_err(err)?;
        file.read_into("replay.rew", &[cap, 1], &mut r.rew)
            .map_err(err)?;
        file.read_into("replay.term", &[cap, 1], &mut r.term)
            .map_err(err)?;
        // The ring fills from slot 0: until it is full the next slot is the count held.
        if state.replay_len > cap
            || state.replay_pos >= cap
            || (state.replay_len < cap && state.replay_pos != state.replay_len)
        {
            bail!(
                "{shown}: replay position {} with {} of {cap} transitions held is not one a run reaches",
                state.replay_pos,
                state.replay_len
            );
        }
        r.len = state.replay_len;
        r.pos = state.replay_pos;
        match (&mut r.priorities, state.replay_max_priority) {
            (Some(p), Some(max)) => {
                file.read_into("replay.priority", &[cap], &mut p.leaf)
                    .map_err(err)?;
                p.rebuild(r.len, max).map_err(err)?;
            }
            (None, None) if !file.holds("replay.priority") => {}
            (Some(_), None) => bail!(
                "{shown}: its embedded config samples the replay memory by priority, but it \
                 records no largest priority"
            ),
            (None, _) => bail!(
                "{shown}: it holds replay priorities, but its embedded config has \
                 train.ddpg.priority_alpha = 0: a run cannot resume under another config"
            ),
        }
        match (r.demo.is_empty(), file.holds("replay.demo")) {
            (false, true) => {
                file.read_into("replay.demo", &[cap], &mut r.demo)
                    .map_err(err)?;
                if let Some(i) = r.demo.iter().position(|&d| d != 0.0 && d != 1.0) {
                    bail!(
                        "{shown}: replay slot {i} is marked {} (a demonstration is 1, else 0)",
                        r.demo[i]
                    );
                }
                if let Some(i) = r.demo[r.len..].iter().position(|&d| d != 0.0) {
                    bail!(
                        "{shown}: replay slot {} is marked a demonstration's, but holds no transition",
                        r.len + i
                    );
                }
            }
            (true, false) => {}
            (false, false) => bail!(
                "{shown}: its embedded config has train.demos > 0, but it holds no marks of \
                 which transitions are demonstrations"
            ),
            (true, true) => bail!(
                "{shown}: it marks demonstrations in the replay memory, but its embedded \
                 config has train.demos = 0: a run cannot resume under another config"
            ),
        }
    }
    if let (Some(episode), Some(report)) = (state.best_episode, state.best_report) {
        let mut params = vec![0.0; t.agent.actor_p.len()];
        file.read_into("best.actor", &[params.len()], &mut params)
            .map_err(err)?;
        t.best = Some(Best {
            params,
            episode,
            steps: state.best_steps,
            updates: state.best_updates,
            wall_time_s: state.best_wall_time_s,
            report,
        });
    }
    match &mut t.actor_avg {
        Some(avg) => file
            .read_into("actor.average", &[avg.len()], avg)
            .map_err(err)?,
        // Else the checksum, which covers the average, would call an edited config damage.
        None if file.holds("actor.average") => bail!(
            "{shown}: it holds an averaged actor (`actor.average`), but its embedded config has \
             train.actor_average = 0: a run cannot resume under another config"
        ),
        None => {}
    }
    // The shadows and the best ensemble as the checkpoint has them: a fork may train more
    // or fewer (the first ones go on, new ones start from their own initialisation).
    let k = state.shadow_adam_t.len();
    if k > MAX_SHADOW_ACTORS || k != shadows_then {
        bail!(
            "{shown}: it holds {k} shadow actors' states, and its embedded config has \
             train.shadow_actors = {shadows_then}"
        );
    }
    let mut shadows: Vec<Shadow> = (0..k)
        .map(|i| Shadow::new(&t.agent.actor, &t.agent.critic, &t.cfg.train, t.seed, i))
        .collect();
    let (al, na) = (t.agent.actor.tensors(), t.agent.actor_p.len());
    for (i, (s, &steps)) in shadows.iter_mut().zip(&state.shadow_adam_t).enumerate() {
        file.read_layout(&format!("shadow{i}."), &al, &mut s.p)
            .map_err(err)?;
        file.read_into(&format!("adam.shadow{i}.m"), &[na], &mut s.adam.m)
            .map_err(err)?;
        file.read_into(&format!("adam.shadow{i}.v"), &[na], &mut s.adam.v)
            .map_err(err)?;
        s.adam.t = steps;
        if let Some(avg) = &mut s.avg {
            file.read_into(&format!("shadow{i}.average"), &[na], avg)
                .map_err(err)?;
        }
    }
    let best_ensemble = match state.best_ensemble {
        Some(b) if k > 0 => {
            let mut params = vec![0.0; (k + 1) * na];
            file.read_into("best.ensemble", &[params.len()], &mut params)
                .map_err(err)?;
            Some(b.with(params))
        }
        None if !file.holds("best.ensemble") => None,
        None => bail!("{shown}: it holds a best ensemble's weights, but no record of it"),
        Some(_) => bail!("{shown}: a best ensemble is recorded in a run without shadow actors"),
    };
    let want = md
        .get("checksum")
        .ok_or_else(|| anyhow!("{shown}: no checksum of its tensor data"))?;
    let mut all = run_tensors(&t);
    all.extend(ensemble_tensors(&t, &shadows, best_ensemble.as_ref()));
    let got = format!("{:016x}", checksum(&all));
    drop(all);
    if *want != got {
        bail!(
            "{shown}: the tensor data does not match its checksum ({got}, recorded {want}): the file is damaged"
        );
    }
    for (to, from) in t.agent.shadows.iter_mut().zip(&shadows) {
        to.p.copy_from_slice(&from.p);
        to.adam.m.copy_from_slice(&from.adam.m);
        to.adam.v.copy_from_slice(&from.adam.v);
        to.adam.t = from.adam.t;
        if let (Some(to), Some(from)) = (&mut to.avg, &from.avg) {
            to.copy_from_slice(from);
        }
    }
    // An ensemble of another size is not the one this run would choose from.
    if t.agent.shadows.len() == k {
        t.best_ensemble = best_ensemble;
    }
    t.last_selection = state.last_selection;
    t.prior_seconds = state.elapsed_s;
    t.forks = state.forks;
    t.restore_counters(state.episode, state.total_steps, state.updates);
    Ok(t)
}
