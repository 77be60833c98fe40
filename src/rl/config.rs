//! The training run's configuration (`[train]`): the actor, the schedule of maps, the
//! selection and checkpoint cadence, the networks, DDPG and exploration, the precision.
//! The paper's values are the defaults. Plain data: the trainer reads it, nothing here
//! knows the trainer.

use super::ddpg::{Algo, DdpgConfig, Td3Config};
use super::noise::NoiseConfig;
use crate::nn::{ActorKind, NetConfig, Precision};
use serde::{Deserialize, Serialize};

/// Episodes a run (or a stage, or a period) may have at most: 25 000 times the paper's run.
pub const MAX_EPISODES: u64 = 1_000_000_000;

/// Episodes on each generated map of a `gen:KIND` stage, by default.
pub const DEFAULT_GEN_EVERY: u64 = 10;

fn is_default_gen_every(v: &u64) -> bool {
    *v == DEFAULT_GEN_EVERY
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Schedule {
    /// Env-2 only.
    Simple,
    /// Env-1 for the first half, then Env-2.
    Curriculum,
    /// Env-1 (30 % of the episodes), Env-2 (30 %), then generated maps (`gen:mixed`, 40 %):
    /// the curriculum with a third stage for maps unlike the bundled ones.
    Generalize,
    /// Generalize's stages with Env-2 kept in the last one: Env-2 and the generated maps take
    /// turns there (`env2+gen:mixed`), so that learning new maps does not forget the old.
    Rehearse,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageConfig {
    pub map: String,
    pub episodes: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// The learner: "ddpg" (the paper's) or "td3". Not written when ddpg, like `td3` at its
    /// defaults, so that the paper's runs write the files they always did.
    #[serde(skip_serializing_if = "Algo::is_ddpg")]
    pub algo: Algo,
    #[serde(skip_serializing_if = "Td3Config::is_default")]
    pub td3: Td3Config,
    pub actor: ActorKind,
    pub schedule: Schedule,
    /// Episodes over all stages (the paper: 40 000).
    pub episodes: u64,
    /// When non-empty, these stages replace the schedule (maps by name or path, or
    /// `gen:KIND` for procedurally generated maps; several joined by `+` take turns).
    pub stages: Vec<StageConfig>,
    /// A generator stage draws a new map every this many episodes. Not written at its
    /// default.
    #[serde(skip_serializing_if = "is_default_gen_every")]
    pub gen_every: u64,
    /// Run the two halves of each update on two threads.
    pub parallel_update: bool,
    /// The update's products: "f32" (the paper's; byte-identical on every x86-64) or
    /// "bf16" (AMX with f32 accumulation; refused where the CPU lacks it).
    /// Not written when f32, so that f32 runs write the files they always did.
    #[serde(skip_serializing_if = "Precision::is_f32")]
    pub precision: Precision,
    /// Evaluate the noiseless actor every this many episodes and keep the best (0: never).
    pub select_every: u64,
    /// Episodes per selection map.
    pub select_episodes: u64,
    /// A map, a generator, or several joined by `+` (`env2+gen:mixed`): the actor is then
    /// scored on `select_episodes` of each and kept on their mean.
    pub select_map: String,
    /// Seed of the selection episodes: not the seed-0 set the paper's table is reported on.
    pub select_seed: u64,
    /// Save a checkpoint every this many episodes (0: only at the end and on Ctrl-C).
    pub checkpoint_every: u64,
    /// Also keep the checkpoint at each stage's end, `STEM.epE.ckpt.safetensors` for the
    /// end at episode E: the point `train --fork` branches a run from. Not written when off.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub stage_checkpoints: bool,
    pub net: NetConfig,
    pub ddpg: DdpgConfig,
    pub noise: NoiseConfig,
    /// Not in the paper (its 0: off, and not written to files): after every update an average
    /// of the actor's weights moves this fraction of the way to the online actor, and that
    /// average is the actor the run evaluates, selects and writes. Training itself is the
    /// same either way.
    #[serde(skip_serializing_if = "crate::sim::config::is_zero")]
    pub actor_average: f64,
    /// Not in the paper (its 0: off, and not written to files): the share of the training
    /// episodes the privileged planner drives instead of the noisy actor, its plan's steps
    /// stored and learned from like any other (demonstrations, as in DDPGfD). An episode it
    /// finds no plan for is the actor's as usual.
    #[serde(skip_serializing_if = "crate::sim::config::is_zero")]
    pub demos: f64,
    /// Not in the paper (its 0: none, and not written to files): this many more actors, each
    /// from its own initialisation, trained on every update's sample against the one critic
    /// as the actor is, but never acting: the run's own episodes, critic and actor are what
    /// they are without them. Each selection also scores the ensemble (the actor and these,
    /// steering by the mean of their actions) and keeps its best as the run's
    /// `STEM.ensemble-K` policy files.
    #[serde(skip_serializing_if = "is_zero_usize")]
    pub shadow_actors: usize,
}

fn is_zero_usize(n: &usize) -> bool {
    *n == 0
}

/// The most `train.shadow_actors` a run may train: an ensemble of the actor and these is at
/// most `eval --ensemble`'s 16 members.
pub const MAX_SHADOW_ACTORS: usize = 15;

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            algo: Algo::Ddpg,
            td3: Td3Config::default(),
            actor: ActorKind::Hierarchical,
            schedule: Schedule::Curriculum,
            episodes: 40_000,
            stages: Vec::new(),
            gen_every: DEFAULT_GEN_EVERY,
            parallel_update: false,
            precision: Precision::F32,
            select_every: 500,
            select_episodes: 100,
            select_map: "env2".into(),
            select_seed: 1000,
            checkpoint_every: 250,
            stage_checkpoints: false,
            net: NetConfig::default(),
            ddpg: DdpgConfig::default(),
            noise: NoiseConfig::default(),
            actor_average: 0.0,
            demos: 0.0,
            shadow_actors: 0,
        }
    }
}

impl TrainConfig {
    /// The stages this run goes through.
    pub fn stage_plan(&self) -> Vec<StageConfig> {
        if !self.stages.is_empty() {
            return self.stages.clone();
        }
        let e = self.episodes;
        match self.schedule {
            Schedule::Simple => vec![StageConfig {
                map: "env2".into(),
                episodes: e,
            }],
            Schedule::Curriculum => vec![
                StageConfig {
                    map: "env1".into(),
                    episodes: e / 2,
                },
                StageConfig {
                    map: "env2".into(),
                    episodes: e - e / 2,
                },
            ],
            Schedule::Generalize | Schedule::Rehearse => {
                let third = e * 3 / 10;
                let last = match self.schedule {
                    Schedule::Rehearse => "env2+gen:mixed",
                    _ => "gen:mixed",
                };
                vec![
                    StageConfig {
                        map: "env1".into(),
                        episodes: third,
                    },
                    StageConfig {
                        map: "env2".into(),
                        episodes: third,
                    },
                    StageConfig {
                        map: last.into(),
                        episodes: e - 2 * third,
                    },
                ]
            }
        }
    }

    pub fn validate(&self) -> Result<(), String> {
        // Counts are bounded so that sums cannot wrap and every value fits TOML's integers
        // (a policy or config holding 2^64 − 1 could be written but never read back).
        if !(1..=MAX_EPISODES).contains(&self.gen_every) {
            return Err(format!(
                "train.gen_every must be between 1 and {MAX_EPISODES}, got {}",
                self.gen_every
            ));
        }
        for (key, v) in [
            ("train.episodes", self.episodes),
            ("train.select_every", self.select_every),
            ("train.checkpoint_every", self.checkpoint_every),
        ] {
            if v > MAX_EPISODES {
                return Err(format!("{key} must be at most {MAX_EPISODES}, got {v}"));
            }
        }
        // In f32 a step of r·(p − a) under half an ulp of `a` is lost: below 1e-6 the
        // average would hardly leave the initial actor.
        let avg = self.actor_average;
        if !(avg == 0.0 || (1e-6..=1.0).contains(&avg)) {
            return Err(format!(
                "train.actor_average must be 0 (off) or in [1e-6, 1], got {}",
                crate::sim::config::num(avg)
            ));
        }
        if !(0.0..=1.0).contains(&self.demos) {
            return Err(format!(
                "train.demos is a share of the training episodes: between 0 and 1, got {}",
                crate::sim::config::num(self.demos)
            ));
        }
        if self.select_seed > i64::MAX as u64 {
            return Err(format!(
                "train.select_seed must be at most {}, got {}",
                i64::MAX,
                self.select_seed
            ));
        }
        if self.stages.len() > 100 {
            return Err(format!(
                "train.stages: at most 100 stages, got {}",
                self.stages.len()
            ));
        }
        if let Some(s) = self.stages.iter().find(|s| s.episodes == 0) {
            // It would train nothing, and most likely is a value left out.
            return Err(format!(
                "train.stages: 0 episodes on {}, at least 1 a stage",
                s.map
            ));
        }
        if let Some(s) = self.stages.iter().find(|s| s.episodes > MAX_EPISODES) {
            return Err(format!(
                "train.stages: {} episodes on {}, at most {MAX_EPISODES} a stage",
                s.episodes, s.map
            ));
        }
        if self.select_every > 0 && self.select_episodes == 0 {
            return Err("train.select_episodes must be at least 1 when select_every > 0".into());
        }
        if self.select_episodes > 1_000_000 {
            return Err(format!(
                "train.select_episodes must be at most 1000000, got {}",
                self.select_episodes
            ));
        }
        self.net.validate()?;
        self.ddpg.validate()?;
        if self.ddpg.demo_bc > 0.0 && self.demos == 0.0 {
            return Err(format!(
                "train.ddpg.demo_bc = {} clones demonstrations, and train.demos = 0 makes none: \
                 set train.demos too",
                self.ddpg.demo_bc
            ));
        }
        if self.shadow_actors > MAX_SHADOW_ACTORS {
            return Err(format!(
                "train.shadow_actors must be at most {MAX_SHADOW_ACTORS}, got {}",
                self.shadow_actors
            ));
        }
        if self.shadow_actors > 0 {
            // Each of these changes what the actor is trained towards or how; the shadows
            // follow the critic's gradient alone, in f32.
            let clash = [
                (
                    self.precision == Precision::Bf16,
                    "train.precision = \"bf16\"",
                ),
                (self.ddpg.demo_bc > 0.0, "train.ddpg.demo_bc > 0"),
            ];
            if let Some((_, what)) = clash.iter().find(|(on, _)| *on) {
                return Err(format!(
                    "train.shadow_actors = {} is not made to work with {what}",
                    self.shadow_actors
                ));
            }
        }
        self.td3.validate()?;
        self.noise.validate()?;
        if self.stage_plan().iter().map(|s| s.episodes).sum::<u64>() == 0 {
            return Err("train: the schedule has no episodes".into());
        }
        Ok(())
    }
}
