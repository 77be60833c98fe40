//! The one configuration of a run: `[sim]` (the world) and `[train]` (learning), each with
//! the paper's values as defaults. A TOML file overrides any of it; unknown keys are errors.

use crate::nn::ActorKind;
use crate::rl::config::{Schedule, TrainConfig};
use crate::sim::SimConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Experiment 5, navtui's recipe: what the study in the README measured to help, as the
/// `--set` values it applies over experiment 4. Like every preset it replaces a config file's
/// values for the keys it names; `--set` is applied after it and wins.
pub const RECIPE: [&str; 13] = [
    "train.ddpg.actor_lr=3e-5",
    "train.ddpg.critic_lr=1e-4",
    "sim.observation=egocentric",
    "train.ddpg.replay_capacity=100000",
    "train.schedule=rehearse",
    "train.ddpg.gamma=0.97",
    "sim.reward.r_collision=-5.0",
    "train.gen_every=1",
    "train.select_map=\"env2+gen:mixed\"",
    "train.select_episodes=500",
    "train.actor_average=1e-4",
    "sim.reward.distance=geodesic",
    "sim.reward.geodesic_margin=15.0",
];

/// The keys `--experiment n` sets: the paper's presets the actor and the schedule, the
/// recipe its own besides.
fn preset_keys(n: u8) -> Vec<&'static str> {
    let mut keys = vec!["train.actor", "train.schedule"];
    if n == 5 {
        keys.extend(
            RECIPE
                .iter()
                .filter_map(|kv| kv.split_once('=').map(|(k, _)| k)),
        );
    }
    keys
}

fn read(path: &Path) -> anyhow::Result<String> {
    crate::fsio::read_text_limited(path, crate::fsio::CONFIG_LIMIT, "a config")
        .map_err(|e| anyhow::anyhow!("{}: cannot read: {e}", path.display()))
}

/// The line where a TOML document gives `key` (dotted: `sim.reward.r_reach`), if it does.
fn line_of(text: &str, key: &str) -> Option<usize> {
    let doc = toml::de::DeTable::parse(text).ok()?;
    let mut table = doc.get_ref();
    let mut start = None;
    let mut parts = key.split('.').peekable();
    while let Some(part) = parts.next() {
        let (k, v) = table.iter().find(|(k, _)| k.get_ref().as_ref() == part)?;
        start = Some(k.span().start);
        if parts.peek().is_some() {
            match v.get_ref() {
                toml::de::DeValue::Table(t) => table = t,
                _ => return None,
            }
        }
    }
    Some(text[..start?.min(text.len())].matches('\n').count() + 1)
}

fn value_at<'a>(table: &'a toml::Table, key: &str) -> Option<&'a toml::Value> {
    let mut parts = key.split('.');
    let mut at = table.get(parts.next()?)?;
    for part in parts {
        at = at.as_table()?.get(part)?;
    }
    Some(at)
}

/// Bytes the replay memory may take (a checkpoint holds it whole and must stay under its
/// 4 GiB read limit with the networks beside it).
pub const REPLAY_BUDGET: f64 = 2.0 * (1u64 << 30) as f64;
/// Bytes the update's batch buffers may take.
pub const BATCH_BUDGET: f64 = 2.0 * (1u64 << 30) as f64;

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    pub sim: SimConfig,
    pub train: TrainConfig,
}

impl Config {
    /// The presets of `--experiment`. 1–4 are the paper's (Table 2 is authoritative): 1 flat
    /// and simple, 2 hierarchical and simple, 3 flat and curriculum, 4 hierarchical and
    /// curriculum; they set the actor and the schedule only. 5 is navtui's recipe, measured in the README
    /// ("A recipe that beats the paper"): experiment 4's actor and curriculum with
    /// [`RECIPE`]'s changes.
    pub fn apply_experiment(&mut self, n: u8) -> Result<(), String> {
        let (actor, schedule) = match n {
            1 => (ActorKind::Flat, Schedule::Simple),
            2 => (ActorKind::Hierarchical, Schedule::Simple),
            3 => (ActorKind::Flat, Schedule::Curriculum),
            4 | 5 => (ActorKind::Hierarchical, Schedule::Curriculum),
            _ => return Err(format!("--experiment must be 1, 2, 3, 4 or 5, got {n}")),
        };
        self.train.actor = actor;
        self.train.schedule = schedule;
        if n == 5 {
            *self = std::mem::take(self)
                .with_sets(&RECIPE.map(String::from))
                .map_err(|e| format!("experiment 5's recipe: {e}"))?;
        }
        Ok(())
    }

    pub fn load(path: &Path) -> anyhow::Result<Config> {
        Config::parse(&read(path)?, &path.display().to_string())
    }

    /// The file (or the defaults) with `--experiment`'s preset over it. A key the file sets
    /// away from its default and the preset to another value is refused: the preset would
    /// replace it without a word (`--set`, applied after the preset, is how to change one of
    /// its values). A default written out (a whole config, as runs write theirs) is the
    /// presets' to set.
    pub fn load_with_experiment(
        path: Option<&Path>,
        experiment: Option<u8>,
    ) -> anyhow::Result<Config> {
        let Some(path) = path else {
            let mut cfg = Config::default();
            if let Some(n) = experiment {
                cfg.apply_experiment(n).map_err(anyhow::Error::msg)?;
            }
            return Ok(cfg);
        };
        let text = read(path)?;
        let label = path.display().to_string();
        let file = Config::parse(&text, &label)?;
        let Some(n) = experiment else {
            return Ok(file);
        };
        let mut cfg = file.clone();
        cfg.apply_experiment(n).map_err(anyhow::Error::msg)?;
        let (theirs, ours) = (file.settable_table()?, cfg.settable_table()?);
        let default = Config::default().settable_table()?;
        for key in preset_keys(n) {
            let Some(line) = line_of(&text, key) else {
                continue;
            };
            let (was, is) = (value_at(&theirs, key), value_at(&ours, key));
            if was != is && was != value_at(&default, key) {
                let show = |v: Option<&toml::Value>| v.map_or("(none)".into(), |v| v.to_string());
                anyhow::bail!(
                    "{label}:{line}: {key} = {} is what --experiment {n} sets to {}: drop it from the file, or change the preset's value with --set {key}=… (applied after it)",
                    show(was),
                    show(is)
                );
            }
        }
        Ok(cfg)
    }

    pub fn parse(text: &str, label: &str) -> anyhow::Result<Config> {
        let cfg: Config = toml::from_str(text).map_err(|e| {
            let (line, col) = e.span().map_or((0, 0), |s| {
                let before = &text[..s.start.min(text.len())];
                (
                    before.matches('\n').count() + 1,
                    before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1,
                )
            });
            anyhow::anyhow!("{label}:{line}:{col}: {}", e.message().trim())
        })?;
        cfg.validate().map_err(|e| {
            // The message begins with the key it is about (`sim.beams must be …`): point to
            // the line that gives it.
            let key = e
                .split(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == '.'))
                .next()
                .unwrap_or_default();
            match line_of(text, key) {
                Some(line) => anyhow::anyhow!("{label}:{line}: {e}"),
                None => anyhow::anyhow!("{label}: {e}"),
            }
        })?;
        Ok(cfg)
    }

    pub fn validate(&self) -> Result<(), String> {
        self.sim.validate()?;
        self.train.validate()?;
        let scans = self.train.net.scan_len(self.sim.beams);
        if scans > crate::sim::config::MAX_BEAMS {
            return Err(format!(
                "sim.beams × (1 + train.net.past_scans) = {scans} laser inputs, over the {} a network may read",
                crate::sim::config::MAX_BEAMS
            ));
        }
        self.check_memory()
    }

    /// Floats the networks read per step: the observation and the earlier scans.
    pub fn input_len(&self) -> usize {
        self.train.net.input_len(self.sim.beams)
    }

    /// Refuses a run whose replay memory or batch buffers would exceed their budgets, before
    /// anything is allocated for them.
    fn check_memory(&self) -> Result<(), String> {
        let gib = |b: f64| b / f64::from(1u32 << 30);
        let obs = self.input_len() as f64;
        let d = &self.train.ddpg;
        // Per transition: observation, next observation, action, reward, terminal flag; with
        // prioritised replay its f32 priority and at most 4 f64 sums (a power-of-two tree);
        // with demonstrations their f32 mark.
        let priority = if d.priority_alpha > 0.0 { 36.0 } else { 0.0 };
        let mark = if self.train.demos > 0.0 { 4.0 } else { 0.0 };
        let replay = d.replay_capacity as f64 * ((2.0 * obs + 3.0) * 4.0 + priority + mark);
        if replay > REPLAY_BUDGET {
            return Err(format!(
                "train.ddpg.replay_capacity = {} needs {:.1} GiB of replay memory, over the {:.0} GiB budget",
                d.replay_capacity,
                gib(replay),
                gib(REPLAY_BUDGET)
            ));
        }
        // Activations, their gradients and the sampled batch, for both networks, in f32
        // (a generous factor 8 over the units of every layer).
        let n = &self.train.net;
        let units: usize = [&n.obstacle, &n.goal, &n.trunk, &n.critic]
            .iter()
            .flat_map(|v| v.iter())
            .sum();
        let batch = d.batch as f64 * (units as f64 + 2.0 * obs) * 4.0 * 8.0;
        if batch > BATCH_BUDGET {
            return Err(format!(
                "train.ddpg.batch = {} needs about {:.1} GiB of update buffers with these layer sizes, over the {:.0} GiB budget",
                d.batch,
                gib(batch),
                gib(BATCH_BUDGET)
            ));
        }
        Ok(())
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("the config serialises")
    }

    pub fn load_or_default(path: Option<&Path>) -> anyhow::Result<Config> {
        path.map_or_else(|| Ok(Config::default()), Config::load)
    }

    /// The file (or the defaults), then each `KEY=VALUE` of `--set` in order.
    pub fn load_with_overrides(path: Option<&Path>, sets: &[String]) -> anyhow::Result<Config> {
        Config::load_or_default(path)?.with_sets(sets)
    }

    /// This config with each `KEY=VALUE` of `--set` applied in order, validated. Commands
    /// apply it last, after the file and the presets of their own flags, so `--set` wins.
    pub fn with_sets(self, sets: &[String]) -> anyhow::Result<Config> {
        if sets.is_empty() {
            return Ok(self);
        }
        let mut table = self.settable_table()?;
        let before = table.clone();
        for set in sets {
            apply_set(&mut table, set).map_err(|e| anyhow::anyhow!("--set {set}: {e}"))?;
        }
        let cfg: Config = match toml::Value::Table(table).try_into() {
            Ok(cfg) => cfg,
            Err(e) => return Err(culprit(before, sets, &e)),
        };
        cfg.validate().map_err(|e| anyhow::anyhow!("--set: {e}"))?;
        Ok(cfg)
    }

    /// This config as the table `--set` writes into: every key, the ones files leave out at
    /// their defaults too (`apply_set` takes only keys the table has, so that a typo is an
    /// error). A new key skipped at its default must be added here; the test
    /// `every_key_serde_reads_takes_a_set` names any that is missing.
    pub(crate) fn settable_table(&self) -> anyhow::Result<toml::Table> {
        // Flags applied before the --set values may hold integers TOML cannot (over 2^63 − 1).
        let mut table = toml::Table::try_from(self)
            .map_err(|e| anyhow::anyhow!("{e}: integers in a config are at most {}", i64::MAX))?;
        if let Some(toml::Value::Table(t)) = table.get_mut("train") {
            t.entry("precision")
                .or_insert_with(|| self.train.precision.to_string().into());
            t.entry("algo")
                .or_insert_with(|| self.train.algo.name().into());
            t.entry("gen_every")
                .or_insert_with(|| (self.train.gen_every as i64).into());
            t.entry("actor_average")
                .or_insert_with(|| self.train.actor_average.into());
            t.entry("demos").or_insert_with(|| self.train.demos.into());
            t.entry("shadow_actors")
                .or_insert_with(|| (self.train.shadow_actors as i64).into());
            t.entry("stage_checkpoints")
                .or_insert_with(|| self.train.stage_checkpoints.into());
            if let Some(toml::Value::Table(net)) = t.get_mut("net") {
                net.entry("critic_activation").or_insert_with(|| {
                    toml::Value::try_from(self.train.net.critic_activation).expect("a name")
                });
                net.entry("critic_norm").or_insert_with(|| {
                    toml::Value::try_from(self.train.net.critic_norm).expect("a name")
                });
                net.entry("past_scans")
                    .or_insert_with(|| (self.train.net.past_scans as i64).into());
                net.entry("past_stride")
                    .or_insert_with(|| (self.train.net.past_stride as i64).into());
            }
            if let Some(toml::Value::Table(ddpg)) = t.get_mut("ddpg") {
                ddpg.entry("n_step")
                    .or_insert_with(|| (self.train.ddpg.n_step as i64).into());
                ddpg.entry("updates_per_step")
                    .or_insert_with(|| (self.train.ddpg.updates_per_step as i64).into());
                ddpg.entry("pre_tanh_cost")
                    .or_insert_with(|| self.train.ddpg.pre_tanh_cost.into());
                ddpg.entry("pre_tanh_free")
                    .or_insert_with(|| self.train.ddpg.pre_tanh_free.into());
                ddpg.entry("priority_alpha")
                    .or_insert_with(|| self.train.ddpg.priority_alpha.into());
                ddpg.entry("priority_beta")
                    .or_insert_with(|| self.train.ddpg.priority_beta.into());
                ddpg.entry("aux_clearance")
                    .or_insert_with(|| self.train.ddpg.aux_clearance.into());
                ddpg.entry("demo_bc")
                    .or_insert_with(|| self.train.ddpg.demo_bc.into());
                ddpg.entry("actor_lr_final")
                    .or_insert_with(|| self.train.ddpg.actor_lr_final.into());
            }
            if !t.contains_key("td3") {
                let td3 = toml::Table::try_from(&self.train.td3).expect("plain numbers");
                t.insert("td3".into(), td3.into());
            }
        }
        if let Some(toml::Value::Table(t)) = table.get_mut("sim") {
            t.entry("observation")
                .or_insert_with(|| self.sim.observation.name().into());
            t.entry("range_inputs")
                .or_insert_with(|| self.sim.range_inputs.name().into());
            t.entry("hard_starts")
                .or_insert_with(|| self.sim.hard_starts.into());
            t.entry("hard_start_gap")
                .or_insert_with(|| self.sim.hard_start_gap.into());
            if let Some(toml::Value::Table(r)) = t.get_mut("reward") {
                r.entry("r_proximity")
                    .or_insert_with(|| self.sim.reward.r_proximity.into());
                r.entry("proximity_range")
                    .or_insert_with(|| self.sim.reward.proximity_range.into());
                r.entry("distance").or_insert_with(|| {
                    toml::Value::try_from(self.sim.reward.distance).expect("a name")
                });
                r.entry("geodesic_margin")
                    .or_insert_with(|| self.sim.reward.geodesic_margin.into());
            }
        }
        Ok(table)
    }
}

/// The error of a table the `--set` values made unreadable (a value of the right type that the
/// key does not take, such as an unknown name), naming the `--set` that wrote it: of the last
/// `--set` of each key (an earlier value overwritten is fine), the first that alone makes the
/// table unreadable (each key is read apart from the others).
fn culprit(table: toml::Table, sets: &[String], all: &toml::de::Error) -> anyhow::Error {
    let key = |set: &str| set.split_once('=').map(|(k, _)| k.trim().to_string());
    for (i, set) in sets.iter().enumerate() {
        if sets[i + 1..].iter().any(|later| key(later) == key(set)) {
            continue;
        }
        let mut alone = table.clone();
        if apply_set(&mut alone, set).is_ok()
            && let Err(e) = toml::Value::Table(alone).try_into::<Config>()
        {
            return anyhow::anyhow!("--set {set}: {}", e.message().trim());
        }
    }
    anyhow::anyhow!("--set: {}", all.message().trim())
}

/// Writes one dotted `KEY=VALUE` into the table. Only existing keys may be set, so a typo is
/// an error rather than a silently ignored value.
fn apply_set(table: &mut toml::Table, set: &str) -> Result<(), String> {
    let (key, value) = set
        .split_once('=')
        .ok_or_else(|| "expected KEY=VALUE".to_string())?;
    if key.trim().is_empty() {
        return Err(format!("`{set}`: the key before `=` is empty"));
    }
    let value = parse_value(value.trim());
    if key.trim() == "train.stages" && value.as_array().is_some_and(|a| a.is_empty()) {
        // Empty is what a config without stages holds (the schedule's, 40 000 episodes by
        // default): given on the command line it reads as "no training", which it is not.
        return Err("train.stages = [] names no stage (to train on the schedule's stages, leave train.stages out)".into());
    }
    let path: Vec<&str> = key.trim().split('.').collect();
    let (last, parents) = path.split_last().expect("split yields one part");
    let mut at = table;
    for (i, part) in parents.iter().enumerate() {
        at = match at.get_mut(*part) {
            Some(toml::Value::Table(t)) => t,
            Some(_) => return Err(format!("{} is not a table", path[..=i].join("."))),
            None => return Err(format!("unknown key {}", path[..=i].join("."))),
        };
    }
    match at.get(*last) {
        Some(toml::Value::Integer(_)) if matches!(&value, toml::Value::String(t) if t.parse::<u128>().is_ok()) => {
            Err(format!("{key}: integers are at most {}", i64::MAX))
        }
        Some(old) if old.type_str() != value.type_str() && !numeric_pair(old, &value) => {
            Err(format!(
                "{key} takes {}, not {}",
                with_article(old.type_str()),
                with_article(value.type_str())
            ))
        }
        Some(old) => {
            let value = match (old, value) {
                (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
                (_, v) => v,
            };
            at.insert((*last).to_string(), value);
            Ok(())
        }
        None => Err(format!("unknown key {key}")),
    }
}

/// "an integer", "an array", "a string": TOML's type names with their article.
pub(crate) fn with_article(kind: &str) -> String {
    let article = if kind.starts_with(['a', 'e', 'i', 'o', 'u']) {
        "an"
    } else {
        "a"
    };
    format!("{article} {kind}")
}

fn numeric_pair(old: &toml::Value, new: &toml::Value) -> bool {
    matches!((old, new), (toml::Value::Float(_), toml::Value::Integer(_)))
}

fn parse_value(text: &str) -> toml::Value {
    format!("v = {text}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(text.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sets(s: &[&str]) -> Vec<String> {
        s.iter().map(|s| s.to_string()).collect()
    }

    /// The fields serde reads in the table at `path`, from its own error for an unknown one
    /// (every config table denies unknown fields).
    fn fields_serde_reads(full: &toml::Table, path: &[String]) -> Vec<String> {
        let mut probe = full.clone();
        let mut at = &mut probe;
        for part in path {
            at = match at.get_mut(part) {
                Some(toml::Value::Table(t)) => t,
                _ => unreachable!("a table"),
            };
        }
        at.insert("zz_not_a_key".into(), 0.into());
        let e = toml::Value::Table(probe)
            .try_into::<Config>()
            .expect_err("an unknown key is refused")
            .message()
            .to_string();
        let (_, expected) = e.split_once("expected").expect("serde names the fields");
        expected
            .split('`')
            .skip(1)
            .step_by(2)
            .map(String::from)
            .collect()
    }

    #[test]
    fn every_key_serde_reads_takes_a_set() {
        let full = Config::default().settable_table().unwrap();
        let mut tables = vec![Vec::<String>::new()];
        let mut checked = 0;
        while let Some(path) = tables.pop() {
            let mut at = &full;
            for part in &path {
                at = at[part].as_table().unwrap();
            }
            let want = fields_serde_reads(&full, &path);
            assert!(want.len() >= 2, "{path:?}: {want:?}");
            for key in want {
                let dotted = [&path[..], std::slice::from_ref(&key)].concat().join(".");
                assert!(
                    at.contains_key(&key),
                    "{dotted} is read from files but --set cannot reach it: add it to settable_table"
                );
                if at[&key].is_table() {
                    tables.push([&path[..], &[key]].concat());
                }
                checked += 1;
            }
        }
        // All of them, down to the reward's weights and TD3's values.
        assert!(checked > 80, "{checked}");
    }

    #[test]
    fn set_overrides_nested_values() {
        let cfg = Config::load_with_overrides(
            None,
            &sets(&[
                "train.ddpg.actor_lr=3e-5",
                "train.ddpg.batch=16",
                "sim.max_steps=300",
                "train.ddpg.gamma=1",
            ]),
        )
        .unwrap();
        assert_eq!(cfg.train.ddpg.actor_lr, 3e-5);
        assert_eq!(cfg.train.ddpg.batch, 16);
        assert_eq!(cfg.train.ddpg.gamma, 1.0);
        assert_eq!(cfg.sim.max_steps, 300);
    }

    #[test]
    fn precision_is_set_by_name_and_written_only_when_not_f32() {
        use crate::nn::Precision;
        let f32_cfg = Config::default();
        assert!(
            !f32_cfg.to_toml().contains("precision"),
            "f32 files unchanged"
        );
        let cfg = Config::load_with_overrides(None, &sets(&["train.precision=bf16"])).unwrap();
        assert_eq!(cfg.train.precision, Precision::Bf16);
        assert!(cfg.to_toml().contains("precision = \"bf16\""));
        assert_eq!(Config::parse(&cfg.to_toml(), "t").unwrap(), cfg);
        let e = Config::load_with_overrides(None, &sets(&["train.precision=f16"])).unwrap_err();
        assert!(e.to_string().contains("expected `f32` or `bf16`"), "{e}");
    }

    #[test]
    fn algo_observation_and_td3_keys_take_a_set_and_default_files_do_not_change() {
        use crate::rl::ddpg::Algo;
        use crate::sim::Observation;
        let text = Config::default().to_toml();
        for key in ["algo", "td3", "observation"] {
            assert!(!text.contains(key), "{key} written at its default");
        }
        let cfg = Config::load_with_overrides(
            None,
            &sets(&[
                "train.algo=td3",
                "train.td3.policy_delay=3",
                "train.td3.target_noise=0.1",
                "sim.observation=egocentric",
            ]),
        )
        .unwrap();
        assert_eq!(cfg.train.algo, Algo::Td3);
        assert_eq!(cfg.train.td3.policy_delay, 3);
        assert_eq!(cfg.sim.observation, Observation::Egocentric);
        assert_eq!(Config::parse(&cfg.to_toml(), "t").unwrap(), cfg);
        for (bad, why) in [
            ("train.algo=sac", "unknown variant `sac`"),
            (
                "train.td3.policy_delay=0",
                "policy_delay must be between 1 and 1000",
            ),
            ("train.td3.noise_clip=-1", "noise_clip must be in [0, 2]"),
            ("sim.observation=polar", "unknown variant `polar`"),
        ] {
            let e = Config::load_with_overrides(None, &sets(&[bad])).unwrap_err();
            assert!(e.to_string().contains(why), "{bad}: {e}");
        }
        // An unknown name is read back at its own --set, so the error names the key; one a
        // later --set overwrites is no error.
        let e = Config::load_with_overrides(
            None,
            &sets(&[
                "train.algo=ddpg3",
                "train.algo=td3",
                "sim.observation=polar",
                "sim.beams=20",
            ]),
        )
        .unwrap_err();
        assert!(
            e.to_string()
                .starts_with("--set sim.observation=polar: unknown variant `polar`"),
            "{e}"
        );
        let cfg = Config::load_with_overrides(
            None,
            &sets(&["sim.observation=polar", "sim.observation=egocentric"]),
        )
        .unwrap();
        assert_eq!(cfg.sim.observation, Observation::Egocentric);
    }

    #[test]
    fn the_pre_tanh_cost_takes_a_set_is_bounded_and_written_only_when_on() {
        assert!(!Config::default().to_toml().contains("pre_tanh_cost"));
        let cfg =
            Config::load_with_overrides(None, &sets(&["train.ddpg.pre_tanh_cost=1e-3"])).unwrap();
        assert_eq!(cfg.train.ddpg.pre_tanh_cost, 1e-3);
        assert!(cfg.to_toml().contains("pre_tanh_cost = 0.001"));
        for bad in ["-0.1", "2", "nan", "inf"] {
            let set = format!("train.ddpg.pre_tanh_cost={bad}");
            let e = Config::load_with_overrides(None, &sets(&[&set])).unwrap_err();
            assert!(
                e.to_string().contains("pre_tanh_cost must be in [0, 1]"),
                "{bad}: {e}"
            );
        }
    }

    #[test]
    fn the_pre_tanh_cost_free_zone_is_bounded_needs_the_cost_and_is_written_only_when_on() {
        assert!(!Config::default().to_toml().contains("pre_tanh_free"));
        let on = [
            "train.ddpg.pre_tanh_cost=1e-3",
            "train.ddpg.pre_tanh_free=3",
        ];
        let cfg = Config::load_with_overrides(None, &sets(&on)).unwrap();
        assert_eq!(cfg.train.ddpg.pre_tanh_free, 3.0);
        assert!(cfg.to_toml().contains("pre_tanh_free = 3.0"));
        let e =
            Config::load_with_overrides(None, &sets(&["train.ddpg.pre_tanh_free=3"])).unwrap_err();
        assert!(
            e.to_string().contains("set train.ddpg.pre_tanh_cost too"),
            "{e}"
        );
        for bad in ["-1", "9", "nan", "inf"] {
            let set = format!("train.ddpg.pre_tanh_free={bad}");
            let e = Config::load_with_overrides(None, &sets(&[on[0], &set])).unwrap_err();
            assert!(
                e.to_string().contains("pre_tanh_free must be in [0, 8]"),
                "{bad}: {e}"
            );
        }
    }

    #[test]
    fn prioritised_replay_is_bounded_written_only_when_on_and_counted_in_the_memory_budget() {
        let text = Config::default().to_toml();
        assert!(!text.contains("priority"), "{text}");
        let on = [
            "train.ddpg.priority_alpha=0.6",
            "train.ddpg.priority_beta=0.5",
        ];
        let cfg = Config::load_with_overrides(None, &sets(&on)).unwrap();
        let text = cfg.to_toml();
        assert!(text.contains("priority_alpha = 0.6") && text.contains("priority_beta = 0.5"));
        assert_eq!(Config::parse(&text, "t").unwrap(), cfg);
        // β₀ rises linearly to 1 at the last episode.
        let d = &cfg.train.ddpg;
        assert_eq!(d.priority_beta_at(0, 101), 0.5);
        assert_eq!(d.priority_beta_at(50, 101), 0.75);
        assert_eq!(d.priority_beta_at(100, 101), 1.0);
        assert_eq!(d.priority_beta_at(500, 101), 1.0);
        assert_eq!(d.priority_beta_at(0, 1), 1.0);
        // A capacity within the budget without priorities, over it with their tree.
        let cap = (REPLAY_BUDGET / ((2.0 * cfg.input_len() as f64 + 3.0) * 4.0 + 18.0)) as u64;
        let set = format!("train.ddpg.replay_capacity={cap}");
        assert!(Config::load_with_overrides(None, &sets(&[&set])).is_ok());
        let e = Config::load_with_overrides(None, &sets(&[on[0], &set])).unwrap_err();
        assert!(e.to_string().contains("GiB of replay memory"), "{e}");
    }

    #[test]
    fn past_scans_take_a_set_are_bounded_and_written_only_when_on() {
        let text = Config::default().to_toml();
        assert!(!text.contains("past_scans") && !text.contains("past_stride"));
        let cfg = Config::load_with_overrides(
            None,
            &sets(&["train.net.past_scans=2", "train.net.past_stride=3"]),
        )
        .unwrap();
        assert_eq!(
            (cfg.train.net.past_scans, cfg.train.net.past_stride),
            (2, 3)
        );
        assert_eq!(cfg.input_len(), 20 * 3 + 3);
        assert_eq!(Config::parse(&cfg.to_toml(), "t").unwrap(), cfg);
        for (bad, why) in [
            (
                vec!["train.net.past_scans=9"],
                "past_scans must be at most 8",
            ),
            (
                vec!["train.net.past_stride=0"],
                "past_stride must be between 1 and 50",
            ),
            (
                vec!["train.net.past_stride=51"],
                "past_stride must be between 1 and 50",
            ),
            (
                vec!["sim.beams=400", "train.net.past_scans=2"],
                "1200 laser inputs, over the 1000",
            ),
        ] {
            let e = Config::load_with_overrides(None, &sets(&bad)).unwrap_err();
            assert!(e.to_string().contains(why), "{bad:?}: {e}");
        }
    }

    #[test]
    fn critic_norm_takes_a_set_and_is_written_only_when_not_none() {
        use crate::nn::CriticNorm;
        assert!(!Config::default().to_toml().contains("critic_norm"));
        let cfg =
            Config::load_with_overrides(None, &sets(&["train.net.critic_norm=layer"])).unwrap();
        assert_eq!(cfg.train.net.critic_norm, CriticNorm::Layer);
        assert!(cfg.to_toml().contains("critic_norm = \"layer\""));
        assert_eq!(Config::parse(&cfg.to_toml(), "t").unwrap(), cfg);
        for (bad, why) in [
            (
                vec!["train.net.critic_norm=batch"],
                "unknown variant `batch`",
            ),
            (
                vec!["train.net.critic_norm=layer", "train.net.critic=[8,1]"],
                "at least 2 units",
            ),
        ] {
            let e = Config::load_with_overrides(None, &sets(&bad)).unwrap_err();
            assert!(e.to_string().contains(why), "{bad:?}: {e}");
        }
    }

    #[test]
    fn critic_activation_takes_a_set_and_is_written_only_when_not_relu() {
        use crate::nn::linear::Act;
        assert!(!Config::default().to_toml().contains("critic_activation"));
        let cfg =
            Config::load_with_overrides(None, &sets(&["train.net.critic_activation=leaky_relu"]))
                .unwrap();
        assert_eq!(cfg.train.net.critic_activation, Act::LeakyRelu);
        assert!(cfg.to_toml().contains("critic_activation = \"leaky_relu\""));
        assert_eq!(Config::parse(&cfg.to_toml(), "t").unwrap(), cfg);
        for (bad, why) in [
            (
                "train.net.critic_activation=identity",
                "would make the critic linear",
            ),
            ("train.net.critic_activation=gelu", "unknown variant `gelu`"),
        ] {
            let e = Config::load_with_overrides(None, &sets(&[bad])).unwrap_err();
            assert!(e.to_string().contains(why), "{bad}: {e}");
        }
    }

    #[test]
    fn set_rejects_unknown_keys_wrong_types_and_invalid_values() {
        for (bad, why) in [
            (
                "train.ddpg.actor_rate=1e-4",
                "unknown key train.ddpg.actor_rate",
            ),
            ("train.nope.x=1", "unknown key train.nope"),
            ("train.ddpg.batch=big", "takes an integer, not a string"),
            ("train.ddpg.actor_lr", "expected KEY=VALUE"),
            ("train.ddpg.actor_lr=-1", "--set"),
            (
                "train.ddpg.actor_lr=inf",
                "learning rates must be in (0, 1]",
            ),
            (
                "train.ddpg.critic_lr=1e300",
                "learning rates must be in (0, 1]",
            ),
            (
                "sim.reward.r_reach=nan",
                "sim.reward.r_reach must be finite",
            ),
            (
                "sim.reward.lambda_grow=-inf",
                "sim.reward.lambda_grow must be finite",
            ),
            (
                "sim.min_start_target_distance=-5",
                "sim.min_start_target_distance must be finite and >= 0",
            ),
            ("sim.reward.r_proximity=0.1", "r_proximity is a cost"),
            (
                "sim.reward.r_proximity=nan",
                "sim.reward.r_proximity must be finite",
            ),
            ("sim.hard_starts=1.5", "sim.hard_starts is a share"),
            ("sim.hard_starts=-0.1", "sim.hard_starts is a share"),
            ("sim.hard_starts=nan", "sim.hard_starts is a share"),
            ("train.demos=1.5", "train.demos is a share"),
            ("train.demos=-0.1", "train.demos is a share"),
            ("train.demos=nan", "train.demos is a share"),
            ("train.ddpg.demo_bc=1", "set train.demos too"),
            (
                "train.ddpg.demo_bc=-1",
                "train.ddpg.demo_bc must be in [0, 100]",
            ),
            (
                "train.ddpg.demo_bc=inf",
                "train.ddpg.demo_bc must be in [0, 100]",
            ),
            (
                "sim.hard_start_gap=0",
                "sim.hard_start_gap must be positive",
            ),
            (
                "sim.hard_start_gap=inf",
                "sim.hard_start_gap must be positive",
            ),
            (
                "sim.hard_start_gap=1e6",
                "sim.hard_start_gap must be positive",
            ),
        ] {
            let e = Config::load_with_overrides(None, &sets(&[bad])).unwrap_err();
            assert!(e.to_string().contains(why), "{bad}: {e}");
        }
        // The proximity range is checked only where the cost is on: at the paper's 0 a short
        // laser keeps working with the default range.
        assert!(Config::load_with_overrides(None, &sets(&["sim.max_range=15"])).is_ok());
        for range in ["0", "141", "nan"] {
            let set = format!("sim.reward.proximity_range={range}");
            let e =
                Config::load_with_overrides(None, &sets(&["sim.reward.r_proximity=-0.1", &set]))
                    .unwrap_err();
            assert!(
                e.to_string().contains("at most sim.max_range less half"),
                "{set}: {e}"
            );
        }
        let ok = [
            "sim.reward.r_proximity=-0.1",
            "sim.reward.proximity_range=140",
        ];
        assert!(Config::load_with_overrides(None, &sets(&ok)).is_ok());
    }

    #[test]
    fn hard_starts_take_a_set_and_are_written_only_when_on() {
        let paper = toml::to_string(&Config::default()).unwrap();
        assert!(!paper.contains("hard_start"), "{paper}");
        let on = ["sim.hard_starts=0.5", "sim.hard_start_gap=30"];
        let cfg = Config::load_with_overrides(None, &sets(&on)).unwrap();
        assert_eq!((cfg.sim.hard_starts, cfg.sim.hard_start_gap), (0.5, 30.0));
        let text = toml::to_string(&cfg).unwrap();
        assert!(text.contains("hard_starts = 0.5"), "{text}");
        let back: Config = toml::from_str(&text).unwrap();
        assert_eq!(back.sim, cfg.sim);
    }

    #[test]
    fn demos_take_a_set_and_are_written_only_when_on() {
        let paper = toml::to_string(&Config::default()).unwrap();
        assert!(!paper.contains("demos"), "{paper}");
        assert!(!paper.contains("demo_bc"), "{paper}");
        let on = ["train.demos=0.25", "train.ddpg.demo_bc=2"];
        let cfg = Config::load_with_overrides(None, &sets(&on)).unwrap();
        assert_eq!((cfg.train.demos, cfg.train.ddpg.demo_bc), (0.25, 2.0));
        let text = toml::to_string(&cfg).unwrap();
        assert!(
            text.contains("demos = 0.25") && text.contains("demo_bc = 2.0"),
            "{text}"
        );
        let back: Config = toml::from_str(&text).unwrap();
        assert_eq!(back.train, cfg.train);
    }

    #[test]
    fn the_geodesic_distance_takes_a_set_and_is_written_only_when_on() {
        let paper = toml::to_string(&Config::default()).unwrap();
        assert!(!paper.contains("\ndistance = "), "{paper}");
        let cfg =
            Config::load_with_overrides(None, &sets(&["sim.reward.distance=geodesic"])).unwrap();
        assert_eq!(
            cfg.sim.reward.distance,
            crate::sim::ProgressDistance::Geodesic
        );
        let text = toml::to_string(&cfg).unwrap();
        assert!(text.contains("distance = \"geodesic\""), "{text}");
        let back: Config = toml::from_str(&text).unwrap();
        assert_eq!(back.sim, cfg.sim);
        let e = Config::load_with_overrides(None, &sets(&["sim.reward.distance=manhattan"]))
            .unwrap_err();
        assert!(e.to_string().contains("euclidean"), "{e}");
    }

    #[test]
    fn the_geodesic_margin_takes_a_set_needs_the_way_round_and_is_bounded() {
        assert!(!Config::default().to_toml().contains("geodesic_margin"));
        let on = [
            "sim.reward.distance=geodesic",
            "sim.reward.geodesic_margin=15",
        ];
        let cfg = Config::load_with_overrides(None, &sets(&on)).unwrap();
        assert_eq!(cfg.sim.reward.geodesic_margin, 15.0);
        assert!(cfg.to_toml().contains("geodesic_margin = 15.0"));
        assert_eq!(Config::parse(&cfg.to_toml(), "t").unwrap(), cfg);
        // The order of the two does not matter: the config is checked once they are all set.
        let reversed = Config::load_with_overrides(None, &sets(&[on[1], on[0]])).unwrap();
        assert_eq!(reversed, cfg);
        let e = Config::load_with_overrides(None, &sets(&["sim.reward.geodesic_margin=15"]))
            .unwrap_err();
        assert!(e.to_string().contains("needs sim.reward.distance"), "{e}");
        for bad in ["-1", "100.5", "nan", "inf"] {
            let set = format!("sim.reward.geodesic_margin={bad}");
            let e = Config::load_with_overrides(None, &sets(&[on[0], &set])).unwrap_err();
            assert!(
                e.to_string()
                    .contains("geodesic_margin must be in [0, 100]"),
                "{bad}: {e}"
            );
        }
    }
}
