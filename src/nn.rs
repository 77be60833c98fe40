//! Networks on hand-written dense layers over one f32 product (`gemm`: matrixmultiply's
//! arithmetic, computed in place where it packs slowly): three layer types, PyTorch's layout
//! and initialisation, batched forward and backward, and Adam.
//! Knows nothing of the simulator beyond the input's layout: `beams` ranges, 3 target inputs,
//! then `past_scans` earlier scans of `beams` each (the hierarchical actor splits it so).

pub mod actor;
pub mod adam;
pub mod aligned;
pub mod amx;
pub mod bf16;
pub mod critic;
pub mod gemm;
pub mod io;
pub mod linear;
pub mod mlp;
pub mod norm;

pub use actor::{ActorCache, ActorKind, ActorNet};
pub use adam::{Adam, soft_update};
pub use bf16::NetW16;
pub use critic::{CriticCache, CriticNet};

use serde::{Deserialize, Serialize};

/// Hidden layer sizes (the output layers, 1 wide, are implied). Defaults are the paper's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NetConfig {
    pub obstacle: Vec<usize>,
    pub goal: Vec<usize>,
    pub trunk: Vec<usize>,
    pub critic: Vec<usize>,
    /// DDPG's output-layer initialisation (Lillicrap et al. 2016, §7): the actor's tanh layer
    /// and the critic's Q layer uniform in ±this, so that the first actions sit near 0, far
    /// from tanh's flat ends. 0 keeps PyTorch's default there too. The paper builds on that
    /// DDPG and says nothing of its own.
    pub output_init: f64,
    /// The critic's hidden activation: the paper's ReLU, or `leaky_relu` (slope 0.01), whose
    /// units cannot die for good. Left out of written files at its default, so the paper's
    /// presets write what they always did.
    #[serde(skip_serializing_if = "is_relu")]
    pub critic_activation: linear::Act,
    /// `layer`: the critic's hidden layers are layer-normalised before their activation
    /// (`nn::norm`; no parameters added). Left out of written files at its default, `none`.
    #[serde(skip_serializing_if = "CriticNorm::is_none")]
    pub critic_norm: CriticNorm,
    /// Earlier laser scans both networks read after the observation (`crate::memory`): 0
    /// (the paper's) reads the observation alone. Left out of written files at 0.
    #[serde(skip_serializing_if = "is_zero")]
    pub past_scans: usize,
    /// Steps between those scans (1: the last `past_scans` steps). Left out at 1.
    #[serde(skip_serializing_if = "is_one")]
    pub past_stride: usize,
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

/// For `skip_serializing_if` (here and in `rl::ddpg`): a count whose default is 1.
pub(crate) fn is_one(v: &usize) -> bool {
    *v == 1
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CriticNorm {
    /// The paper's plain layers.
    #[default]
    None,
    /// Layer normalisation without gain or bias before each hidden activation.
    Layer,
}

impl CriticNorm {
    fn is_none(&self) -> bool {
        *self == CriticNorm::None
    }
}

fn is_relu(a: &linear::Act) -> bool {
    *a == linear::Act::Relu
}

impl Default for NetConfig {
    fn default() -> Self {
        NetConfig {
            obstacle: vec![300, 150],
            goal: vec![200, 150],
            trunk: vec![300, 400, 300, 200, 200],
            critic: vec![300, 400, 400, 400, 400, 300, 10],
            output_init: 3e-3,
            critic_activation: linear::Act::Relu,
            critic_norm: CriticNorm::None,
            past_scans: 0,
            past_stride: 1,
        }
    }
}

/// Earlier scans a network may read, and steps between two of them, at most.
pub const MAX_PAST_SCANS: usize = 8;
pub const MAX_PAST_STRIDE: usize = 50;

/// Layers per module and units per layer at most.
pub const MAX_DEPTH: usize = 16;
pub const MAX_WIDTH: usize = 4096;
/// Weights between hidden layers, over the actor's modules and the critic (the paper's
/// networks have about 1.2 M).
pub const MAX_HIDDEN_WEIGHTS: usize = 16_000_000;

impl NetConfig {
    /// Floats a network reads for `beams` laser ranges: the observation (`beams + 3`), then
    /// `past_scans` earlier scans.
    pub fn input_len(&self, beams: usize) -> usize {
        self.scan_len(beams) + 3
    }

    /// The laser inputs among them: the current scan and the earlier ones.
    pub fn scan_len(&self, beams: usize) -> usize {
        beams * (1 + self.past_scans)
    }

    pub fn validate(&self) -> Result<(), String> {
        if self.past_scans > MAX_PAST_SCANS {
            return Err(format!(
                "train.net.past_scans must be at most {MAX_PAST_SCANS}, got {}",
                self.past_scans
            ));
        }
        if !(1..=MAX_PAST_STRIDE).contains(&self.past_stride) {
            return Err(format!(
                "train.net.past_stride must be between 1 and {MAX_PAST_STRIDE}, got {}",
                self.past_stride
            ));
        }
        if self.past_scans == 0 && self.past_stride != 1 {
            return Err(format!(
                "train.net.past_stride = {} needs train.net.past_scans > 0 (there are no earlier scans to space)",
                self.past_stride
            ));
        }
        for (name, v) in [
            ("obstacle", &self.obstacle),
            ("goal", &self.goal),
            ("trunk", &self.trunk),
            ("critic", &self.critic),
        ] {
            if v.is_empty() || v.contains(&0) {
                return Err(format!(
                    "train.net.{name} must be a non-empty list of positive sizes"
                ));
            }
            // Bounded before any network is built from them (a downloaded policy file
            // states its own sizes).
            if v.len() > MAX_DEPTH || v.iter().any(|w| *w > MAX_WIDTH) {
                return Err(format!(
                    "train.net.{name} = {v:?}: at most {MAX_DEPTH} layers of at most {MAX_WIDTH} units"
                ));
            }
        }
        let products = |v: &[usize]| v.windows(2).map(|w| w[0] * w[1]).sum::<usize>();
        let hidden = products(&self.obstacle)
            + products(&self.goal)
            + products(&self.trunk)
            + products(&self.critic)
            + (self.obstacle[self.obstacle.len() - 1] + self.goal[self.goal.len() - 1])
                * self.trunk[0];
        if hidden > MAX_HIDDEN_WEIGHTS {
            return Err(format!(
                "train.net: {hidden} weights between hidden layers, over the budget of {MAX_HIDDEN_WEIGHTS}"
            ));
        }
        if !(self.output_init.is_finite() && self.output_init >= 0.0) {
            return Err("train.net.output_init must be finite and >= 0".into());
        }
        // A normalised layer of one unit outputs act(0) for every sample, and passes back
        // no gradient: a critic that cannot learn, silently.
        if self.critic_norm == CriticNorm::Layer && self.critic.contains(&1) {
            return Err(
                "train.net.critic: with critic_norm = \"layer\" every hidden layer needs at least 2 units"
                    .into(),
            );
        }
        if self.critic_activation == linear::Act::Identity {
            return Err(
                "train.net.critic_activation must be relu, leaky_relu or tanh (identity would make the critic linear)"
                    .into(),
            );
        }
        Ok(())
    }
}

/// The arithmetic of the training products. `F32` is the paper's and byte-identical on every
/// x86-64 machine; `Bf16` multiplies on the CPU's matrix unit (AMX) with f32 accumulation,
/// keeping master weights, gradients, Adam moments and targets in f32.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    #[default]
    F32,
    Bf16,
}

impl Precision {
    pub fn is_f32(&self) -> bool {
        *self == Precision::F32
    }
}

impl std::fmt::Display for Precision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Precision::F32 => "f32",
            Precision::Bf16 => "bf16",
        })
    }
}

/// A named tensor inside a flat parameter buffer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Tensor {
    pub name: String,
    pub shape: Vec<usize>,
    pub offset: usize,
    pub len: usize,
}

fn tensors_of<'a>(layers: impl IntoIterator<Item = &'a linear::Linear>) -> Vec<Tensor> {
    layers
        .into_iter()
        .flat_map(|l| {
            [
                Tensor {
                    name: format!("{}.weight", l.name),
                    shape: vec![l.out, l.inp],
                    offset: l.offset,
                    len: l.out * l.inp,
                },
                Tensor {
                    name: format!("{}.bias", l.name),
                    shape: vec![l.out],
                    offset: l.offset + l.out * l.inp,
                    len: l.out,
                },
            ]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::linear::{Act, Linear};
    use super::mlp::{Mlp, MlpCache};
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    // A seed whose draws put no ReLU pre-activation within the finite-difference step of its
    // kink (seed 42 has one at -0.00016, where differences measure the kink, not the slope).
    fn rng() -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(7)
    }

    fn random(n: usize, r: &mut ChaCha8Rng) -> Vec<f32> {
        (0..n).map(|_| r.random_range(-1.0f32..1.0)).collect()
    }

    /// Central finite differences (in f64 around the f32 parameters) against `grad` for the
    /// scalar `loss`, over `indices`.
    fn check(
        label: &str,
        p: &mut [f32],
        grad: &[f32],
        indices: impl Iterator<Item = usize>,
        loss: &mut dyn FnMut(&[f32]) -> f64,
    ) {
        let h = 1e-3f32;
        let mut checked = 0;
        for i in indices {
            let orig = p[i];
            p[i] = orig + h;
            let up = loss(p);
            p[i] = orig - h;
            let down = loss(p);
            p[i] = orig;
            let num = (up - down) / (2.0 * f64::from(h));
            let ana = f64::from(grad[i]);
            assert!(
                (num - ana).abs() <= 2e-3 + 2e-2 * ana.abs().max(num.abs()),
                "{label}: param {i}: finite difference {num} vs backward {ana}"
            );
            checked += 1;
        }
        assert!(checked > 0);
    }

    #[test]
    fn linear_layer_gradients_for_each_activation() {
        for act in [Act::Relu, Act::LeakyRelu, Act::Tanh, Act::Identity] {
            let mut r = rng();
            let l = Linear {
                name: "l".into(),
                inp: 4,
                out: 3,
                offset: 0,
                act,
            };
            let mut p = vec![0.0; l.n_params()];
            l.init(&mut p, &mut r);
            let (batch, x, w) = (5, random(20, &mut r), random(15, &mut r));
            let mut y = vec![0.0; 15];
            l.forward(&p, &x, batch, &mut y);
            let mut dz = w.clone();
            l.activation_backward(&y, &mut dz);
            let mut g = vec![0.0; p.len()];
            let mut dx = vec![0.0; 20];
            l.backward(&p, Some(&mut g), &x, &dz, batch, Some(&mut dx));
            let loss = |p: &[f32], x: &[f32]| {
                let mut y = vec![0.0; 15];
                l.forward(p, x, batch, &mut y);
                y.iter().zip(&w).map(|(a, b)| f64::from(a * b)).sum::<f64>()
            };
            let xs = x.clone();
            check(
                &format!("{act:?} params"),
                &mut p.clone(),
                &g,
                0..l.n_params(),
                &mut |p| loss(p, &xs),
            );
            let pc = p.clone();
            check(
                &format!("{act:?} input"),
                &mut x.clone(),
                &dx,
                0..20,
                &mut |x| loss(&pc, x),
            );
        }
    }

    #[test]
    fn mlp_gradients() {
        let mut r = rng();
        let mut off = 0;
        let m = Mlp::new("m", 3, &[6, 5, 2], Act::Relu, Act::Tanh, &mut off);
        let mut p = vec![0.0; off];
        m.init(&mut p, &mut r, 0.0);
        let batch = 4;
        let x = random(12, &mut r);
        let w = random(8, &mut r);
        let mut c = MlpCache::new(&m, batch);
        m.forward(&p, &x, batch, &mut c);
        let mut g = vec![0.0; off];
        let mut dx = vec![0.0; 12];
        m.backward(&p, Some(&mut g), &x, &w, batch, &mut c, Some(&mut dx));
        let loss = |p: &[f32], x: &[f32]| {
            let mut c = MlpCache::new(&m, batch);
            m.forward(p, x, batch, &mut c);
            m.output(&c, batch)
                .iter()
                .zip(&w)
                .map(|(a, b)| f64::from(a * b))
                .sum::<f64>()
        };
        let xs = x.clone();
        check("mlp params", &mut p.clone(), &g, 0..off, &mut |p| {
            loss(p, &xs)
        });
        let pc = p.clone();
        check("mlp input", &mut x.clone(), &dx, 0..12, &mut |x| {
            loss(&pc, x)
        });
    }

    fn small() -> NetConfig {
        NetConfig {
            obstacle: vec![7, 5],
            goal: vec![4, 5],
            trunk: vec![6, 4],
            critic: vec![8, 6, 3],
            output_init: 0.0,
            ..NetConfig::default()
        }
    }

    fn observations(batch: usize, r: &mut ChaCha8Rng) -> Vec<f32> {
        (0..batch * 8)
            .map(|_| r.random_range(0.0f32..1.0))
            .collect()
    }

    /// An actor's parameters (initialised from `r`), a batch of 6 observations of its input
    /// length and loss weights w; its weight gradients for the loss Σ w·a + `extra(a)` are
    /// checked against finite differences, `extra` being what its backward adds itself.
    fn check_actor(
        name: &str,
        net: &ActorNet,
        r: &mut ChaCha8Rng,
        extra: &dyn Fn(&[f32]) -> f64,
    ) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        let mut p = vec![0.0; net.n_params];
        net.init(&mut p, r, 0.0);
        let batch = 6;
        let obs: Vec<f32> = (0..batch * net.obs_len())
            .map(|_| r.random_range(0.0f32..1.0))
            .collect();
        let w = random(batch, r);
        let mut c = net.cache(batch);
        net.forward(&p, &obs, batch, &mut c);
        let mut g = vec![0.0; net.n_params];
        net.backward(&p, &mut g, &w, batch, &mut c);
        let mut loss = |p: &[f32]| {
            let mut c = net.cache(batch);
            let a = net.forward(p, &obs, batch, &mut c);
            a.iter().zip(&w).map(|(a, b)| f64::from(a * b)).sum::<f64>() + extra(a)
        };
        check(name, &mut p.clone(), &g, 0..net.n_params, &mut loss);
        (p, obs, w)
    }

    #[test]
    fn actor_gradients_both_kinds() {
        for kind in [ActorKind::Hierarchical, ActorKind::Flat] {
            let net = ActorNet::new(kind, 5, &small());
            check_actor(&format!("{kind} actor"), &net, &mut rng(), &|_| 0.0);
        }
    }

    #[test]
    fn actors_reading_past_scans_have_their_gradients_and_read_every_scan() {
        let net_cfg = NetConfig {
            past_scans: 2,
            past_stride: 3,
            ..small()
        };
        for kind in [ActorKind::Hierarchical, ActorKind::Flat] {
            let net = ActorNet::new(kind, 5, &net_cfg);
            assert_eq!(net.obs_len(), 5 * 3 + 3);
            if kind == ActorKind::Hierarchical {
                // The obstacle module reads the three scans and the heading input.
                let (o, _) = net.modules.as_ref().unwrap();
                assert_eq!(o.inp(), 5 * 3 + 1);
            }
            let name = format!("{kind} actor, past scans");
            let (p, obs, _) = check_actor(&name, &net, &mut rng(), &|_| 0.0);
            // Each earlier scan moves the action (row 0's last beam of each).
            let n = net.obs_len();
            let mut c = net.cache(1);
            let a0 = net.forward(&p, &obs[..n], 1, &mut c)[0];
            for scan in 1..=2 {
                let mut moved = obs[..n].to_vec();
                moved[8 + scan * 5 - 1] += 0.5;
                let a = net.forward(&p, &moved, 1, &mut c)[0];
                assert!(a != a0, "{kind}: scan {scan} is not read");
            }
        }
    }

    #[test]
    fn the_pre_tanh_cost_has_its_gradient_and_pulls_a_saturated_actor_back() {
        let mut net = ActorNet::new(ActorKind::Hierarchical, 5, &small());
        // The cost 0.05 · mean max(|u| − free, 0)², u = atanh a, over the batch of 6: on every
        // u, and shifted by a free zone (0.5: this draw's |u| are all ~0.57, clear of its
        // edge, where a finite difference would straddle the kink; the zone's inside is
        // checked below, as no change at all).
        for free in [0.0, 0.5] {
            net.trunk = net.trunk.with_pre_tanh_cost(0.05, free as f32);
            let cost = |a: &[f32]| {
                let e = |a: f32| (f64::from(a).atanh().abs() - free).max(0.0).powi(2);
                0.05 * a.iter().map(|&a| e(a)).sum::<f64>() / a.len() as f64
            };
            let what = format!("actor with a pre-tanh cost free to {free}");
            let (p, obs, w) = check_actor(&what, &net, &mut rng(), &cost);
            let mut c = net.cache(w.len());
            let u: Vec<f64> = net
                .forward(&p, &obs, w.len(), &mut c)
                .iter()
                .map(|&a| f64::from(a).atanh().abs())
                .collect();
            assert!(u.iter().all(|&u| u > free + 0.05), "{u:?}");
        }
        // The cost alone (no gradient on the actions, a cost 20× larger): the free zone's
        // shift is the whole gradient here, not a small part of it.
        {
            let net = ActorNet {
                trunk: net.trunk.clone().with_pre_tanh_cost(1.0, 0.5),
                ..net.clone()
            };
            let mut r = rng();
            let mut p = vec![0.0; net.n_params];
            net.init(&mut p, &mut r, 0.0);
            let batch = 6;
            let obs: Vec<f32> = (0..batch * net.obs_len())
                .map(|_| r.random_range(0.0f32..1.0))
                .collect();
            let mut c = net.cache(batch);
            let mut g = vec![0.0; net.n_params];
            net.forward(&p, &obs, batch, &mut c);
            net.backward(&p, &mut g, &vec![0.0; batch], batch, &mut c);
            assert!(g.iter().any(|&x| x != 0.0));
            let mut loss = |p: &[f32]| {
                let mut c = net.cache(batch);
                let a = net.forward(p, &obs, batch, &mut c);
                let e = |a: f32| (f64::from(a).atanh().abs() - 0.5).max(0.0).powi(2);
                a.iter().map(|&a| e(a)).sum::<f64>() / batch as f64
            };
            check(
                "the pre-tanh cost alone, free to 0.5",
                &mut p,
                &g,
                0..net.n_params,
                &mut loss,
            );
        }
        net.trunk = net.trunk.with_pre_tanh_cost(0.05, 0.0);
        let (mut p, obs, w) = check_actor("actor with a pre-tanh cost", &net, &mut rng(), &|a| {
            0.05 * a.iter().map(|&a| f64::from(a).atanh().powi(2)).sum::<f64>() / a.len() as f64
        });

        // A cost free to |u| = 8 leaves an actor short of saturation exactly as without it.
        let batch = w.len();
        let mut c = net.cache(batch);
        let grads = |net: &ActorNet, p: &[f32], c: &mut ActorCache| {
            let mut g = vec![0.0; net.n_params];
            net.forward(p, &obs, batch, c);
            net.backward(p, &mut g, &w, batch, c);
            g
        };
        let (cost, free) = (net.trunk.pre_tanh_cost, net.trunk.pre_tanh_free);
        net.trunk.pre_tanh_cost = 0.0;
        let plain = grads(&net, &p, &mut c);
        net.trunk.pre_tanh_cost = cost;
        net.trunk.pre_tanh_free = 8.0;
        assert_eq!(grads(&net, &p, &mut c), plain);
        net.trunk.pre_tanh_free = free;

        // Saturated (the output bias at 30: every action rounds to 1, tanh' is 0): no loss
        // gradient on the actions reaches a weight, but the cost still lowers the bias, free
        // zone or not (a saturated u reads as 8.3).
        let bias = {
            let last = net.trunk.layers.last().unwrap();
            last.offset + last.inp * last.out
        };
        p[bias] = 30.0;
        assert!(
            net.forward(&p, &obs, batch, &mut c)
                .iter()
                .all(|&a| a == 1.0)
        );
        for (cost, free, pulled) in [(0.0, 0.0, false), (0.05, 0.0, true), (0.05, 8.0, true)] {
            net.trunk.pre_tanh_cost = cost;
            net.trunk.pre_tanh_free = free;
            let g = grads(&net, &p, &mut c);
            assert_eq!(
                g[bias] > 0.0,
                pulled,
                "cost {cost}, free {free}: {}",
                g[bias]
            );
            assert_eq!(
                g.iter().any(|&x| x != 0.0),
                pulled,
                "cost {cost}, free {free}"
            );
        }
    }

    /// The critic variants the gradient checks go over: hidden activation, normalisation,
    /// outputs (2: Q and the auxiliary head).
    const CRITICS: [(Act, CriticNorm, usize); 4] = [
        (Act::Relu, CriticNorm::None, 1),
        (Act::LeakyRelu, CriticNorm::None, 1),
        (Act::Relu, CriticNorm::Layer, 1),
        (Act::Relu, CriticNorm::None, 2),
    ];

    /// A small critic with the given hidden activation, normalisation and outputs, its
    /// parameters, and a batch of observations, actions and loss weights (one per output).
    fn critic_case(
        (activation, norm, outputs): (Act, CriticNorm, usize),
    ) -> (CriticNet, Vec<f32>, usize, Vec<f32>, Vec<f32>, Vec<f32>) {
        let mut r = rng();
        let net = CriticNet::new(
            8,
            &NetConfig {
                critic_activation: activation,
                critic_norm: norm,
                ..small()
            },
            outputs,
        );
        let mut p = vec![0.0; net.n_params];
        net.init(&mut p, &mut r, 0.0);
        let batch = 6;
        let obs = observations(batch, &mut r);
        let act = random(batch, &mut r);
        let w = random(batch * outputs, &mut r);
        (net, p, batch, obs, act, w)
    }

    #[test]
    fn critic_gradients_weights_and_action() {
        for variant in CRITICS {
            let (net, p, batch, obs, act, w) = critic_case(variant);
            let mut c = net.cache(batch);
            net.forward(&p, &obs, &act, batch, &mut c);
            let mut g = vec![0.0; net.n_params];
            net.backward_weights(&p, &mut g, &w, batch, &mut c);
            let mut da = vec![0.0; batch];
            net.forward(&p, &obs, &act, batch, &mut c);
            net.backward_action(&p, &w, batch, &mut c, &mut da);
            let loss = |p: &[f32], act: &[f32]| {
                let mut c = net.cache(batch);
                let q = net.forward(p, &obs, act, batch, &mut c);
                q.iter().zip(&w).map(|(a, b)| f64::from(a * b)).sum::<f64>()
            };
            let acts = act.clone();
            check(
                &format!("critic weights ({variant:?})"),
                &mut p.clone(),
                &g,
                0..net.n_params,
                &mut |p| loss(p, &acts),
            );
            let pc = p.clone();
            check(
                &format!("critic action ({variant:?})"),
                &mut act.clone(),
                &da,
                0..batch,
                &mut |a| loss(&pc, a),
            );
        }
    }

    /// The bf16 backward against central differences of the exact (f32) loss. Every
    /// product's operands are rounded to bf16 (relative error ≤ 2⁻⁹ each, random in sign),
    /// so a gradient through L layers carries a relative error of order √(2L)·2⁻⁹ < 1 %
    /// for these nets (measured: 0.02–0.43 %). Compared as vectors (error norm / gradient
    /// norm ≤ 2 %), since one element can sit in a cancellation where its own relative
    /// error means nothing; a wrong layout or a missing term is off by tens of percent.
    fn check_bf16(label: &str, p: &mut [f32], grad: &[f32], loss: &mut dyn FnMut(&[f32]) -> f64) {
        let h = 1e-3f32;
        let (mut err, mut norm) = (0.0f64, 0.0f64);
        for i in 0..grad.len() {
            let orig = p[i];
            p[i] = orig + h;
            let up = loss(p);
            p[i] = orig - h;
            let down = loss(p);
            p[i] = orig;
            let num = (up - down) / (2.0 * f64::from(h));
            err += (num - f64::from(grad[i])).powi(2);
            norm += num * num;
        }
        let rel = (err / norm).sqrt();
        eprintln!("{label}: relative error {rel:.4}");
        assert!(norm > 0.0 && rel <= 0.02, "{label}: relative error {rel}");
    }

    #[test]
    fn bf16_actor_and_critic_gradients() {
        if !crate::nn::amx::available_for_tests() {
            return;
        }
        for kind in [ActorKind::Hierarchical, ActorKind::Flat] {
            let mut r = rng();
            let net = ActorNet::new(kind, 5, &small());
            let mut p = vec![0.0; net.n_params];
            net.init(&mut p, &mut r, 0.0);
            let batch = 6;
            let obs = observations(batch, &mut r);
            let w = random(batch, &mut r);
            let mut c = net.cache_with(batch, Some(bf16::Role::Train));
            let w16 = net.w16(&p, true);
            net.forward_with(&p, Some(&w16), &obs, batch, &mut c);
            let mut g = vec![0.0; net.n_params];
            net.backward_with(&p, Some(&w16), &mut g, &w, batch, &mut c);
            let mut loss = |p: &[f32]| {
                let mut c = net.cache(batch);
                let a = net.forward(p, &obs, batch, &mut c);
                a.iter().zip(&w).map(|(a, b)| f64::from(a * b)).sum::<f64>()
            };
            check_bf16(&format!("{kind} actor (bf16)"), &mut p, &g, &mut loss);
        }
        for variant in CRITICS {
            let (net, p, batch, obs, act, w) = critic_case(variant);
            let w16 = net.w16(&p, true);
            let mut c = net.cache_with(batch, Some(bf16::Role::Train));
            net.forward_with(&p, Some(&w16), &obs, &act, batch, &mut c);
            let mut g = vec![0.0; net.n_params];
            net.backward_weights_with(&p, Some(&w16), &mut g, &w, batch, &mut c);
            let mut da = vec![0.0; batch];
            net.forward_with(&p, Some(&w16), &obs, &act, batch, &mut c);
            net.backward_action_with(&p, Some(&w16), &w, batch, &mut c, &mut da);
            let loss = |p: &[f32], act: &[f32]| {
                let mut c = net.cache(batch);
                let q = net.forward(p, &obs, act, batch, &mut c);
                q.iter().zip(&w).map(|(a, b)| f64::from(a * b)).sum::<f64>()
            };
            let acts = act.clone();
            check_bf16(
                &format!("critic weights (bf16, {variant:?})"),
                &mut p.clone(),
                &g,
                &mut |p| loss(p, &acts),
            );
            let pc = p.clone();
            check_bf16(
                &format!("critic action (bf16, {variant:?})"),
                &mut act.clone(),
                &da,
                &mut |a| loss(&pc, a),
            );
        }
    }

    #[test]
    fn paper_sizes_and_names() {
        let cfg = NetConfig::default();
        let h = ActorNet::new(ActorKind::Hierarchical, 20, &cfg);
        assert_eq!(h.n_params, 514_301);
        let names: Vec<String> = h.tensors().into_iter().map(|t| t.name).collect();
        assert_eq!(names[0], "actor.obstacle.0.weight");
        assert!(names.contains(&"actor.goal.1.bias".to_string()));
        assert_eq!(names.last().unwrap(), "actor.trunk.5.bias");
        let t = h.tensors();
        assert_eq!(t[0].shape, vec![300, 21]);
        assert_eq!(
            t.iter()
                .find(|t| t.name == "actor.goal.0.weight")
                .unwrap()
                .shape,
            vec![200, 3]
        );
        assert_eq!(
            t.iter()
                .find(|t| t.name == "actor.trunk.0.weight")
                .unwrap()
                .shape,
            vec![300, 300]
        );
        let c = CriticNet::new(23, &cfg, 1);
        assert_eq!(c.n_params, 732_721);
        let ct = c.tensors();
        assert_eq!(ct[0].shape, vec![300, 25]);
        assert_eq!(ct.last().unwrap().name, "critic.trunk.7.bias");
        let f = ActorNet::new(ActorKind::Flat, 20, &cfg);
        assert_eq!(f.tensors()[0].shape, vec![300, 23]);
        assert_eq!(f.tensors().last().unwrap().name, "actor.trunk.5.bias");
        // Tensors tile the buffer exactly.
        let total: usize = h.tensors().iter().map(|t| t.len).sum();
        assert_eq!(total, h.n_params);
    }
}
