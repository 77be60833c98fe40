//! Branching a run (`train --fork`): a checkpoint continued under a changed config, so that a
//! study of what comes after a shared start (the curriculum's first stages, 57 % of a recipe
//! run's steps) trains that start once. What a fork may change, and the record it keeps.

use crate::config::Config;
use serde::{Deserialize, Serialize};

/// One branch point of a run: its checkpoints and policy files carry it, since their config
/// is the fork's and the episodes before the branch were trained under the parent's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fork {
    /// The checkpoint branched from (its path as given).
    pub from: String,
    /// The episodes the parent had trained: the fork's own begin here.
    pub episode: u64,
    /// What the fork changed, `key: parent's value → fork's value`.
    pub changes: Vec<String>,
}

/// What a fork may change: what the run does from its episode on. Everything else (the
/// networks, the observation, the replay memory's layout, the seed) is the checkpoint's
/// state or would make it mean something else.
const MAY_CHANGE: &[&str] = &[
    "train.schedule",
    "train.stages",
    "train.gen_every",
    "train.ddpg.",
    "train.noise.",
    "train.td3.",
    "train.select_every",
    "train.select_episodes",
    "train.select_map",
    "train.select_seed",
    "train.checkpoint_every",
    "train.stage_checkpoints",
    "train.parallel_update",
    "train.precision",
    "train.shadow_actors",
    "sim.reward.",
];

/// Within `MAY_CHANGE`, what shapes the checkpoint's state after all: the replay memory's
/// layout, the critic's outputs (the clearance head), and what a stored transition means (its
/// n-step return).
const MAY_NOT_CHANGE: &[&str] = &[
    "train.ddpg.replay_capacity",
    "train.ddpg.priority_alpha",
    "train.ddpg.aux_clearance",
    "train.ddpg.n_step",
];

/// Whether `new` scores the selection on another set than `old`: a fork that changes it
/// starts its choice afresh (`Trainer::select` compares scores on one set only).
pub fn reselects(old: &Config, new: &Config) -> bool {
    let (a, b) = (&old.train, &new.train);
    (&a.select_map, a.select_episodes, a.select_seed)
        != (&b.select_map, b.select_episodes, b.select_seed)
}

/// The keys `new` changes from `old` at episode `episode`, as `key: old → new`, or why a fork
/// may not make the change.
pub fn changes(old: &Config, new: &Config, episode: u64) -> Result<Vec<String>, String> {
    let (a, b) = (flat(old)?, flat(new)?);
    if let Some((key, v)) = b.iter().find(|(k, _)| !a.iter().any(|(ka, _)| ka == k)) {
        // Only a table of the fork's own that the parent's lacks: not a key a config sets.
        return Err(format!("{key} = {v} is not a key of the checkpoint's run"));
    }
    let mut changed = Vec::new();
    for (key, va) in &a {
        let vb = b.iter().find(|(k, _)| k == key).map(|(_, v)| v);
        if vb == Some(va) {
            continue;
        }
        let allowed = MAY_CHANGE
            .iter()
            .any(|p| key == p.trim_end_matches('.') || (p.ends_with('.') && key.starts_with(p)))
            && !MAY_NOT_CHANGE.contains(&key.as_str());
        let shown = vb.map_or("(none)".to_string(), |v| v.to_string());
        if key == "train.ddpg.gamma" && old.train.ddpg.n_step > 1 {
            return Err(format!(
                "train.ddpg.gamma is {va} in the checkpoint's run and {shown} in the fork's, and \
                 its replay memory holds {}-step returns summed with the old γ",
                old.train.ddpg.n_step
            ));
        }
        if !allowed {
            return Err(format!(
                "{key} is {va} in the checkpoint's run and {shown} in the fork's: a fork may \
                 change only what the run does from its episode on ({})",
                MAY_CHANGE
                    .iter()
                    .map(|p| match p.strip_suffix('.') {
                        Some(table) => format!("{table}.*"),
                        None => p.to_string(),
                    })
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        changed.push(format!("{key}: {va} → {shown}"));
    }
    check_plan(old, new, episode)?;
    Ok(changed)
}

/// Every leaf of the config's settable table (each key, at its default too) as `dotted.key`
/// and its value's TOML text; arrays whole.
fn flat(cfg: &Config) -> Result<Vec<(String, String)>, String> {
    fn walk(prefix: &str, t: &toml::Table, out: &mut Vec<(String, String)>) {
        for (k, v) in t {
            let key = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(sub) => walk(&key, sub, out),
                _ => out.push((key, v.to_string())),
            }
        }
    }
    let table = cfg.settable_table().map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    walk("", &table, &mut out);
    Ok(out)
}

/// The episodes before `episode` were the parent's: the fork's stages must place them where
/// the parent's did, and the run's length (over which the noise and the rates move) stays.
fn check_plan(old: &Config, new: &Config, episode: u64) -> Result<(), String> {
    let (a, b) = (old.train.stage_plan(), new.train.stage_plan());
    let total = |p: &[crate::rl::config::StageConfig]| p.iter().map(|s| s.episodes).sum::<u64>();
    if total(&a) != total(&b) {
        return Err(format!(
            "the fork's stages have {} episodes in all and the checkpoint's run {}: a fork keeps \
             the run's length, over which the exploration noise and the rate schedules move",
            total(&b),
            total(&a)
        ));
    }
    let mut first = 0;
    for (i, s) in a.iter().enumerate() {
        if first >= episode {
            break;
        }
        let Some(t) = b.get(i) else {
            unreachable!("the totals agree, so the fork has a stage where the parent had one");
        };
        let ends_before = first + s.episodes <= episode;
        let moved = if ends_before {
            t.episodes != s.episodes
        } else {
            // The stage under way may end at the branch, not before it.
            first + t.episodes < episode
        };
        if t.map != s.map || moved {
            return Err(format!(
                "stage {} was {} episodes on {} in the checkpoint's run and is {} on {} in the \
                 fork's: the episodes before the fork's {episode} are the checkpoint's and \
                 must stay where they were",
                i + 1,
                s.episodes,
                s.map,
                t.episodes,
                t.map
            ));
        }
        let generated = s
            .map
            .split('+')
            .any(|p| crate::mapgen::Kind::parse_source(p.trim()).is_some());
        if !ends_before && generated && old.train.gen_every != new.train.gen_every {
            return Err(format!(
                "train.gen_every would change in the middle of stage {} (episode {episode}): \
                 fork at a stage's end to change it",
                i + 1
            ));
        }
        first += s.episodes;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn generalize(episodes: u64) -> Config {
        let mut c = Config::default();
        c.train.schedule = crate::rl::config::Schedule::Generalize;
        c.train.episodes = episodes;
        c
    }

    #[test]
    fn a_fork_changes_what_comes_after_its_episode_and_nothing_before() {
        let old = generalize(10);
        let mut new = old.clone();
        new.train.schedule = crate::rl::config::Schedule::Rehearse;
        new.train.ddpg.actor_lr = 1e-5;
        new.sim.reward.geodesic_margin = 15.0;
        let got = changes(&old, &new, 6).unwrap();
        assert_eq!(
            got,
            [
                "sim.reward.geodesic_margin: 0.0 → 15.0",
                "train.ddpg.actor_lr: 0.0003 → 0.00001",
                "train.schedule: \"generalize\" → \"rehearse\"",
            ]
        );
        assert_eq!(changes(&old, &old, 6).unwrap(), Vec::<String>::new());
        // Rehearse's last stage begins at 6: a fork inside Env-2's stage may not move it.
        assert!(changes(&old, &new, 5).is_ok(), "stage 2 is Env-2 in both");
        let mut late = old.clone();
        late.train.stages = vec![
            crate::rl::config::StageConfig {
                map: "env1".into(),
                episodes: 3,
            },
            crate::rl::config::StageConfig {
                map: "env2".into(),
                episodes: 2,
            },
            crate::rl::config::StageConfig {
                map: "gen:mixed".into(),
                episodes: 5,
            },
        ];
        let e = changes(&old, &late, 6).unwrap_err();
        assert!(e.contains("stage 2 was 3 episodes on env2"), "{e}");
        // Inside stage 2 (episode 4) its end may move as long as it still holds episode 4.
        assert!(changes(&old, &late, 4).is_ok());
        assert!(changes(&old, &late, 5).is_ok(), "it may end at the branch");
        let mut early = late.clone();
        early.train.stages[1].episodes = 1;
        early.train.stages[2].episodes = 6;
        let e = changes(&old, &early, 5).unwrap_err();
        assert!(e.contains("stage 2 was 3 episodes on env2"), "{e}");
        let mut gen_every = old.clone();
        gen_every.train.gen_every = 3;
        assert!(changes(&old, &gen_every, 6).is_ok(), "at a stage's end");
        let e = changes(&old, &gen_every, 7).unwrap_err();
        assert!(e.contains("in the middle of stage 3"), "{e}");
        assert!(
            changes(&old, &gen_every, 4).is_ok(),
            "stage 2 generates no maps"
        );
        for (edit, key) in [
            (
                &(|c: &mut Config| c.sim.beams = 10) as &dyn Fn(&mut Config),
                "sim.beams",
            ),
            (
                &|c: &mut Config| c.train.net.trunk = vec![8],
                "train.net.trunk",
            ),
            (
                &|c: &mut Config| c.train.ddpg.replay_capacity = 50,
                "train.ddpg.replay_capacity",
            ),
            (
                &|c: &mut Config| c.train.ddpg.priority_alpha = 0.6,
                "train.ddpg.priority_alpha",
            ),
            (
                &|c: &mut Config| c.train.actor_average = 1e-4,
                "train.actor_average",
            ),
            (&|c: &mut Config| c.sim.max_steps = 100, "sim.max_steps"),
            (
                &|c: &mut Config| c.train.ddpg.aux_clearance = 1.0,
                "train.ddpg.aux_clearance",
            ),
            (
                &|c: &mut Config| c.train.ddpg.n_step = 3,
                "train.ddpg.n_step",
            ),
        ] {
            let mut c = old.clone();
            edit(&mut c);
            let e = changes(&old, &c, 6).unwrap_err();
            assert!(e.starts_with(&format!("{key} is ")), "{e}");
        }
        // γ may change where the memory holds one-step transitions, not n-step sums.
        let mut gamma = old.clone();
        gamma.train.ddpg.gamma = 0.8;
        assert!(changes(&old, &gamma, 6).is_ok());
        let (mut n3, mut n3_gamma) = (old.clone(), gamma.clone());
        n3.train.ddpg.n_step = 3;
        n3_gamma.train.ddpg.n_step = 3;
        let e = changes(&n3, &n3_gamma, 6).unwrap_err();
        assert!(e.contains("3-step returns summed with the old γ"), "{e}");
        let mut longer = old.clone();
        longer.train.episodes = 12;
        let e = changes(&old, &longer, 6).unwrap_err();
        assert!(
            e.starts_with("train.episodes is 10 in the checkpoint's run and 12"),
            "{e}"
        );
        assert!(e.contains("train.ddpg.*, train.noise.*"), "{e}");
        let mut longer = late.clone();
        longer.train.stages[2].episodes = 7;
        let e = changes(&old, &longer, 6).unwrap_err();
        assert!(
            e.contains("12 episodes in all and the checkpoint's run 10"),
            "{e}"
        );
    }
}
