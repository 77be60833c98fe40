//! DDPG (§2.2, equations 1–5): the four networks, their optimisers and one update, read top
//! to bottom in the paper's order. The update runs as two phases of two independent halves;
//! with `parallel` the halves run side by side on two threads (task-level parallelism: a
//! batch-32 GEMM split across threads is slower, PERF-NOTES.md). Either way each half computes
//! exactly the same numbers, so results do not depend on the mode.

use super::replay::Batch;
use crate::nn::aligned::Aligned;
use crate::nn::bf16::{NetParams, Role, adam_layer_packed};
use crate::nn::is_one;
use crate::nn::{
    ActorCache, ActorKind, ActorNet, Adam, CriticCache, CriticNet, NetConfig, NetW16, Precision,
};
use crate::sim::config::is_zero;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DdpgConfig {
    pub gamma: f64,
    pub tau: f64,
    pub actor_lr: f64,
    pub critic_lr: f64,
    pub batch: usize,
    pub replay_capacity: usize,
    /// Transitions in memory before updates start (at least `batch`).
    pub warmup: usize,
    /// Steps summed into each stored transition's reward (`rl::nstep`), bootstrapped with
    /// γ^n. The paper's 1 is left out of written files, so its presets write what they
    /// always did.
    #[serde(skip_serializing_if = "is_one")]
    pub n_step: usize,
    /// Updates taken after each environment step (the replay ratio; the paper's 1). More
    /// updates learn more from each episode of a fixed budget at a proportional cost in time.
    /// Left out of written files at 1, like `n_step`.
    #[serde(skip_serializing_if = "is_one")]
    pub updates_per_step: usize,
    /// Not in the paper (its 0 is left out of written files): a cost `c · mean u²` on the
    /// actor's tanh pre-activation `u`, added to the actor's loss (SAC's reference
    /// implementation regularises its pre-tanh mean with 1e-3). Its job is the saturation
    /// trap: an actor whose output rounds to ±1 gets no gradient from the critic at all (f32
    /// tanh' is 0 past |u| ≈ 9), and stays there; the cost still pulls it back.
    #[serde(skip_serializing_if = "is_zero")]
    pub pre_tanh_cost: f64,
    /// Not in the paper (0, left out of written files): the |u| up to which that cost is 0,
    /// so that it acts only where the actor saturates (`max(|u| − free, 0)²`), not on the
    /// hard turns short of it (the cost on every u measured as costing them, README).
    #[serde(skip_serializing_if = "is_zero")]
    pub pre_tanh_free: f64,
    /// Not in the paper (its 0, uniform sampling, is left out of written files): prioritised
    /// replay's exponent α (Schaul et al., 2016, proportional: slot i drawn with probability
    /// ∝ (|δ_i| + ε)^α; their 0.6), `rl::priority`.
    #[serde(skip_serializing_if = "is_zero")]
    pub priority_alpha: f64,
    /// The importance weights' exponent β at the run's first episode, rising linearly to 1 at
    /// its last (Schaul et al.'s 0.4, left out of written files).
    #[serde(skip_serializing_if = "is_default_priority_beta")]
    pub priority_beta: f64,
    /// Not in the paper (its 0, no auxiliary head, is left out of written files): the weight
    /// w of an auxiliary target for the critic. With w > 0 the critic has a second output,
    /// A(s, a), trained beside Q on the clearance of the state the transition leads to (the
    /// batch's `aux`, filled by the trainer: the nearest gap on the laser's log scale,
    /// `RangeScale::min_log_gap`; with n-step returns the state n steps on, which later
    /// actions decide too), the critic's loss becoming mean (Q − y)² + w · mean
    /// (A − c)². Q, the target and the actor's gradient read Q alone: the head only asks
    /// the critic's last layers to hold how an action changes the distance to the nearest
    /// obstacle, which is what the late collisions misjudge (README).
    #[serde(skip_serializing_if = "is_zero")]
    pub aux_clearance: f64,
    /// Not in the paper (its 0 is left out of written files): the weight λ of a behaviour
    /// cloning term on the demonstrations' samples (`train.demos`), filtered by the critic
    /// (Nair et al., 2018): the actor's loss becomes −mean Q(s, μ(s)) + λ · (1/N) Σ over the
    /// batch's demonstration samples whose Q(s, a) > Q(s, μ(s)) of (μ(s) − a)². The critic
    /// only learns the value of the plan's actions where they are taken; the term carries
    /// the actor to them where the critic agrees they are better than its own.
    #[serde(skip_serializing_if = "is_zero")]
    pub demo_bc: f64,
    /// Not in the paper (its 0, a constant rate, is left out of written files): the actor's
    /// rate at the run's last episode, falling (or rising) linearly from `actor_lr` at its
    /// first, set at the start of each episode. Its job is the late actor's drift: actors a
    /// few hundred episodes apart late in the generated stage differ by more than the
    /// selection can tell apart (README, "What the selection compares").
    #[serde(skip_serializing_if = "is_zero")]
    pub actor_lr_final: f64,
}

/// The least `train.ddpg.actor_lr_final` but 0: Adam moves a weight by about the rate a
/// step, and below this that is under half an f32 ulp of a typical actor weight (~0.05), so
/// the actor would end the run frozen by rounding rather than by the schedule.
pub const MIN_ACTOR_LR_FINAL: f64 = 1e-9;

/// `train.ddpg.demo_bc` at most: past it the term would drown the critic's gradient.
pub const MAX_DEMO_BC: f64 = 100.0;

/// `train.ddpg.priority_beta` unless set: Schaul et al.'s β₀.
pub const DEFAULT_PRIORITY_BETA: f64 = 0.4;

fn is_default_priority_beta(v: &f64) -> bool {
    *v == DEFAULT_PRIORITY_BETA
}

/// `train.ddpg.aux_clearance` at most: past it the head would drown Q's own loss.
pub const MAX_AUX_CLEARANCE: f64 = 100.0;
/// The least `train.ddpg.aux_clearance` but 0.
pub const MIN_AUX_CLEARANCE: f64 = 1e-6;

/// `train.ddpg.pre_tanh_free` at most: a saturated output reads as |u| = 8.3.
pub const MAX_PRE_TANH_FREE: f64 = 8.0;

/// `train.ddpg.n_step` at most: each pending step holds an observation.
pub const MAX_N_STEP: usize = 64;
/// `train.ddpg.updates_per_step` at most: past a few the critic overfits its memory, and a
/// typo such as 1000 would otherwise look like a hang.
pub const MAX_UPDATES_PER_STEP: usize = 16;

impl Default for DdpgConfig {
    fn default() -> Self {
        DdpgConfig {
            gamma: 0.9,
            tau: 0.01,
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            batch: 32,
            replay_capacity: 7000,
            warmup: 32,
            n_step: 1,
            updates_per_step: 1,
            pre_tanh_cost: 0.0,
            pre_tanh_free: 0.0,
            priority_alpha: 0.0,
            priority_beta: DEFAULT_PRIORITY_BETA,
            aux_clearance: 0.0,
            demo_bc: 0.0,
            actor_lr_final: 0.0,
        }
    }
}

/// How far `episode` (from 0) is through a run of `total`: 0 at the first, 1 at the last
/// (and past it), for the schedules that move linearly over a run.
fn run_fraction(episode: u64, total: u64) -> f64 {
    if total <= 1 {
        1.0
    } else {
        (episode as f64 / (total - 1) as f64).min(1.0)
    }
}

impl DdpgConfig {
    /// Prioritised replay's β for `episode` (from 0) of a run of `total`: β₀ at the first,
    /// rising linearly to 1 at the last (and 1 past it).
    pub fn priority_beta_at(&self, episode: u64, total: u64) -> f64 {
        self.priority_beta + (1.0 - self.priority_beta) * run_fraction(episode, total)
    }

    /// The actor's rate for `episode` (from 0) of a run of `total`: `actor_lr` at the first,
    /// moving linearly to `actor_lr_final` at the last; `actor_lr`
    /// throughout when that is 0 (off).
    pub fn actor_lr_at(&self, episode: u64, total: u64) -> f64 {
        if self.actor_lr_final == 0.0 {
            return self.actor_lr;
        }
        self.actor_lr + (self.actor_lr_final - self.actor_lr) * run_fraction(episode, total)
    }

    /// The critic's outputs per sample: Q, and the auxiliary head when it is trained.
    pub fn critic_outputs(&self) -> usize {
        if self.aux_clearance > 0.0 { 2 } else { 1 }
    }

    pub fn validate(&self) -> Result<(), String> {
        for (key, v) in [("gamma", self.gamma), ("tau", self.tau)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!(
                    "train.ddpg.{key} must be in [0, 1], got {}",
                    crate::sim::config::num(v)
                ));
            }
        }
        // An infinite rate passes `> 0` and turns every weight into NaN in one step.
        let rate = |v: f64| v.is_finite() && v > 0.0 && v <= 1.0;
        if !(rate(self.actor_lr) && rate(self.critic_lr)) {
            return Err(format!(
                "train.ddpg learning rates must be in (0, 1], got actor_lr {} and critic_lr {}",
                crate::sim::config::num(self.actor_lr),
                crate::sim::config::num(self.critic_lr)
            ));
        }
        let last = self.actor_lr_final;
        if !(last == 0.0 || (rate(last) && last >= MIN_ACTOR_LR_FINAL)) {
            return Err(format!(
                "train.ddpg.actor_lr_final must be 0 (off) or in [{MIN_ACTOR_LR_FINAL:e}, 1], got {}",
                crate::sim::config::num(last)
            ));
        }
        if !(1..=MAX_N_STEP).contains(&self.n_step) {
            return Err(format!(
                "train.ddpg.n_step must be between 1 and {MAX_N_STEP}, got {}",
                self.n_step
            ));
        }
        if !(self.pre_tanh_cost.is_finite() && (0.0..=1.0).contains(&self.pre_tanh_cost)) {
            return Err(format!(
                "train.ddpg.pre_tanh_cost must be in [0, 1], got {}",
                crate::sim::config::num(self.pre_tanh_cost)
            ));
        }
        if !(self.pre_tanh_free.is_finite()
            && (0.0..=MAX_PRE_TANH_FREE).contains(&self.pre_tanh_free))
        {
            return Err(format!(
                "train.ddpg.pre_tanh_free must be in [0, {MAX_PRE_TANH_FREE}], got {}",
                crate::sim::config::num(self.pre_tanh_free)
            ));
        }
        if self.pre_tanh_free > 0.0 && self.pre_tanh_cost == 0.0 {
            return Err(format!(
                "train.ddpg.pre_tanh_free ({}) shapes the pre-tanh cost, which is 0: set \
                 train.ddpg.pre_tanh_cost too",
                self.pre_tanh_free
            ));
        }
        for (key, v) in [
            ("priority_alpha", self.priority_alpha),
            ("priority_beta", self.priority_beta),
        ] {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err(format!(
                    "train.ddpg.{key} must be in [0, 1], got {}",
                    crate::sim::config::num(v)
                ));
            }
        }
        if self.priority_alpha == 0.0 && self.priority_beta != DEFAULT_PRIORITY_BETA {
            return Err(format!(
                "train.ddpg.priority_beta ({}) weighs prioritised replay, which is off: set \
                 train.ddpg.priority_alpha too",
                crate::sim::config::num(self.priority_beta)
            ));
        }
        // A weight below f32's range would add the head and never train it.
        let aux = self.aux_clearance;
        if !(aux.is_finite()
            && (aux == 0.0 || (MIN_AUX_CLEARANCE..=MAX_AUX_CLEARANCE).contains(&aux)))
        {
            return Err(format!(
                "train.ddpg.aux_clearance must be 0 or in [{MIN_AUX_CLEARANCE}, \
                 {MAX_AUX_CLEARANCE}], got {}",
                crate::sim::config::num(aux)
            ));
        }
        if !(self.demo_bc.is_finite() && (0.0..=MAX_DEMO_BC).contains(&self.demo_bc)) {
            return Err(format!(
                "train.ddpg.demo_bc must be in [0, {MAX_DEMO_BC}], got {}",
                crate::sim::config::num(self.demo_bc)
            ));
        }
        if !(1..=MAX_UPDATES_PER_STEP).contains(&self.updates_per_step) {
            return Err(format!(
                "train.ddpg.updates_per_step must be between 1 and {MAX_UPDATES_PER_STEP}, got {}",
                self.updates_per_step
            ));
        }
        if self.batch == 0 {
            return Err("train.ddpg.batch must be at least 1, got 0".into());
        }
        for (key, v) in [
            ("replay_capacity", self.replay_capacity),
            ("warmup", self.warmup),
        ] {
            if v < self.batch {
                return Err(format!(
                    "train.ddpg.{key} must be at least the batch ({}), got {v}",
                    self.batch
                ));
            }
        }
        Ok(())
    }
}

/// Which learner: the paper's DDPG, or TD3 (Fujimoto et al., 2018): twin critics with the
/// smaller of their targets, target-policy smoothing, and the actor and every target network
/// stepped only every `policy_delay`-th update.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algo {
    #[default]
    Ddpg,
    Td3,
}

impl Algo {
    pub fn is_ddpg(&self) -> bool {
        *self == Algo::Ddpg
    }
    pub fn name(self) -> &'static str {
        match self {
            Algo::Ddpg => "ddpg",
            Algo::Td3 => "td3",
        }
    }
}

/// TD3's own settings (`[train.td3]`), in action units (an action is in [−1, 1]); the
/// defaults are the TD3 paper's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Td3Config {
    /// σ of the Gaussian noise added to the target actor's action.
    pub target_noise: f64,
    /// That noise is clipped to ±this.
    pub noise_clip: f64,
    /// The actor and the targets step every this many updates.
    pub policy_delay: u64,
}

impl Default for Td3Config {
    fn default() -> Self {
        Td3Config {
            target_noise: 0.2,
            noise_clip: 0.5,
            policy_delay: 2,
        }
    }
}

impl Td3Config {
    pub fn is_default(&self) -> bool {
        *self == Td3Config::default()
    }

    pub fn validate(&self) -> Result<(), String> {
        for (key, v) in [
            ("target_noise", self.target_noise),
            ("noise_clip", self.noise_clip),
        ] {
            if !(v.is_finite() && (0.0..=2.0).contains(&v)) {
                return Err(format!(
                    "train.td3.{key} must be in [0, 2], got {}",
                    crate::sim::config::num(v)
                ));
            }
        }
        if !(1..=1000).contains(&self.policy_delay) {
            return Err(format!(
                "train.td3.policy_delay must be between 1 and 1000, got {}",
                self.policy_delay
            ));
        }
        Ok(())
    }
}

/// What one update measured.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateStats {
    pub critic_loss: f64,
    pub mean_q: f64,
    pub max_q: f64,
    /// mean (A − c)² of the auxiliary head (0 without it), unweighted.
    pub aux_loss: f64,
}

#[derive(Debug, Clone)]
struct Buffers {
    actor_c: ActorCache,
    actor_tc: ActorCache,
    actor_one: ActorCache,
    critic_one: CriticCache,
    critic_c: CriticCache,
    critic_ac: CriticCache,
    critic_tc: CriticCache,
    y: Vec<f32>,
    /// The critic's outputs for (s, a) and their gradients: batch × outputs, Q first.
    q: Vec<f32>,
    dq: Vec<f32>,
    da: Vec<f32>,
    /// −1/N for every sample's Q (0 for an auxiliary output): the actor's loss gradient
    /// w.r.t. the critic's outputs.
    ascend: Vec<f32>,
    a_next: Vec<f32>,
    a_pi: Vec<f32>,
    /// Q(s, μ(s)) per sample, for the behaviour cloning term's filter (`demo_bc` > 0).
    q_pi: Vec<f32>,
    /// TD3: the twin's caches for Q2(s, a) and Q2'(s', ·), and Q2(s, a) (batch × outputs).
    twin_c: CriticCache,
    twin_tc: CriticCache,
    q2: Vec<f32>,
    dq2: Vec<f32>,
    /// bf16 on two threads: the critic's layer gradients, each on its own lines
    /// (`CriticNet::strided_grad_len`; empty otherwise).
    critic_gs: Aligned<f32>,
}

/// The bf16 copies of the four networks' weights (bf16 mode only). The targets only run
/// forward, so they carry one layout.
#[derive(Debug, Clone)]
struct W16 {
    actor: NetW16,
    actor_t: NetW16,
    critic: NetW16,
    critic_t: NetW16,
    /// TD3's second critic and its target.
    twin: Option<(NetW16, NetW16)>,
}

/// TD3's second critic: the same shape as the first, its own initialisation, optimiser and
/// target.
#[derive(Debug, Clone)]
pub struct Twin {
    pub p: Vec<f32>,
    pub g: Vec<f32>,
    pub t: Vec<f32>,
    pub adam: Adam,
}

#[derive(Debug, Clone)]
pub struct Ddpg {
    pub cfg: DdpgConfig,
    pub actor: ActorNet,
    pub critic: CriticNet,
    pub actor_p: Vec<f32>,
    pub actor_g: Vec<f32>,
    pub actor_t: Vec<f32>,
    pub critic_p: Vec<f32>,
    pub critic_g: Vec<f32>,
    pub critic_t: Vec<f32>,
    pub actor_adam: Adam,
    pub critic_adam: Adam,
    /// Present exactly when the learner is TD3.
    pub twin: Option<Twin>,
    pub td3: Td3Config,
    /// `train.shadow_actors`: stepped with the actor, never acting (`rl::shadow`).
    pub shadows: Vec<super::shadow::Shadow>,
    buf: Buffers,
    /// Present exactly when the update runs in bf16.
    w16: Option<Box<W16>>,
}

fn join<A: Send, B: Send>(
    parallel: bool,
    a: impl FnOnce() -> A + Send,
    b: impl FnOnce() -> B + Send,
) -> (A, B) {
    if parallel {
        rayon::join(a, b)
    } else {
        (a(), b())
    }
}

impl Ddpg {
    pub fn new(
        kind: ActorKind,
        beams: usize,
        net: &NetConfig,
        cfg: &DdpgConfig,
        rng: &mut impl rand::Rng,
    ) -> Ddpg {
        let mut actor = ActorNet::new(kind, beams, net);
        if cfg.pre_tanh_cost > 0.0 {
            actor.trunk = actor
                .trunk
                .with_pre_tanh_cost(cfg.pre_tanh_cost as f32, cfg.pre_tanh_free as f32);
        }
        let critic = CriticNet::new(net.input_len(beams), net, cfg.critic_outputs());
        let mut actor_p = vec![0.0; actor.n_params];
        let mut critic_p = vec![0.0; critic.n_params];
        actor.init(&mut actor_p, rng, net.output_init as f32);
        critic.init(&mut critic_p, rng, net.output_init as f32);
        let n = cfg.batch;
        let k = critic.outputs;
        let buf = Buffers {
            actor_c: actor.cache(n),
            actor_tc: actor.cache(n),
            actor_one: actor.cache(1),
            critic_one: critic.cache(1),
            critic_c: critic.cache(n),
            critic_ac: critic.cache(n),
            critic_tc: critic.cache(n),
            y: vec![0.0; n],
            q: vec![0.0; n * k],
            dq: vec![0.0; n * k],
            da: vec![0.0; n],
            ascend: (0..n * k)
                .map(|j| if j % k == 0 { -1.0 / n as f32 } else { 0.0 })
                .collect(),
            a_next: vec![0.0; n],
            a_pi: vec![0.0; n],
            q_pi: vec![0.0; n],
            twin_c: critic.cache(0),
            twin_tc: critic.cache(0),
            q2: Vec::new(),
            dq2: Vec::new(),
            critic_gs: Aligned::zeroed(0),
        };
        Ddpg {
            cfg: cfg.clone(),
            actor_g: vec![0.0; actor.n_params],
            critic_g: vec![0.0; critic.n_params],
            actor_t: actor_p.clone(),
            critic_t: critic_p.clone(),
            actor_adam: Adam::new(actor.n_params, cfg.actor_lr as f32),
            critic_adam: Adam::new(critic.n_params, cfg.critic_lr as f32),
            actor,
            critic,
            actor_p,
            critic_p,
            twin: None,
            td3: Td3Config::default(),
            shadows: Vec::new(),
            buf,
            w16: None,
        }
    }

    /// Makes this learner TD3: a second critic, initialised from `rng` after everything
    /// `new` drew (so a DDPG run's draws are unchanged), with its own optimiser and target.
    pub fn with_td3(mut self, td3: &Td3Config, output_init: f32, rng: &mut impl rand::Rng) -> Ddpg {
        let c = &self.critic;
        let mut p = vec![0.0; c.n_params];
        c.init(&mut p, rng, output_init);
        let n = self.cfg.batch;
        self.twin = Some(Twin {
            g: vec![0.0; c.n_params],
            t: p.clone(),
            adam: Adam::new(c.n_params, self.cfg.critic_lr as f32),
            p,
        });
        self.td3 = td3.clone();
        let b = &mut self.buf;
        b.twin_c = c.cache(n);
        b.twin_tc = c.cache(n);
        b.q2 = vec![0.0; n * c.outputs];
        b.dq2 = vec![0.0; n * c.outputs];
        // A precision chosen before keeps applying to the twin.
        if self.w16.is_some() {
            self.w16 = None;
            self.set_precision(Precision::Bf16)
                .expect("bf16 was available a moment ago");
        }
        self
    }

    /// Whether the update about to be taken steps the actor and the targets (always for
    /// DDPG; every `policy_delay`-th for TD3).
    pub fn actor_steps_next(&self) -> bool {
        self.twin.is_none() || (self.critic_adam.t + 1).is_multiple_of(self.td3.policy_delay)
    }

    pub fn precision(&self) -> Precision {
        if self.w16.is_some() {
            Precision::Bf16
        } else {
            Precision::F32
        }
    }

    /// Switches the update's products to `precision`. `Bf16` is refused (with the reason)
    /// where the CPU or the kernel does not provide AMX-BF16, before any tile instruction.
    pub fn set_precision(&mut self, precision: Precision) -> Result<(), String> {
        if precision == self.precision() {
            return Ok(());
        }
        let bf16 = precision == Precision::Bf16;
        if bf16 {
            crate::nn::amx::support()
                .map_err(|e| format!("train.precision = \"bf16\" needs AMX-BF16: {e}"))?;
        }
        let n = self.cfg.batch;
        let (a, c) = (&self.actor, &self.critic);
        let bf = |role| bf16.then_some(role);
        let b = &mut self.buf;
        b.actor_c = a.cache_with(n, bf(Role::Train));
        b.actor_tc = a.cache_with(n, bf(Role::Forward));
        b.critic_c = c.cache_with(n, bf(Role::Train));
        b.critic_ac = c.cache_with(n, bf(Role::Backward));
        b.critic_tc = c.cache_with(n, bf(Role::Forward));
        if self.twin.is_some() {
            b.twin_c = c.cache_with(n, bf(Role::Train));
            b.twin_tc = c.cache_with(n, bf(Role::Forward));
        }
        b.critic_gs = Aligned::zeroed(if bf16 { c.strided_grad_len() } else { 0 });
        self.w16 = bf16.then(|| Box::new(self.packed()));
        Ok(())
    }

    /// Rebuilds the bf16 weight copies from the f32 masters (bf16 mode only); needed after
    /// the parameters were written from outside the update (a checkpoint load).
    pub fn repack(&mut self) {
        if self.w16.is_some() {
            self.w16 = Some(Box::new(self.packed()));
        }
    }

    fn packed(&self) -> W16 {
        let (a, c) = (&self.actor, &self.critic);
        W16 {
            actor: a.w16(&self.actor_p, true),
            actor_t: a.w16(&self.actor_t, false),
            critic: c.w16(&self.critic_p, true),
            critic_t: c.w16(&self.critic_t, false),
            twin: self
                .twin
                .as_ref()
                .map(|t| (c.w16(&t.p, true), c.w16(&t.t, false))),
        }
    }

    /// The deterministic action μ(s) for one observation.
    pub fn act(&mut self, obs: &[f32]) -> f32 {
        self.actor
            .forward(&self.actor_p, obs, 1, &mut self.buf.actor_one)[0]
    }

    /// μ(s) and the critic's value of it, Q(s, μ(s)), for one observation.
    pub fn act_and_value(&mut self, obs: &[f32]) -> (f32, f32) {
        let a = self.act(obs);
        let q = self
            .critic
            .forward(&self.critic_p, obs, &[a], 1, &mut self.buf.critic_one)[0];
        (a, q)
    }

    /// The last update's TD errors `δ_i = Q(s_i, a_i) − y_i` (TD3: the first critic's), before
    /// its step: what prioritised replay ranks the samples by.
    pub fn td_errors(&self) -> impl Iterator<Item = f32> + '_ {
        let k = self.critic.outputs;
        self.buf
            .q
            .iter()
            .step_by(k)
            .zip(&self.buf.y)
            .map(|(q, y)| q - y)
    }

    /// One update on `b` (DDPG, or TD3 when the twin is present).
    ///
    /// The actor's gradient (eq. 3) is taken through the critic as it is at the start of the
    /// update, as OpenAI Baselines' DDPG does (the paper does not say which). That makes the
    /// critic step and the actor step independent, which is what lets `parallel` run them
    /// side by side.
    pub fn update(&mut self, b: &Batch, parallel: bool) -> UpdateStats {
        let n = b.n;
        assert_eq!(n, self.cfg.batch);
        // An n-step transition bootstraps n steps ahead (`rl::nstep`). Multiplied out, not
        // `powi` (whose rounding Rust leaves open): the same bits on every toolchain, and
        // γ's own for n = 1.
        let gamma = (0..self.cfg.n_step).fold(1.0f64, |g, _| g * self.cfg.gamma) as f32;
        let tau = self.cfg.tau as f32;
        let aux_w = self.cfg.aux_clearance as f32;
        let bc = self.cfg.demo_bc as f32;
        let k = self.critic.outputs;
        let actor_step = self.actor_steps_next();
        let Ddpg {
            actor,
            critic,
            actor_p,
            actor_g,
            actor_t,
            critic_p,
            critic_g,
            critic_t,
            actor_adam,
            critic_adam,
            twin,
            shadows,
            buf,
            w16,
            ..
        } = self;
        // bf16 mode: each network's weight copies, borrowed like its parameters.
        let (wa, wat, wc, wct, wtw) = match w16.as_deref_mut() {
            Some(W16 {
                actor,
                actor_t,
                critic,
                critic_t,
                twin,
            }) => (
                Some(actor),
                Some(actor_t),
                Some(critic),
                Some(critic_t),
                twin.as_mut(),
            ),
            None => (None, None, None, None, None),
        };
        let Buffers {
            actor_c,
            actor_tc,
            critic_c,
            critic_ac,
            critic_tc,
            y,
            q,
            dq,
            da,
            ascend,
            a_next,
            a_pi,
            q_pi,
            twin_c,
            twin_tc,
            q2,
            dq2,
            critic_gs,
            ..
        } = buf;
        let (actor, critic) = (&*actor, &*critic);
        let shadowed = !shadows.is_empty();

        // Phase 1 reads parameters only. One half: eq. 1, the target
        // y = r + γ (1 − terminated) Q'(s', μ'(s')) (a truncated transition bootstraps), and
        // the critic's Q(s, a). The other half: μ(s), and dQ/da at a = μ(s), which the critic
        // passes back without computing any weight gradient of its own.
        // TD3: μ'(s') + clipped noise, clamped to the action range, and the smaller of the
        // twin targets; the second half only on the steps the actor takes.
        {
            let (critic_p, ascend, twin) = (&*critic_p, &*ascend, twin.as_ref());
            let (wa, wat, wc, wct) = (wa.as_deref(), wat.as_deref(), wc.as_deref(), wct.as_deref());
            let wtw = wtw.as_deref().map(|(w, t)| (w, t));
            let target_half = || {
                a_next.copy_from_slice(actor.forward_with(actor_t, wat, &b.next, n, actor_tc));
                if twin.is_some() {
                    for (a, e) in a_next.iter_mut().zip(&b.smooth) {
                        *a = (*a + e).clamp(-1.0, 1.0);
                    }
                }
                let q_next = critic.forward_with(critic_t, wct, &b.next, a_next, n, critic_tc);
                match twin {
                    None => {
                        for i in 0..n {
                            y[i] = b.rew[i] + gamma * (1.0 - b.term[i]) * q_next[i * k];
                        }
                    }
                    Some(tw) => {
                        let q2_next = critic.forward_with(
                            &tw.t,
                            wtw.map(|(_, t)| t),
                            &b.next,
                            a_next,
                            n,
                            twin_tc,
                        );
                        for i in 0..n {
                            let q_min = q_next[i * k].min(q2_next[i * k]);
                            y[i] = b.rew[i] + gamma * (1.0 - b.term[i]) * q_min;
                        }
                        q2.copy_from_slice(critic.forward_with(
                            &tw.p,
                            wtw.map(|(w, _)| w),
                            &b.obs,
                            &b.act,
                            n,
                            twin_c,
                        ));
                    }
                }
                q.copy_from_slice(critic.forward_with(critic_p, wc, &b.obs, &b.act, n, critic_c));
            };
            let actor_half = || {
                if actor_step {
                    a_pi.copy_from_slice(actor.forward_with(actor_p, wa, &b.obs, n, actor_c));
                    let q = critic.forward_with(critic_p, wc, &b.obs, a_pi, n, critic_ac);
                    if bc > 0.0 {
                        for (qp, q) in q_pi.iter_mut().zip(q.chunks_exact(k)) {
                            *qp = q[0];
                        }
                    }
                    // Ascending J = mean Q(s, μ(s)): each sample's loss gradient is −1/N.
                    critic.backward_action_with(critic_p, wc, ascend, n, critic_ac, da);
                    // Their whole step here: they write only their own state.
                    for s in shadows.iter_mut() {
                        s.step(actor, critic, critic_p, &b.obs, ascend, n);
                    }
                }
            };
            // rayon::join runs its first half here and offers the second to the other
            // thread, which is asleep after its shorter half of phase 2 and starts late
            // (~80 µs measured): the longer half stays here. Measured: in bf16 the actor's
            // when it steps (445 against 390 µs: its backward through the critic costs more
            // than the third forward), in f32 the target's (1.82–1.92 against 1.72–1.79 ms);
            // with shadow actors, which each add an actor step, the actor's.
            if actor_step && (wa.is_some() || shadowed) {
                join(parallel, actor_half, target_half);
            } else {
                join(parallel, target_half, actor_half);
            }
        }

        if actor_step && bc > 0.0 {
            clone_demos(da, a_pi, q_pi, q, k, b, bc);
        }

        // Eq. 2: L = mean (y − Q)², so dL/dQ = 2 (Q − y) / N. TD3 reports the first critic's.
        let mut stats = UpdateStats {
            max_q: f64::NEG_INFINITY,
            ..UpdateStats::default()
        };
        for i in 0..n {
            let e = q[i * k] - y[i];
            stats.critic_loss += f64::from(e * e) / n as f64;
            stats.mean_q += f64::from(q[i * k]) / n as f64;
            stats.max_q = stats.max_q.max(f64::from(q[i * k]));
            // Prioritised replay weighs each sample's loss; uniform weights are exactly 1, and
            // a product with 1 changes no bit.
            dq[i * k] = 2.0 * e / n as f32 * b.weight[i];
        }
        if twin.is_some() {
            for i in 0..n {
                dq2[i * k] = 2.0 * (q2[i * k] - y[i]) / n as f32 * b.weight[i];
            }
        }
        // The auxiliary head's loss w · mean (A − c)², unweighted by priority: it is a plain
        // regression on the transition's outcome, with no bootstrapped bias to correct.
        if k == 2 {
            for i in 0..n {
                let e = q[2 * i + 1] - b.aux[i];
                stats.aux_loss += f64::from(e * e) / n as f64;
                dq[2 * i + 1] = 2.0 * aux_w * e / n as f32;
                if twin.is_some() {
                    dq2[2 * i + 1] = 2.0 * aux_w * (q2[2 * i + 1] - b.aux[i]) / n as f32;
                }
            }
        }

        // Phase 2 writes: the critic step with its soft update (eq. 4) beside the actor step
        // (eq. 3) with its soft update (eq. 5); each half owns the parameters it writes.
        // TD3's targets move only with the actor.
        join(
            parallel,
            || {
                match (wc, wct) {
                    // bf16 on two threads: the same steps, each offered to the other thread
                    // beside the products below it (the actor half finishes first).
                    (Some(w), Some(t)) if parallel => {
                        let k = critic_adam.begin();
                        let coef = critic_adam.coef(&k, tau);
                        let net = NetParams {
                            p: critic_p,
                            m: &mut critic_adam.m,
                            v: &mut critic_adam.v,
                            t: actor_step.then(|| (&mut critic_t[..], &mut t.layers[..])),
                        };
                        critic.backward_weights_step_parallel(
                            w, dq, n, critic_c, critic_gs, net, &coef,
                        );
                    }
                    // bf16: each layer's Adam step right after its gradient (in L2), with the
                    // repack of its bf16 copies; the flat gradient buffer is not used.
                    (Some(w), Some(t)) => {
                        let k = critic_adam.begin();
                        critic.backward_weights_step(w, dq, n, critic_c, &mut |i, l, w, g| {
                            let target = actor_step.then(|| (&mut critic_t[..], &mut t.layers[i]));
                            adam_layer_packed(critic_adam, &k, l, critic_p, g, target, tau, w);
                        });
                    }
                    _ => {
                        critic.backward_weights(critic_p, critic_g, dq, n, critic_c);
                        let target = actor_step.then_some(&mut critic_t[..]);
                        critic_adam.step_tracking(critic_p, critic_g, target, tau);
                    }
                }
                if let Some(tw) = twin {
                    match wtw {
                        Some((w, t)) => {
                            let k = tw.adam.begin();
                            critic.backward_weights_step(w, dq2, n, twin_c, &mut |i, l, w, g| {
                                let target = actor_step.then(|| (&mut tw.t[..], &mut t.layers[i]));
                                adam_layer_packed(
                                    &mut tw.adam,
                                    &k,
                                    l,
                                    &mut tw.p,
                                    g,
                                    target,
                                    tau,
                                    w,
                                );
                            });
                        }
                        None => {
                            critic.backward_weights(&tw.p, &mut tw.g, dq2, n, twin_c);
                            let target = actor_step.then_some(&mut tw.t[..]);
                            tw.adam.step_tracking(&mut tw.p, &tw.g, target, tau);
                        }
                    }
                }
            },
            || {
                if !actor_step {
                    return;
                }
                match (wa, wat) {
                    (Some(w), Some(t)) => {
                        let k = actor_adam.begin();
                        actor.backward_step(w, da, n, actor_c, &mut |i, l, w, g| {
                            let target = Some((&mut actor_t[..], &mut t.layers[i]));
                            adam_layer_packed(actor_adam, &k, l, actor_p, g, target, tau, w);
                        });
                    }
                    _ => {
                        actor.backward(actor_p, actor_g, da, n, actor_c);
                        actor_adam.step_tracking(actor_p, actor_g, Some(actor_t), tau);
                    }
                }
            },
        );
        stats
    }
}

/// Adds the behaviour cloning term's gradient to the actor's `da` = dL/dμ(s): for each
/// demonstration sample whose Q(s, a) (`q`, the critic's outputs, Q first of `k`) exceeds
/// Q(s, μ(s)) (`q_pi`), d/dμ of (λ/N)(μ − a)² = 2λ(μ − a)/N. A sample not a
/// demonstration's, or one the critic rates below the actor's own action, adds nothing.
fn clone_demos(
    da: &mut [f32],
    a_pi: &[f32],
    q_pi: &[f32],
    q: &[f32],
    k: usize,
    b: &Batch,
    bc: f32,
) {
    let n = b.n as f32;
    for i in 0..b.n {
        if b.demo[i] > 0.0 && q[i * k] > q_pi[i] {
            da[i] += 2.0 * bc * (a_pi[i] - b.act[i]) / n;
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::nn::CriticNorm;
    use rand::SeedableRng;

    #[test]
    fn the_actor_rate_moves_linearly_from_its_start_to_its_final_value() {
        let mut c = DdpgConfig {
            actor_lr: 3e-5,
            ..DdpgConfig::default()
        };
        // Off: the constant rate, whatever the episode.
        assert_eq!(c.actor_lr_at(0, 100), 3e-5);
        assert_eq!(c.actor_lr_at(99, 100), 3e-5);
        c.actor_lr_final = 3e-6;
        assert_eq!(c.actor_lr_at(0, 101), 3e-5);
        assert!((c.actor_lr_at(50, 101) - 1.65e-5).abs() < 1e-18);
        assert!((c.actor_lr_at(100, 101) - 3e-6).abs() < 1e-18);
        // Past the last (no run gets there: a resume keeps its checkpoint's episodes) it holds.
        assert!((c.actor_lr_at(500, 101) - 3e-6).abs() < 1e-18);
        assert!((c.actor_lr_at(0, 1) - 3e-6).abs() < 1e-18);
        assert!(c.validate().is_ok());
        for bad in [-1e-6, 1.5, f64::NAN, f64::INFINITY, 1e-50] {
            c.actor_lr_final = bad;
            let e = c.validate().unwrap_err();
            assert!(
                e.contains("train.ddpg.actor_lr_final must be 0 (off)"),
                "{bad}: {e}"
            );
        }
    }

    fn small() -> NetConfig {
        NetConfig {
            obstacle: vec![8, 6],
            goal: vec![5, 6],
            trunk: vec![8, 6],
            critic: vec![10, 8],
            output_init: 3e-3,
            ..NetConfig::default()
        }
    }

    pub(crate) fn batch(n: usize, obs_len: usize, term: f32) -> Batch {
        let mut b = Batch::new(n, obs_len);
        for (i, x) in b.obs.iter_mut().enumerate() {
            *x = ((i * 7 % 11) as f32) / 11.0;
        }
        for (i, x) in b.next.iter_mut().enumerate() {
            *x = ((i * 5 % 13) as f32) / 13.0;
        }
        for i in 0..n {
            b.act[i] = (i as f32 / n as f32) * 2.0 - 1.0;
            b.rew[i] = 0.1 * i as f32;
            b.term[i] = term;
        }
        b
    }

    pub(crate) fn agent(batch: usize) -> Ddpg {
        agent_with(batch, &small())
    }

    fn agent_with(batch: usize, net: &NetConfig) -> Ddpg {
        let cfg = DdpgConfig {
            batch,
            ..DdpgConfig::default()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        Ddpg::new(ActorKind::Hierarchical, 5, net, &cfg, &mut rng)
    }

    /// The critic's target for a batch, recomputed independently of `update`.
    fn targets(d: &mut Ddpg, b: &Batch) -> Vec<f32> {
        let n = b.n;
        let mut ac = d.actor.cache(n);
        let mut cc = d.critic.cache(n);
        let a = d.actor.forward(&d.actor_t, &b.next, n, &mut ac).to_vec();
        let q = d
            .critic
            .forward(&d.critic_t, &b.next, &a, n, &mut cc)
            .to_vec();
        (0..n)
            .map(|i| b.rew[i] + 0.9 * (1.0 - b.term[i]) * q[i])
            .collect()
    }

    #[test]
    fn terminated_targets_do_not_bootstrap_and_truncated_ones_do() {
        let mut d = agent(4);
        let term = batch(4, 8, 1.0);
        assert_eq!(targets(&mut d, &term), term.rew);
        let trunc = batch(4, 8, 0.0);
        let y = targets(&mut d, &trunc);
        assert!(y.iter().zip(&trunc.rew).all(|(y, r)| y != r));
        // The update's loss is the mean squared error against exactly these targets.
        let mut c = d.critic.cache(4);
        let q = d
            .critic
            .forward(&d.critic_p, &trunc.obs, &trunc.act, 4, &mut c)
            .to_vec();
        let want: f64 = q
            .iter()
            .zip(&y)
            .map(|(q, y)| f64::from((q - y) * (q - y)))
            .sum::<f64>()
            / 4.0;
        let stats = d.update(&trunc, false);
        assert!((stats.critic_loss - want).abs() < 1e-6 * want.max(1.0));
    }

    #[test]
    fn actor_step_leaves_the_critic_alone() {
        // After an update the critic must equal a critic stepped on eq. 2 alone.
        let mut d = agent(4);
        let b = batch(4, 8, 0.0);
        let mut reference = d.clone();
        d.update(&b, false);
        let y = targets(&mut reference, &b);
        let mut c = reference.critic.cache(4);
        let q = reference
            .critic
            .forward(&reference.critic_p, &b.obs, &b.act, 4, &mut c)
            .to_vec();
        let dq: Vec<f32> = q.iter().zip(&y).map(|(q, y)| 2.0 * (q - y) / 4.0).collect();
        let mut g = vec![0.0; reference.critic.n_params];
        reference
            .critic
            .backward_weights(&reference.critic_p, &mut g, &dq, 4, &mut c);
        reference.critic_adam.step(&mut reference.critic_p, &g);
        assert_eq!(d.critic_p, reference.critic_p);
    }

    #[test]
    fn actor_step_raises_q() {
        let mut d = agent(4);
        let b = batch(4, 8, 0.0);
        let q_of_policy = |d: &mut Ddpg| {
            let mut ac = d.actor.cache(4);
            let mut cc = d.critic.cache(4);
            let a = d.actor.forward(&d.actor_p, &b.obs, 4, &mut ac).to_vec();
            d.critic
                .forward(&d.critic_p, &b.obs, &a, 4, &mut cc)
                .iter()
                .sum::<f32>()
        };
        // Freeze the critic's learning so that only the actor moves Q.
        d.critic_adam.lr = 0.0;
        let before = q_of_policy(&mut d);
        for _ in 0..20 {
            d.update(&b, false);
        }
        assert!(q_of_policy(&mut d) > before);
    }

    #[test]
    fn an_importance_weight_of_zero_removes_a_sample_and_td_errors_are_q_less_y() {
        let mut b = batch(4, 8, 0.0);
        b.weight[3] = 0.0;
        // The same sample 3 but for what only the critic's loss reads: its action, reward and
        // next state.
        let mut other = b.clone();
        other.act[3] = -other.act[3];
        other.rew[3] = 5.0;
        other.next[3 * 8..].fill(0.9);
        let (mut d, mut e) = (agent(4), agent(4));
        let y = targets(&mut d, &b);
        let mut cc = d.critic.cache(4);
        let q = d
            .critic
            .forward(&d.critic_p, &b.obs, &b.act, 4, &mut cc)
            .to_vec();
        d.update(&b, false);
        e.update(&other, false);
        assert_eq!(d.critic_p, e.critic_p);
        assert_eq!(d.actor_p, e.actor_p);
        for (i, got) in d.td_errors().enumerate() {
            assert!((got - (q[i] - y[i])).abs() < 1e-6, "sample {i}: {got}");
        }
        // Weighed 1, the other sample 3 moves the critic.
        other.weight[3] = 1.0;
        let mut f = agent(4);
        f.update(&other, false);
        assert_ne!(f.critic_p, d.critic_p);
    }

    /// A small learner with the auxiliary head at weight `w` (and a critic rate at which a
    /// test's few thousand updates fit it).
    fn agent_aux(batch: usize, w: f64) -> Ddpg {
        let cfg = DdpgConfig {
            batch,
            aux_clearance: w,
            critic_lr: 1e-3,
            ..DdpgConfig::default()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        Ddpg::new(ActorKind::Hierarchical, 5, &small(), &cfg, &mut rng)
    }

    #[test]
    fn the_auxiliary_head_steps_the_critic_on_both_losses_and_nothing_else_reads_it() {
        let w = 0.5;
        let mut d = agent_aux(4, w);
        assert_eq!(d.critic.outputs, 2);
        let mut b = batch(4, 8, 0.0);
        b.aux.copy_from_slice(&[0.1, 0.7, 0.3, 0.9]);
        let mut reference = d.clone();
        // The target and Q are the first of each sample's two outputs.
        let n = 4;
        let mut ac = reference.actor.cache(n);
        let mut cc = reference.critic.cache(n);
        let a = reference
            .actor
            .forward(&reference.actor_t, &b.next, n, &mut ac)
            .to_vec();
        let next = reference
            .critic
            .forward(&reference.critic_t, &b.next, &a, n, &mut cc)
            .to_vec();
        let y: Vec<f32> = (0..n).map(|i| b.rew[i] + 0.9 * next[2 * i]).collect();
        let out = reference
            .critic
            .forward(&reference.critic_p, &b.obs, &b.act, n, &mut cc)
            .to_vec();
        let stats = d.update(&b, false);
        for (i, e) in d.td_errors().enumerate() {
            assert!((e - (out[2 * i] - y[i])).abs() < 1e-6, "sample {i}: {e}");
        }
        let aux_loss: f64 = (0..n)
            .map(|i| f64::from(out[2 * i + 1] - b.aux[i]).powi(2) / n as f64)
            .sum();
        assert!(
            (stats.aux_loss - aux_loss).abs() < 1e-7,
            "{}",
            stats.aux_loss
        );
        let dq: Vec<f32> = (0..2 * n)
            .map(|j| match j % 2 {
                0 => 2.0 * (out[j] - y[j / 2]) / n as f32,
                _ => 2.0 * w as f32 * (out[j] - b.aux[j / 2]) / n as f32,
            })
            .collect();
        let mut g = vec![0.0; reference.critic.n_params];
        reference
            .critic
            .backward_weights(&reference.critic_p, &mut g, &dq, n, &mut cc);
        // The actor ascends Q alone: dQ/da through the critic as it was, the head's output
        // given no gradient.
        let pi = reference
            .actor
            .forward(&reference.actor_p, &b.obs, n, &mut ac)
            .to_vec();
        reference
            .critic
            .forward(&reference.critic_p, &b.obs, &pi, n, &mut cc);
        let ascend: Vec<f32> = (0..2 * n)
            .map(|j| if j % 2 == 0 { -1.0 / n as f32 } else { 0.0 })
            .collect();
        let mut da = vec![0.0; n];
        let critic_before = reference.critic_p.clone();
        reference
            .critic
            .backward_action(&critic_before, &ascend, n, &mut cc, &mut da);
        let mut ga = vec![0.0; reference.actor.n_params];
        reference
            .actor
            .backward(&reference.actor_p, &mut ga, &da, n, &mut ac);
        reference.critic_adam.step(&mut reference.critic_p, &g);
        reference.actor_adam.step(&mut reference.actor_p, &ga);
        assert_eq!(d.critic_p, reference.critic_p);
        assert_eq!(d.actor_p, reference.actor_p);
    }

    #[test]
    fn td3_trains_the_twin_head_too() {
        let cfg = DdpgConfig {
            batch: 4,
            aux_clearance: 1.0,
            ..DdpgConfig::default()
        };
        let td3 = || {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
            Ddpg::new(ActorKind::Hierarchical, 5, &small(), &cfg, &mut rng).with_td3(
                &Td3Config::default(),
                3e-3,
                &mut rng,
            )
        };
        let mut b = batch(4, 8, 0.0);
        b.aux.copy_from_slice(&[0.1, 0.7, 0.3, 0.9]);
        let mut other = b.clone();
        other.aux.copy_from_slice(&[0.5; 4]);
        let (mut d, mut e) = (td3(), td3());
        d.update(&b, false);
        e.update(&other, false);
        let twin = |d: &Ddpg| d.twin.as_ref().unwrap().p.clone();
        assert_ne!(twin(&d), twin(&e), "the twin's head ignored its targets");
        assert_ne!(d.critic_p, e.critic_p);
    }

    #[test]
    fn the_auxiliary_head_learns_its_target_and_two_threads_change_nothing() {
        let mut b = batch(32, 8, 0.0);
        // A target the observation determines, as the clearance is.
        for (i, c) in b.aux.iter_mut().enumerate() {
            *c = 0.2 + 0.6 * b.obs[i * 8];
        }
        let (mut d, mut p) = (agent_aux(32, 1.0), agent_aux(32, 1.0));
        let first = d.update(&b, false);
        assert_eq!(first, p.update(&b, true));
        let mut last = first;
        // Fitting the mean alone leaves 0.028 (the target's variance); measured: 0.014 at
        // 2 500 updates.
        for _ in 0..3000 {
            last = d.update(&b, false);
            assert_eq!(last, p.update(&b, true));
        }
        assert!(
            last.aux_loss < 0.1 * first.aux_loss,
            "{} -> {}",
            first.aux_loss,
            last.aux_loss
        );
        assert_eq!(d.critic_p, p.critic_p);
        assert_eq!(d.actor_p, p.actor_p);
        // At weight 0 there is no head: the paper's critic, one output.
        assert_eq!(agent_aux(4, 0.0).critic.outputs, 1);
    }

    #[test]
    fn soft_updates_track_the_online_networks() {
        let mut d = agent(4);
        let b = batch(4, 8, 0.0);
        let old_t = d.actor_t.clone();
        d.update(&b, false);
        for i in (0..d.actor_p.len()).step_by(7) {
            let want = 0.01 * d.actor_p[i] + 0.99 * old_t[i];
            assert!((d.actor_t[i] - want).abs() < 1e-6);
        }
    }

    /// The largest |a_i − b_i|.
    fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
        a.iter()
            .zip(b)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max)
    }

    /// A batch whose samples 0 and 1 are demonstrations of the action the critic rates
    /// highest and lowest, sample 2 one of the action it rates highest but not marked, and
    /// sample 3 a demonstration of that best action.
    fn demo_batch(d: &Ddpg) -> Batch {
        let mut b = batch(4, 8, 0.0);
        let mut cc = d.critic.cache(1);
        for i in 0..4 {
            let obs = &b.obs[i * 8..(i + 1) * 8];
            let mut q_of = |a: f32| d.critic.forward(&d.critic_p, obs, &[a], 1, &mut cc)[0];
            let grid: Vec<f32> = (0..=40).map(|j| j as f32 / 20.0 - 1.0).collect();
            let best = grid
                .iter()
                .copied()
                .fold(-1.0, |m, a| if q_of(a) > q_of(m) { a } else { m });
            let worst = grid
                .iter()
                .copied()
                .fold(-1.0, |m, a| if q_of(a) < q_of(m) { a } else { m });
            b.act[i] = if i == 1 { worst } else { best };
            b.demo[i] = if i == 2 { 0.0 } else { 1.0 };
        }
        b
    }

    #[test]
    fn the_cloning_term_is_the_gradient_of_the_filtered_squared_error_on_demonstrations() {
        // Q alone, and Q beside the auxiliary head (two outputs a sample, Q first).
        for aux in [0.0, 1.0] {
            cloning_gradient(aux);
        }
        // TD3 steps the actor every second update: on the others the term moves nothing.
        let mut td3 = td3_agent(4);
        td3.cfg.demo_bc = 1.0;
        let b = demo_batch(&td3);
        for _ in 0..4 {
            let (before, stepping) = (td3.actor_p.clone(), td3.actor_steps_next());
            td3.update(&b, false);
            assert_eq!(td3.actor_p == before, !stepping);
        }
    }

    fn cloning_gradient(aux: f64) {
        let lambda = 0.7f32;
        // An output layer drawn large enough that the term's gradient reaches every layer.
        let cfg = DdpgConfig {
            batch: 4,
            aux_clearance: aux,
            ..DdpgConfig::default()
        };
        let net = NetConfig {
            output_init: 0.3,
            ..small()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let plain = Ddpg::new(ActorKind::Hierarchical, 5, &net, &cfg, &mut rng);
        let k = plain.critic.outputs;
        assert_eq!(k, if aux > 0.0 { 2 } else { 1 });
        let b = demo_batch(&plain);
        // Which samples pass the filter, at the parameters the update starts from.
        let mut ac = plain.actor.cache(4);
        let mu = plain
            .actor
            .forward(&plain.actor_p, &b.obs, 4, &mut ac)
            .to_vec();
        let mut cc = plain.critic.cache(4);
        let q_pi = plain
            .critic
            .forward(&plain.critic_p, &b.obs, &mu, 4, &mut cc)
            .to_vec();
        let q_a = plain
            .critic
            .forward(&plain.critic_p, &b.obs, &b.act, 4, &mut cc)
            .to_vec();
        let pass: Vec<bool> = (0..4)
            .map(|i| b.demo[i] > 0.0 && q_a[i * k] > q_pi[i * k])
            .collect();
        assert_eq!(
            pass,
            [true, false, false, true],
            "q(s, a) {q_a:?}, q(s, mu) {q_pi:?}"
        );
        let (mut without, mut with) = (plain.clone(), plain.clone());
        with.cfg.demo_bc = f64::from(lambda);
        without.update(&b, false);
        with.update(&b, false);
        // The critic's step is the same; the actor's gradient differs by the term's.
        assert_eq!(without.critic_p, with.critic_p);
        let term = |p: &[f32]| -> f64 {
            let mut ac = plain.actor.cache(4);
            let mu = plain.actor.forward(p, &b.obs, 4, &mut ac);
            (0..4)
                .filter(|&i| pass[i])
                .map(|i| f64::from(lambda) * f64::from(mu[i] - b.act[i]).powi(2) / 4.0)
                .sum()
        };
        let eps = 1e-3f32;
        let mut checked = 0;
        let largest = max_abs_diff(&with.actor_g, &without.actor_g);
        assert!(largest > 1e-4, "the term moved no gradient: {largest}");
        for j in 0..plain.actor_p.len() {
            let got = f64::from(with.actor_g[j] - without.actor_g[j]);
            // Below this the f32 forward's rounding (~1e-5 in a difference quotient) rules.
            if got.abs() < 1e-3 {
                continue;
            }
            let mut p = plain.actor_p.clone();
            let at = term(&p);
            p[j] += eps;
            let up = term(&p);
            p[j] -= 2.0 * eps;
            let down = term(&p);
            let fd = (up - down) / (2.0 * f64::from(eps));
            // A ReLU kink within eps of the point: the one-sided quotients disagree.
            let (right, left) = ((up - at) / f64::from(eps), (at - down) / f64::from(eps));
            if (right - left).abs() > 0.1 * fd.abs() {
                continue;
            }
            assert!(
                (got - fd).abs() <= 2e-2 * fd.abs() + 2e-5,
                "param {j}: {got} against {fd}"
            );
            checked += 1;
        }
        assert!(checked > 10, "{checked} parameters checked");
        // Without marks the term is nothing, bit for bit, on one thread or two.
        let mut unmarked = b.clone();
        unmarked.demo.fill(0.0);
        let (mut off, mut on, mut two) = (plain.clone(), plain.clone(), plain.clone());
        on.cfg.demo_bc = 1.0;
        two.cfg.demo_bc = 1.0;
        off.update(&unmarked, false);
        on.update(&unmarked, false);
        assert_eq!(off.actor_p, on.actor_p);
        let mut one = plain.clone();
        one.cfg.demo_bc = 1.0;
        one.update(&b, false);
        two.update(&b, true);
        assert_eq!(one.actor_p, two.actor_p);
    }

    #[test]
    fn parallel_update_is_bit_identical_and_seeded_runs_repeat() {
        for norm in [CriticNorm::None, CriticNorm::Layer] {
            let net = NetConfig {
                critic_norm: norm,
                ..small()
            };
            let b = batch(32, 8, 0.0);
            let (mut a, mut c) = (agent_with(32, &net), agent_with(32, &net));
            for _ in 0..5 {
                let sa = a.update(&b, false);
                let sc = c.update(&b, true);
                assert_eq!(sa, sc);
            }
            assert_eq!(a.actor_p, c.actor_p);
            assert_eq!(a.critic_p, c.critic_p);
            assert_eq!(a.actor_t, c.actor_t);
            assert_eq!(a.critic_t, c.critic_t);
        }
    }

    #[test]
    fn bf16_update_tracks_the_f32_one_and_two_threads_change_nothing() {
        if !crate::nn::amx::available_for_tests() {
            return;
        }
        for norm in [CriticNorm::None, CriticNorm::Layer] {
            bf16_tracks_f32_on_one_or_two_threads(&NetConfig {
                critic_norm: norm,
                ..small()
            });
        }
    }

    fn bf16_tracks_f32_on_one_or_two_threads(net: &NetConfig) {
        let b = batch(32, 8, 0.0);
        let agent = |n| agent_with(n, net);
        let (mut f, mut one, mut two) = (agent(32), agent(32), agent(32));
        one.set_precision(Precision::Bf16).unwrap();
        two.set_precision(Precision::Bf16).unwrap();
        for _ in 0..5 {
            let (sf, s1, s2) = (
                f.update(&b, false),
                one.update(&b, false),
                two.update(&b, true),
            );
            assert_eq!(s1, s2);
            // bf16 operands: relative error of order 1 % in Q and the loss, not more.
            assert!((s1.mean_q - sf.mean_q).abs() <= 0.02 * sf.mean_q.abs() + 1e-3);
            assert!((s1.critic_loss - sf.critic_loss).abs() <= 0.05 * sf.critic_loss);
        }
        assert_eq!(one.actor_p, two.actor_p);
        assert_eq!(one.critic_p, two.critic_p);
        assert_eq!(one.actor_t, two.actor_t);
        assert_eq!(one.critic_t, two.critic_t);
        // The two-thread path steps the critic's layers on their own slices.
        assert!(one.critic_adam.m == two.critic_adam.m && one.critic_adam.v == two.critic_adam.v);
        assert!(one.actor_adam.m == two.actor_adam.m && one.actor_adam.v == two.actor_adam.v);
        let (w1, w2) = (one.w16.as_ref().unwrap(), two.w16.as_ref().unwrap());
        assert!(w1.critic.layers == w2.critic.layers && w1.critic_t.layers == w2.critic_t.layers);
        assert!(one.critic_p != f.critic_p, "bf16 took effect");
        // Adam moves each weight by at most ~lr per step whatever the gradient's rounding, so
        // after 5 steps the runs stay within a few lr of each other.
        let lr = one.cfg.critic_lr as f32;
        let worst = max_abs_diff(&one.critic_p, &f.critic_p);
        assert!(worst <= 10.0 * lr, "{worst}");
    }

    #[test]
    fn repack_follows_weights_written_from_outside() {
        if !crate::nn::amx::available_for_tests() {
            return;
        }
        let b = batch(32, 8, 0.0);
        let (mut x, mut y) = (agent(32), agent(32));
        x.set_precision(Precision::Bf16).unwrap();
        y.set_precision(Precision::Bf16).unwrap();
        x.update(&b, false);
        // y takes x's parameters as a checkpoint load would, then repacks.
        y.actor_p.clone_from(&x.actor_p);
        y.critic_p.clone_from(&x.critic_p);
        y.actor_t.clone_from(&x.actor_t);
        y.critic_t.clone_from(&x.critic_t);
        y.actor_adam = x.actor_adam.clone();
        y.critic_adam = x.critic_adam.clone();
        y.repack();
        assert_eq!(x.update(&b, false), y.update(&b, false));
        assert_eq!(x.critic_p, y.critic_p);
    }

    pub(crate) fn td3_agent(batch: usize) -> Ddpg {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(10);
        agent(batch).with_td3(&Td3Config::default(), 3e-3, &mut rng)
    }

    #[test]
    fn td3_target_is_the_smaller_twin_target_at_the_smoothed_clamped_action() {
        let mut d = td3_agent(4);
        let mut b = batch(4, 8, 0.0);
        // Smoothing draws as the trainer makes them (already clipped to ±0.5); the last one
        // pushes the action past 1, where it must be clamped.
        b.smooth.copy_from_slice(&[0.5, -0.5, 0.1, 0.5]);
        b.act[3] = 0.9;
        let n = 4;
        let mut ac = d.actor.cache(n);
        let mut cc = d.critic.cache(n);
        let mut a = d.actor.forward(&d.actor_t, &b.next, n, &mut ac).to_vec();
        for (a, e) in a.iter_mut().zip(&b.smooth) {
            *a = (*a + e).clamp(-1.0, 1.0);
        }
        let q1 = d
            .critic
            .forward(&d.critic_t, &b.next, &a, n, &mut cc)
            .to_vec();
        let tw = d.twin.as_ref().unwrap();
        let q2 = d.critic.forward(&tw.t, &b.next, &a, n, &mut cc).to_vec();
        assert!(q1 != q2, "the twins start apart");
        let y: Vec<f32> = (0..n).map(|i| b.rew[i] + 0.9 * q1[i].min(q2[i])).collect();
        let q = d
            .critic
            .forward(&d.critic_p, &b.obs, &b.act, n, &mut cc)
            .to_vec();
        let want: f64 = q
            .iter()
            .zip(&y)
            .map(|(q, y)| f64::from((q - y) * (q - y)))
            .sum::<f64>()
            / n as f64;
        let stats = d.update(&b, false);
        assert!(
            (stats.critic_loss - want).abs() < 1e-7 * want.max(1.0),
            "{} vs {want}",
            stats.critic_loss
        );
        // Not the larger one, nor the unsmoothed action: each gives another loss.
        let other: f64 = q
            .iter()
            .enumerate()
            .map(|(i, q)| f64::from((q - (b.rew[i] + 0.9 * q1[i].max(q2[i]))).powi(2)))
            .sum::<f64>()
            / n as f64;
        assert!((other - want).abs() > 1e-9);
    }

    #[test]
    fn td3_steps_the_actor_and_the_targets_every_second_update_and_both_critics_every_update() {
        let mut d = td3_agent(4);
        let b = batch(4, 8, 0.0);
        let snap = |d: &Ddpg| {
            let tw = d.twin.as_ref().unwrap();
            (
                d.actor_p.clone(),
                d.actor_t.clone(),
                d.critic_p.clone(),
                d.critic_t.clone(),
                tw.p.clone(),
                tw.t.clone(),
            )
        };
        for k in 1..=4 {
            let before = snap(&d);
            assert_eq!(d.actor_steps_next(), k % 2 == 0);
            d.update(&b, false);
            let after = snap(&d);
            assert!(
                after.2 != before.2 && after.4 != before.4,
                "both critics step"
            );
            let moved = k % 2 == 0;
            assert_eq!(after.0 != before.0, moved, "actor at update {k}");
            assert_eq!(after.1 != before.1, moved, "actor target at update {k}");
            assert_eq!(after.3 != before.3, moved, "critic target at update {k}");
            assert_eq!(after.5 != before.5, moved, "twin target at update {k}");
        }
        assert_eq!(d.actor_adam.t, 2);
        assert_eq!(d.critic_adam.t, 4);
    }

    #[test]
    fn td3_in_bf16_tracks_f32_and_two_threads_change_nothing() {
        if !crate::nn::amx::available_for_tests() {
            return;
        }
        let mut b = batch(32, 8, 0.0);
        for (i, e) in b.smooth.iter_mut().enumerate() {
            *e = ((i % 5) as f32 - 2.0) * 0.2;
        }
        let (mut f, mut one, mut two) = (td3_agent(32), td3_agent(32), td3_agent(32));
        one.set_precision(Precision::Bf16).unwrap();
        two.set_precision(Precision::Bf16).unwrap();
        for _ in 0..4 {
            let (sf, s1, s2) = (
                f.update(&b, false),
                one.update(&b, false),
                two.update(&b, true),
            );
            assert_eq!(s1, s2);
            assert!((s1.mean_q - sf.mean_q).abs() <= 0.02 * sf.mean_q.abs() + 1e-3);
        }
        let (t1, t2) = (one.twin.as_ref().unwrap(), two.twin.as_ref().unwrap());
        assert!(t1.p == t2.p && t1.t == t2.t && one.actor_p == two.actor_p);
        assert!(one.critic_p == two.critic_p && one.critic_t == two.critic_t);
        assert!(one.critic_adam.m == two.critic_adam.m && one.critic_adam.v == two.critic_adam.v);
        assert!(
            t1.p != f.twin.as_ref().unwrap().p,
            "bf16 took effect on the twin"
        );
    }
}
