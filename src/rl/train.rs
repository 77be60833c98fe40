//! The training loop, read top to bottom in one function (`Trainer::step`): act with noise,
//! step, store (terminated ≠ truncated), sample, update, log. Schedules, the periodic
//! selection evaluation and checkpoints live around it.
//!
//! Every random draw comes from a stream keyed by the episode index (see `seed`), so a run
//! checkpointed between episodes and resumed is the same run, byte for byte.

pub use super::config::{Schedule, StageConfig, TrainConfig};
use super::ddpg::{Algo, Ddpg, UpdateStats};
use super::noise::Noise;
use super::nstep::NStep;
use super::replay::{Batch, Replay};
use super::shadow::Shadow;
use crate::config::Config;
use crate::controller::Controller;
use crate::eval::{self, MapReport};
use crate::map::Map;
use crate::mapgen::{Kind, MapSource};
use crate::memory::ScanMemory;
use crate::planner::Planner;
use crate::policy::{EvalSummary, FORMAT_VERSION, Policy, PolicyController, PolicyMeta};
use crate::seed::{self, Stream};
use crate::sim::range_inputs::RangeScale;
use crate::sim::{Drawer, Env, Event, SimConfig};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// One finished training episode, as the CSV log and the UI see it.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeSummary {
    pub episode: u64,
    pub stage: usize,
    pub map: String,
    pub steps: u32,
    pub ret: f64,
    pub event: Event,
    /// Means over the episode's updates (`None` before updates start).
    pub critic_loss: Option<f64>,
    pub mean_q: Option<f64>,
    pub max_q: Option<f64>,
    pub sigma: f64,
    /// Share of the episode's steps whose noiseless action μ(s) was within 0.01 of ±1: a
    /// DDPG actor stuck at tanh's flat ends spins in circles (the paper's failed runs).
    pub saturated: f64,
    /// The planner drove the episode (`train.demos`); its log row reads noise 0.
    pub demo: bool,
}

pub const CSV_HEADER: &str =
    "episode,stage,map,steps,return,outcome,critic_loss,mean_q,max_q,noise,saturated";

/// The endings a logged episode can have.
pub const LOGGED_ENDINGS: [Event; 3] = [Event::Reach, Event::Collision, Event::Timeout];

/// The training log's word for how an episode ended (its `outcome` field).
pub fn outcome_word(event: Event) -> &'static str {
    match event {
        Event::Reach => "reach",
        Event::Collision => "collision",
        Event::Timeout => "timeout",
        Event::None => "none",
    }
}

/// The ending an `outcome` field names, back from [`outcome_word`]; `None` for anything that
/// is not one of the three endings a logged episode can have.
pub fn outcome_event(word: &str) -> Option<Event> {
    LOGGED_ENDINGS
        .into_iter()
        .find(|e| outcome_word(*e) == word)
}

impl EpisodeSummary {
    pub fn csv_row(&self) -> String {
        let o = |x: Option<f64>| x.map_or(String::new(), |v| v.to_string());
        let outcome = outcome_word(self.event);
        format!(
            "{},{},{},{},{},{},{},{},{},{},{}",
            self.episode,
            self.stage,
            crate::csv::field(&self.map),
            self.steps,
            self.ret,
            outcome,
            o(self.critic_loss),
            o(self.mean_q),
            o(self.max_q),
            self.sigma,
            self.saturated
        )
    }
}

/// One map or generator of a stage.
struct Part {
    /// A generator (`gen:KIND`): `map` is its `loaded`-th map, replaced every
    /// `train.gen_every` of the part's episodes.
    generator: Option<(Kind, u64)>,
    map: Map,
    drawer: Drawer,
    env: Env,
}

impl Part {
    fn of_map(map: Map, sim: &SimConfig) -> anyhow::Result<Part> {
        Ok(Part {
            generator: None,
            drawer: Drawer::new(&map, sim)?,
            env: Env::new(&map, sim),
            map,
        })
    }

    /// Generator `kind`'s map `j` in stage `index` of a run seeded `seed`.
    fn generated(
        kind: Kind,
        j: u64,
        index: usize,
        seed: u64,
        sim: &SimConfig,
    ) -> anyhow::Result<Part> {
        let map_seed = MapSource::train_map_seed(kind, seed, index, j);
        let map = crate::mapgen::generate(kind, map_seed, sim).map_err(anyhow::Error::msg)?;
        Ok(Part {
            generator: Some((kind, j)),
            ..Part::of_map(map, sim)?
        })
    }

    /// The map's or the generator's name (`MapSource::name`): what the part is on.
    fn source(&self) -> String {
        match self.generator {
            Some((kind, _)) => MapSource::Generated(kind).name(),
            None => self.map.name.clone(),
        }
    }
}

/// A run of episodes on one map or generator, or on several taking turns (a stage's map
/// `env2+gen:mixed`: Env-2, a generated map, Env-2, ...).
struct Stage {
    parts: Vec<Part>,
    /// The part of the episode under way (or of the last one).
    at: usize,
    /// Global index of the stage's first episode, and its length.
    first: u64,
    episodes: u64,
}

impl Stage {
    fn of_map(map: Map, sim: &SimConfig, first: u64, episodes: u64) -> anyhow::Result<Stage> {
        Ok(Stage {
            parts: vec![Part::of_map(map, sim)?],
            at: 0,
            first,
            episodes,
        })
    }

    fn part(&self) -> &Part {
        &self.parts[self.at]
    }
}

/// The episode under way.
struct Current {
    stage: usize,
    noise_rng: ChaCha8Rng,
    replay_rng: ChaCha8Rng,
    sigma: f64,
    /// Prioritised replay's importance-weight exponent this episode.
    beta: f64,
    ret: f64,
    updates: u64,
    loss: f64,
    q: f64,
    q_max: f64,
    saturated: u32,
    /// The planner drives this episode (`train.demos`).
    demo: bool,
}

/// Moves the average `avg` the fraction `rate` of the way to the weights `p`. In this form
/// a rate of 1 gives `p` exactly.
fn track_average(avg: &mut [f32], p: &[f32], rate: f32) {
    for (a, &p) in avg.iter_mut().zip(p) {
        *a = p * rate + *a * (1.0 - rate);
    }
}

/// The best noiseless actor found by the selection evaluation.
#[derive(Debug, Clone)]
pub struct Best {
    pub params: Vec<f32>,
    /// The run's counters when this actor was taken: its policy file reports these, not
    /// the counters at the end of the run.
    pub episode: u64,
    pub steps: u64,
    pub updates: u64,
    pub wall_time_s: f64,
    pub report: MapReport,
}

/// One selection evaluation: the set's report (its parts merged when `train.select_map` has
/// several), each part's own, and whether the actor became the best so far; with
/// `train.shadow_actors`, the ensemble's the same way.
#[derive(Debug, Clone)]
pub struct Selection {
    pub report: MapReport,
    pub parts: Vec<MapReport>,
    pub better: bool,
    pub ensemble: Option<Scored>,
}

/// A controller's score on the selection set.
#[derive(Debug, Clone)]
pub struct Scored {
    pub report: MapReport,
    pub parts: Vec<MapReport>,
    pub better: bool,
}

pub struct Trainer {
    pub cfg: Config,
    pub seed: u64,
    stages: Vec<Stage>,
    pub agent: Ddpg,
    pub replay: Replay,
    /// Between the environment and `replay`: n-step returns (`train.ddpg.n_step`).
    window: NStep,
    /// The episode's observations with the earlier scans the networks read.
    memory: ScanMemory,
    noise: Noise,
    /// The demonstrator of `train.demos` (> 0).
    planner: Option<Planner>,
    batch: Batch,
    /// The scale the auxiliary head's clearance is read on (`train.ddpg.aux_clearance` > 0).
    clearance: Option<RangeScale>,
    /// Episodes finished, environment steps and updates taken.
    pub episode: u64,
    pub total_steps: u64,
    pub updates: u64,
    cur: Option<Current>,
    pub best: Option<Best>,
    /// With `train.shadow_actors`: the best ensemble the selection found, its members' weights
    /// one after the other (the actor first, then the shadows in order).
    pub best_ensemble: Option<Best>,
    /// The average of the actor's weights (`train.actor_average` > 0), the actor the run
    /// evaluates and writes in place of the online one.
    pub actor_avg: Option<Vec<f32>>,
    pub last_selection: Option<MapReport>,
    /// Wall seconds spent before this process (from a checkpoint).
    pub prior_seconds: f64,
    /// The branch points of this run (`train --fork`), oldest first.
    pub forks: Vec<super::fork::Fork>,
    pool: Option<rayon::ThreadPool>,
    /// The selection set's parts (`train.select_map` split at `+`).
    select_maps: Vec<MapSource>,
    /// A stage chosen by hand (the interactive session's map keys), replacing the schedule's
    /// map for the episodes that follow. Its index in `stages`.
    map_override: Option<usize>,
}

impl Trainer {
    pub fn new(cfg: Config, seed: u64) -> anyhow::Result<Trainer> {
        cfg.validate().map_err(anyhow::Error::msg)?;
        let mut stages = Vec::new();
        let mut first = 0;
        for (i, s) in cfg.train.stage_plan().iter().enumerate() {
            let key = if cfg.train.stages.is_empty() {
                "the schedule's map".to_string()
            } else {
                format!("train.stages[{i}].map")
            };
            let parts = MapSource::resolve_set(&s.map, &key)?
                .into_iter()
                .map(|source| match source {
                    MapSource::Fixed(map) => Part::of_map(map, &cfg.sim),
                    MapSource::Generated(kind) => Part::generated(kind, 0, i, seed, &cfg.sim),
                })
                .collect::<anyhow::Result<_>>()?;
            stages.push(Stage {
                parts,
                at: 0,
                first,
                episodes: s.episodes,
            });
            first += s.episodes;
        }
        let t = &cfg.train;
        let mut init = seed::rng(seed, Stream::Init, 0, 0);
        let mut agent = Ddpg::new(t.actor, cfg.sim.beams, &t.net, &t.ddpg, &mut init);
        if t.algo == Algo::Td3 {
            agent = agent.with_td3(&t.td3, t.net.output_init as f32, &mut init);
        }
        agent
            .set_precision(t.precision)
            .map_err(anyhow::Error::msg)?;
        agent.shadows = (0..t.shadow_actors)
            .map(|i| Shadow::new(&agent.actor, &agent.critic, t, seed, i))
            .collect();
        let obs_len = cfg.input_len();
        let pool = if t.parallel_update {
            Some(rayon::ThreadPoolBuilder::new().num_threads(2).build()?)
        } else {
            None
        };
        // The average starts at the initial actor.
        let actor_avg = (t.actor_average > 0.0).then(|| agent.actor_p.clone());
        Ok(Trainer {
            actor_avg,
            replay: Replay::new(t.ddpg.replay_capacity, obs_len)
                .with_priorities(t.ddpg.priority_alpha)
                .with_demos(t.demos > 0.0),
            window: NStep::new(t.ddpg.n_step, t.ddpg.gamma, obs_len),
            batch: Batch::new(t.ddpg.batch, obs_len),
            clearance: (t.ddpg.aux_clearance > 0.0).then(|| RangeScale::of(&cfg.sim)),
            memory: ScanMemory::new(cfg.sim.beams, t.net.past_scans, t.net.past_stride),
            noise: Noise::default(),
            planner: (t.demos > 0.0).then(|| Planner::new(&cfg.sim)),
            agent,
            stages,
            seed,
            episode: 0,
            total_steps: 0,
            updates: 0,
            cur: None,
            best: None,
            best_ensemble: None,
            last_selection: None,
            prior_seconds: 0.0,
            forks: Vec::new(),
            pool,
            select_maps: MapSource::resolve_set(&t.select_map, "train.select_map")?,
            map_override: None,
            cfg,
        })
    }

    pub fn total_episodes(&self) -> u64 {
        self.stages[..self.n_stages()]
            .iter()
            .map(|s| s.episodes)
            .sum()
    }

    /// Stages of the schedule (a map chosen by hand is not counted).
    pub fn n_stages(&self) -> usize {
        self.stages.len() - usize::from(self.map_override.is_some())
    }

    /// Trains on `map` from the next episode on, whatever the schedule says (the session's
    /// map keys). Not part of a headless run: it changes what the run learns from. The
    /// episode under way ends as `abandon_episode` ends one.
    pub fn set_map(&mut self, map: Map) -> anyhow::Result<()> {
        let stage = Stage::of_map(map, &self.cfg.sim, 0, 0)?;
        match self.map_override {
            Some(i) => self.stages[i] = stage,
            None => {
                self.stages.push(stage);
                self.map_override = Some(self.stages.len() - 1);
            }
        }
        self.cur = None;
        Ok(())
    }

    pub fn finished(&self) -> bool {
        self.episode >= self.total_episodes()
    }

    /// The stage of global episode `e` (the last one past the end).
    fn stage_of(&self, e: u64) -> usize {
        if let Some(i) = self.map_override {
            return i;
        }
        self.stages
            .iter()
            .position(|s| e < s.first + s.episodes)
            .unwrap_or(self.stages.len() - 1)
    }

    /// What stage `stage` trains on: its map's or generator's name, or its parts' joined by
    /// `+` (`Env-2+gen:mixed`).
    pub fn stage_name(&self, stage: usize) -> String {
        let names: Vec<String> = self.stages[stage].parts.iter().map(Part::source).collect();
        names.join("+")
    }

    /// The map of stage `stage`'s episode under way (or its last one; its first before it
    /// began).
    pub fn stage_map(&self, stage: usize) -> &Map {
        &self.stages[stage].part().map
    }

    /// The stage the next (or current) step belongs to.
    pub fn current_stage(&self) -> usize {
        self.cur
            .as_ref()
            .map_or_else(|| self.stage_of(self.episode), |c| c.stage)
    }

    /// The environment of the current stage, for display.
    pub fn env(&self) -> &Env {
        &self.stages[self.current_stage()].part().env
    }

    pub fn in_episode(&self) -> bool {
        self.cur.is_some()
    }

    /// The planner drives the episode under way (`train.demos`).
    pub fn demonstrating(&self) -> bool {
        self.cur.as_ref().is_some_and(|c| c.demo)
    }

    /// Abandons the episode under way (the session's "next episode"): the next step starts a
    /// fresh one. What it stored in the replay memory stays; with `n_step` > 1 the steps
    /// still pending in the window (at most n − 1) are dropped when the next one begins, as at
    /// a truncation.
    pub fn abandon_episode(&mut self) {
        if self.cur.take().is_some() {
            self.episode += 1;
        }
    }

    /// The return so far and the exploration noise's σ of the episode under way; between
    /// episodes (after a map switch, say), nothing yet and the σ the next one will take.
    pub fn episode_progress(&self) -> (f64, f64) {
        match &self.cur {
            Some(c) => (c.ret, c.sigma),
            None => (
                0.0,
                self.cfg
                    .train
                    .noise
                    .sigma(self.episode, self.total_episodes()),
            ),
        }
    }

    fn begin_episode(&mut self) -> anyhow::Result<()> {
        let e = self.episode;
        let stage = self.stage_of(e);
        let total = self.total_episodes();
        let s = &mut self.stages[stage];
        // The parts take turns; each counts its own episodes for its generator's maps.
        let k = e.saturating_sub(s.first);
        let n = s.parts.len() as u64;
        s.at = (k % n) as usize;
        let p = &mut s.parts[s.at];
        if let Some((kind, loaded)) = p.generator {
            let j = k / n / self.cfg.train.gen_every;
            if j != loaded {
                *p = Part::generated(kind, j, stage, self.seed, &self.cfg.sim)?;
            }
        }
        // A part's episodes are its own count from the stage's first episode: its targets
        // move every `target_redraw_every` of them, and a map that had a stage of its own
        // before (Env-2 in rehearse) does not replay that stage's episodes. A stage of one
        // map counts from 0, as it always did.
        let draw = if n == 1 { k } else { s.first + k / n };
        let spec = p.drawer.train_episode(self.seed, draw)?;
        self.memory.start(p.env.reset(&spec));
        self.noise.reset();
        // Set each episode from the config, never carried: a resumed run (whose checkpoint
        // keeps no rate) and an unbroken one take the same rate from here on. Off, it is
        // `actor_lr`, the f32 the optimiser was built with.
        self.agent.actor_adam.lr = self.cfg.train.ddpg.actor_lr_at(e, total) as f32;
        for s in &mut self.agent.shadows {
            s.adam.lr = self.agent.actor_adam.lr;
        }
        // A demonstration: the coin from a stream of its own, then the plan; an episode the
        // planner solves no plan for is the actor's.
        let demo = match &mut self.planner {
            Some(planner)
                if seed::rng(self.seed, Stream::TrainDemo, 0, e).random::<f64>()
                    < self.cfg.train.demos =>
            {
                planner.search_only(&p.env)
            }
            _ => false,
        };
        // The one place the window is emptied: every way an episode ends without its last
        // step (abandoned, a map switch, a restore) sets `cur` to None and so comes here
        // before the next push.
        self.window.clear();
        self.cur = Some(Current {
            stage,
            noise_rng: seed::rng(self.seed, Stream::Noise, 0, e),
            replay_rng: seed::rng(self.seed, Stream::Replay, 0, e),
            sigma: if demo {
                0.0
            } else {
                self.cfg.train.noise.sigma(e, total)
            },
            beta: self.cfg.train.ddpg.priority_beta_at(e, total),
            ret: 0.0,
            updates: 0,
            loss: 0.0,
            q: 0.0,
            q_max: f64::NEG_INFINITY,
            saturated: 0,
            demo,
        });
        Ok(())
    }

    /// One environment step and (once the memory holds `warmup` transitions) `updates_per_step`
    /// updates.
    /// Returns the episode's summary when this step ended it.
    pub fn step(&mut self) -> anyhow::Result<Option<EpisodeSummary>> {
        if self.cur.is_none() {
            self.begin_episode()?;
        }
        let cur = self.cur.as_mut().expect("episode under way");
        let s = &mut self.stages[cur.stage];
        let env = &mut s.parts[s.at].env;

        // Act: μ(s) plus exploration noise, clipped to the action range; in a demonstration
        // the plan's next action.
        let a = match &mut self.planner {
            Some(p) if cur.demo => p.act(self.memory.input()),
            _ => {
                let mu = f64::from(self.agent.act(self.memory.input()));
                cur.saturated += u32::from(mu.abs() > 0.99);
                let noise = self
                    .noise
                    .sample(&self.cfg.train.noise, cur.sigma, &mut cur.noise_rng);
                (mu + noise).clamp(-1.0, 1.0)
            }
        };

        // Step and store. Only reach and collision terminate; the step limit truncates, and
        // the update bootstraps through it.
        let step = env.step(a);
        self.memory.push(env.observation());
        self.window.push(
            &mut self.replay,
            self.memory.previous(),
            a as f32,
            step.reward,
            self.memory.input(),
            step.terminated,
            step.done(),
            cur.demo,
        );
        cur.ret += step.reward;
        self.total_steps += 1;

        // Learn: `updates_per_step` updates (the paper's one) per environment step, each on
        // its own sample.
        let updates = if self.replay.len >= self.cfg.train.ddpg.warmup {
            self.cfg.train.ddpg.updates_per_step
        } else {
            0
        };
        for _ in 0..updates {
            self.replay
                .sample(&mut cur.replay_rng, cur.beta, &mut self.batch);
            if self.agent.twin.is_some() {
                // TD3's target smoothing, from the same per-episode stream as the sample.
                let td3 = &self.cfg.train.td3;
                for e in self.batch.smooth.iter_mut() {
                    let z = td3.target_noise * super::noise::standard_normal(&mut cur.replay_rng);
                    *e = z.clamp(-td3.noise_clip, td3.noise_clip) as f32;
                }
            }
            if let Some(scale) = &self.clearance {
                // The scan the transition leads to opens its observation (`ScanMemory`).
                let (len, beams) = (self.batch.next.len() / self.batch.n, self.cfg.sim.beams);
                for (i, c) in self.batch.aux.iter_mut().enumerate() {
                    *c = scale.min_log_gap(&self.batch.next[i * len..i * len + beams]);
                }
            }
            let UpdateStats {
                critic_loss,
                mean_q,
                max_q,
                aux_loss,
            } = match &self.pool {
                Some(pool) => {
                    let (agent, batch) = (&mut self.agent, &self.batch);
                    pool.install(|| agent.update(batch, true))
                }
                None => self.agent.update(&self.batch, false),
            };
            if !(critic_loss.is_finite() && mean_q.is_finite() && aux_loss.is_finite()) {
                // Diverged: stop before a poisoned network reaches a checkpoint or a policy
                // file (the last checkpoint on disk stays as it was).
                anyhow::bail!(
                    "training diverged at episode {}, update {}: critic loss {critic_loss}, mean Q {mean_q}; \
                     the last checkpoint is kept (try smaller learning rates or rewards)",
                    self.episode,
                    self.updates + 1
                );
            }
            self.replay
                .reprioritise(&self.batch.idx, self.agent.td_errors());
            if let Some(avg) = &mut self.actor_avg {
                // In this form a rate of 1 gives the online actor exactly.
                let rate = self.cfg.train.actor_average as f32;
                track_average(avg, &self.agent.actor_p, rate);
                for s in &mut self.agent.shadows {
                    let avg = s.avg.as_mut().expect("averaged with the actor");
                    track_average(avg, &s.p, rate);
                }
            }
            self.updates += 1;
            cur.updates += 1;
            cur.loss += critic_loss;
            cur.q += mean_q;
            cur.q_max = cur.q_max.max(max_q);
        }

        if !step.done() {
            return Ok(None);
        }
        let cur = self.cur.take().expect("episode under way");
        let n = cur.updates as f64;
        let part = self.stages[cur.stage].part();
        let summary = EpisodeSummary {
            episode: self.episode,
            stage: cur.stage,
            map: part.map.name.clone(),
            steps: part.env.steps(),
            ret: cur.ret,
            event: step.event,
            critic_loss: (cur.updates > 0).then(|| cur.loss / n),
            mean_q: (cur.updates > 0).then(|| cur.q / n),
            max_q: (cur.updates > 0).then_some(cur.q_max),
            sigma: cur.sigma,
            saturated: f64::from(cur.saturated) / f64::from(part.env.steps().max(1)),
            demo: cur.demo,
        };
        self.episode += 1;
        Ok(Some(summary))
    }

    pub fn run_episode(&mut self) -> anyhow::Result<EpisodeSummary> {
        loop {
            if let Some(s) = self.step()? {
                return Ok(s);
            }
        }
    }

    /// The actor's weights the run evaluates and writes: the average with
    /// `train.actor_average`, else the online actor.
    pub fn actor_params(&self) -> &[f32] {
        self.actor_avg.as_deref().unwrap_or(&self.agent.actor_p)
    }

    /// The noiseless current actor as a controller.
    pub fn controller(&self) -> PolicyController {
        PolicyController::new(
            "training".into(),
            self.agent.actor.clone(),
            self.actor_params().to_vec(),
        )
    }

    /// The actor `params` as a policy file. With `best`, the metadata (counters, wall time,
    /// evaluation) are those recorded when the best actor was taken.
    pub fn to_policy(&self, params: Vec<f32>, seconds: f64, best: bool) -> Policy {
        self.policy_of(
            params,
            seconds,
            best.then_some(self.best.as_ref()).flatten(),
        )
    }

    /// The ensemble's members as policy files: the best ensemble's (its counters and wall
    /// time; no evaluation, which scored the ensemble and not the member), or before any
    /// selection the actor and the shadows as they are. None without shadows.
    pub fn ensemble_policies(&self, seconds: f64) -> Vec<Policy> {
        if self.agent.shadows.is_empty() {
            return Vec::new();
        }
        match &self.best_ensemble {
            Some(b) => b
                .params
                .chunks_exact(self.agent.actor.n_params)
                .map(|p| {
                    let mut member = self.policy_of(p.to_vec(), seconds, Some(b));
                    member.meta.evaluation = None;
                    member
                })
                .collect(),
            None => self
                .ensemble_params()
                .chunks_exact(self.agent.actor.n_params)
                .map(|p| self.to_policy(p.to_vec(), seconds, false))
                .collect(),
        }
    }

    /// The actor's and the shadows' weights, one after the other.
    pub fn ensemble_params(&self) -> Vec<f32> {
        let mut all = self.actor_params().to_vec();
        for s in &self.agent.shadows {
            all.extend_from_slice(s.params());
        }
        all
    }

    fn policy_of(&self, params: Vec<f32>, seconds: f64, best: Option<&Best>) -> Policy {
        let t = self;
        let (episodes_trained, steps_trained, updates, wall_time_s) = best
            .map_or((t.episode, t.total_steps, t.updates, seconds), |b| {
                (b.episode, b.steps, b.updates, b.wall_time_s)
            });
        let evaluation = best.map(|b| EvalSummary {
            map: b.report.map.clone(),
            episodes: b.report.episodes,
            seed: b.report.seed,
            success: b.report.success,
            collision: b.report.collision,
            timeout: b.report.timeout,
            at_episode: b.episode,
        });
        Policy {
            meta: PolicyMeta {
                format_version: FORMAT_VERSION,
                network: t.cfg.train.actor,
                beams: t.cfg.sim.beams,
                obs_layout_version: self.cfg.sim.observation.layout_version(),
                action_scale_deg: t.cfg.sim.max_turn_deg,
                sizes: t.cfg.train.net.clone(),
                seed: t.seed,
                episodes_trained,
                steps_trained,
                updates,
                wall_time_s,
                evaluation,
                forks: t.forks.clone(),
                config: t.cfg.clone(),
            },
            net: t.agent.actor.clone(),
            params,
        }
    }

    /// Whether the episode just finished calls for a selection evaluation.
    pub fn selection_due(&self) -> bool {
        let every = self.cfg.train.select_every;
        every > 0 && self.episode > 0 && (self.episode.is_multiple_of(every) || self.finished())
    }

    /// Evaluates the noiseless actor on the selection set; keeps it when it is the best so
    /// far. `seconds` is the run's wall time so far, recorded with a new best.
    pub fn select(&mut self, seconds: f64) -> anyhow::Result<Selection> {
        let (report, parts) = self.score(&self.controller())?;
        let better = self
            .best
            .as_ref()
            .is_none_or(|b| report.success > b.report.success);
        if better {
            self.best = Some(self.record(self.actor_params().to_vec(), seconds, &report));
        }
        self.last_selection = Some(report.clone());
        let mut ensemble = None;
        if !self.agent.shadows.is_empty() {
            let all = self.ensemble_params();
            let members = all
                .chunks_exact(self.agent.actor.n_params)
                .enumerate()
                .map(|(i, p)| {
                    let name = format!("member {}", i + 1);
                    let c = PolicyController::new(name, self.agent.actor.clone(), p.to_vec());
                    Box::new(c) as Box<dyn Controller>
                })
                .collect();
            let (report, parts) = self.score(&crate::controller::Ensemble::new(members))?;
            let better = self
                .best_ensemble
                .as_ref()
                .is_none_or(|b| report.success > b.report.success);
            if better {
                self.best_ensemble = Some(self.record(all, seconds, &report));
            }
            ensemble = Some(Scored {
                report,
                parts,
                better,
            });
        }
        Ok(Selection {
            report,
            parts,
            better,
            ensemble,
        })
    }

    /// `ctrl` on the selection set: the set's report (its parts merged when there are
    /// several) and each part's.
    fn score(&self, ctrl: &dyn Controller) -> anyhow::Result<(MapReport, Vec<MapReport>)> {
        let t = &self.cfg.train;
        let mut parts = Vec::with_capacity(self.select_maps.len());
        for src in &self.select_maps {
            parts.push(eval::evaluate_source(
                src,
                &self.cfg.sim,
                ctrl,
                t.select_episodes,
                t.select_seed,
                None,
                &|_| {},
            )?);
        }
        let report = match &parts[..] {
            [one] => one.clone(),
            _ => MapReport::merged(&t.select_map, &parts),
        };
        Ok((report, parts))
    }

    /// `params` taken now, scored `report`.
    fn record(&self, params: Vec<f32>, seconds: f64, report: &MapReport) -> Best {
        Best {
            params,
            episode: self.episode,
            steps: self.total_steps,
            updates: self.updates,
            wall_time_s: seconds,
            report: report.clone(),
        }
    }

    /// Whether the episode just finished ended a stage of the schedule before the last
    /// (the run's end has its checkpoint anyway). Never off the schedule: a run whose map
    /// was chosen by hand is not its config's run.
    pub fn stage_end(&self) -> bool {
        self.map_override.is_none()
            && !self.finished()
            && self
                .stages
                .iter()
                .any(|s| s.first + s.episodes == self.episode)
    }

    pub fn checkpoint_due(&self) -> bool {
        let every = self.cfg.train.checkpoint_every;
        every > 0 && self.episode > 0 && self.episode.is_multiple_of(every)
    }

    /// Switches the two-thread update on or off (results are the same either way).
    pub fn set_parallel(&mut self, on: bool) -> anyhow::Result<()> {
        self.cfg.train.parallel_update = on;
        self.pool = if on {
            Some(rayon::ThreadPoolBuilder::new().num_threads(2).build()?)
        } else {
            None
        };
        Ok(())
    }

    /// Internal pieces the checkpoint module reads and restores.
    pub(crate) fn restore_counters(&mut self, episode: u64, total_steps: u64, updates: u64) {
        self.episode = episode;
        self.total_steps = total_steps;
        self.updates = updates;
        self.cur = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_logged_ending_reads_back_as_itself_and_nothing_else_reads() {
        for e in LOGGED_ENDINGS {
            assert_eq!(outcome_event(outcome_word(e)), Some(e));
        }
        // An episode is logged only once it ended: `none` in a log is damage, not an outcome.
        for w in ["none", "", "Reach", "reach "] {
            assert_eq!(outcome_event(w), None, "{w:?}");
        }
        // The eval report and traces name an ending through serde: the same words.
        for e in [Event::None, Event::Reach, Event::Collision, Event::Timeout] {
            let json = serde_json::to_string(&e).unwrap();
            assert_eq!(json, format!("\"{}\"", outcome_word(e)));
        }
    }

    #[test]
    fn the_auxiliary_target_is_the_clearance_of_the_scan_each_sample_leads_to() {
        let mut cfg = Config::default();
        cfg.train.episodes = 20;
        cfg.train.net.obstacle = vec![16, 8];
        cfg.train.net.goal = vec![16, 8];
        cfg.train.net.trunk = vec![16, 16];
        cfg.train.net.critic = vec![32, 16];
        cfg.train.ddpg.warmup = 40;
        cfg.train.ddpg.aux_clearance = 1.0;
        // Past scans after the observation: the target must read the current scan alone.
        cfg.train.net.past_scans = 2;
        let mut t = Trainer::new(cfg, 3).unwrap();
        // Each replay slot's expected target, from the simulator's own ranges (f64) after the
        // step that filled it, independently of the observation's layout.
        let mut want = vec![f32::NAN; t.replay.capacity];
        let mut checked = 0;
        while checked < 200 {
            t.step().unwrap();
            // The episode under way, or the one this step ended.
            let stage = match &t.cur {
                Some(cur) => cur.stage,
                None => t.stage_of(t.episode - 1),
            };
            let env = &t.stages[stage].part().env;
            let gap = env
                .ranges()
                .iter()
                .zip(env.lidar().body_edges())
                .map(|(&r, &e)| {
                    let c = (r - e).clamp(0.0, 150.0 - e);
                    ((c / 10.0).ln_1p() / ((150.0 - e) / 10.0).ln_1p()) as f32
                })
                .fold(1.0, f32::min);
            let slot = (t.replay.pos + t.replay.capacity - 1) % t.replay.capacity;
            want[slot] = gap;
            if t.updates > 0 {
                for (r, &slot) in t.batch.idx.iter().enumerate() {
                    let (got, w) = (t.batch.aux[r], want[slot]);
                    assert!((got - w).abs() < 1e-5, "slot {slot}: {got} against {w}");
                    checked += 1;
                }
            }
        }
        // Some samples were near a wall and some in the open: the check saw both ends.
        let seen: Vec<f32> = want.iter().copied().filter(|w| !w.is_nan()).collect();
        assert!(seen.iter().any(|&w| w < 0.3) && seen.iter().any(|&w| w > 0.6));
    }
}
