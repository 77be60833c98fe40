//! The critic (§2.3, Fig. 3): [ranges, dx, dy, heading, action, constant 1] through seven
//! ReLU layers (or leaky ones: `NetConfig::critic_activation`; layer-normalised ones:
//! `NetConfig::critic_norm`) to a linear Q value, and with `outputs` 2 a second linear
//! output beside it: the auxiliary head `train.ddpg.aux_clearance` trains (`rl::ddpg`).

use super::adam::Coef;
use super::bf16::{LayerStep, NetParams, NetW16, Role};
use super::linear::{Act, Linear};
use super::mlp::{Mlp, MlpCache};
use super::{CriticNorm, NetConfig, Tensor, tensors_of};

#[derive(Debug, Clone, PartialEq)]
pub struct CriticNet {
    pub obs_len: usize,
    /// Values per sample: Q first, then any auxiliary outputs (1 or 2).
    pub outputs: usize,
    pub trunk: Mlp,
    pub n_params: usize,
}

#[derive(Debug, Clone)]
pub struct CriticCache {
    input: Vec<f32>,
    dinput: Vec<f32>,
    trunk: MlpCache,
}

impl CriticNet {
    /// A critic of `outputs` values per sample (1: Q alone, the paper's).
    pub fn new(obs_len: usize, net: &NetConfig, outputs: usize) -> CriticNet {
        assert!((1..=2).contains(&outputs), "a critic has 1 or 2 outputs");
        let mut sizes = net.critic.clone();
        sizes.push(outputs);
        let mut off = 0;
        let trunk = Mlp::new(
            "critic.trunk",
            obs_len + 2,
            &sizes,
            net.critic_activation,
            Act::Identity,
            &mut off,
        );
        let trunk = match net.critic_norm {
            CriticNorm::None => trunk,
            CriticNorm::Layer => trunk.normalised(),
        };
        CriticNet {
            obs_len,
            outputs,
            trunk,
            n_params: off,
        }
    }

    pub fn cache(&self, max_batch: usize) -> CriticCache {
        self.cache_with(max_batch, None)
    }

    /// A cache with bf16 operands too, for the given role.
    pub fn cache_with(&self, max_batch: usize, bf16: Option<Role>) -> CriticCache {
        let w = self.obs_len + 2;
        CriticCache {
            input: vec![0.0; w * max_batch],
            dinput: vec![0.0; w * max_batch],
            trunk: match bf16 {
                None => MlpCache::new(&self.trunk, max_batch),
                Some(role) => MlpCache::new_bf16(&self.trunk, max_batch, role),
            },
        }
    }

    pub fn layers(&self) -> impl Iterator<Item = &Linear> {
        self.trunk.layers.iter()
    }

    /// bf16 copies of the weights (`with_pi` when they will be backpropagated through).
    pub fn w16(&self, p: &[f32], with_pi: bool) -> NetW16 {
        let mut w = NetW16::new(self.layers(), with_pi);
        w.pack_all(self.layers(), p);
        w
    }

    /// PyTorch's default initialisation; the Q output layer uniform in ±`output_bound` when
    /// it is positive (see `NetConfig::output_init`).
    pub fn init(&self, p: &mut [f32], rng: &mut impl rand::Rng, output_bound: f32) {
        self.trunk.init(p, rng, output_bound);
    }

    /// The outputs (batch × `outputs`, a sample's Q first) of `batch` observations and
    /// actions.
    pub fn forward<'c>(
        &self,
        p: &[f32],
        obs: &[f32],
        act: &[f32],
        batch: usize,
        c: &'c mut CriticCache,
    ) -> &'c [f32] {
        self.forward_with(p, None, obs, act, batch, c)
    }

    /// `forward`, on the matrix unit when `w16` holds the weights' bf16 copies.
    pub fn forward_with<'c>(
        &self,
        p: &[f32],
        w16: Option<&NetW16>,
        obs: &[f32],
        act: &[f32],
        batch: usize,
        c: &'c mut CriticCache,
    ) -> &'c [f32] {
        let (n, w) = (self.obs_len, self.obs_len + 2);
        for r in 0..batch {
            let row = &mut c.input[r * w..(r + 1) * w];
            row[..n].copy_from_slice(&obs[r * n..(r + 1) * n]);
            row[n] = act[r];
            row[n + 1] = 1.0;
        }
        let w16 = w16.map(|w| &w.layers[..]);
        self.trunk
            .forward_with(p, w16, &c.input, batch, &mut c.trunk);
        self.trunk.output(&c.trunk, batch)
    }

    /// Weight gradients into `g` for the gradient `dq` of the last forward's outputs
    /// (batch × `outputs`).
    pub fn backward_weights(
        &self,
        p: &[f32],
        g: &mut [f32],
        dq: &[f32],
        batch: usize,
        c: &mut CriticCache,
    ) {
        self.backward_weights_with(p, None, g, dq, batch, c);
    }

    /// `backward_weights` on the matrix unit when `w16` is given.
    pub fn backward_weights_with(
        &self,
        p: &[f32],
        w16: Option<&NetW16>,
        g: &mut [f32],
        dq: &[f32],
        batch: usize,
        c: &mut CriticCache,
    ) {
        let w16 = w16.map(|w| &w.layers[..]);
        self.trunk
            .backward_with(p, w16, Some(g), &c.input, dq, batch, &mut c.trunk, None);
    }

    /// The bf16 weight backward with the optimiser step fused in, layer by layer (see
    /// `Mlp::backward_step`).
    pub fn backward_weights_step(
        &self,
        w16: &mut NetW16,
        dq: &[f32],
        batch: usize,
        c: &mut CriticCache,
        step: &mut LayerStep,
    ) {
        self.trunk
            .backward_step(&mut w16.layers, 0, dq, batch, &mut c.trunk, None, step);
    }

    /// The length of the strided gradient buffer `backward_weights_step_parallel` takes.
    pub fn strided_grad_len(&self) -> usize {
        self.layers().map(super::bf16::strided_len).sum()
    }

    /// `backward_weights_step` for two threads, the layers' steps offered to the idle one
    /// (`Mlp::backward_step_parallel`); gradients go through `g` (`strided_grad_len`).
    #[allow(clippy::too_many_arguments)]
    pub fn backward_weights_step_parallel(
        &self,
        w16: &mut NetW16,
        dq: &[f32],
        batch: usize,
        c: &mut CriticCache,
        g: &mut [f32],
        net: NetParams,
        coef: &Coef,
    ) {
        self.trunk
            .backward_step_parallel(&mut w16.layers, dq, batch, &mut c.trunk, g, net, coef);
    }

    /// The gradient of Σ dq·outputs w.r.t. each sample's action into `da` (batch × 1) for the
    /// last forward, touching no weight gradient: the actor step of eq. 3 must leave the
    /// critic as it is (it passes dq 0 for an auxiliary output).
    pub fn backward_action(
        &self,
        p: &[f32],
        dq: &[f32],
        batch: usize,
        c: &mut CriticCache,
        da: &mut [f32],
    ) {
        self.backward_action_with(p, None, dq, batch, c, da);
    }

    /// `backward_action` on the matrix unit when `w16` is given.
    pub fn backward_action_with(
        &self,
        p: &[f32],
        w16: Option<&NetW16>,
        dq: &[f32],
        batch: usize,
        c: &mut CriticCache,
        da: &mut [f32],
    ) {
        let w = self.obs_len + 2;
        self.trunk.backward_with(
            p,
            w16.map(|w| &w.layers[..]),
            None,
            &c.input,
            dq,
            batch,
            &mut c.trunk,
            Some(&mut c.dinput),
        );
        for (r, d) in da[..batch].iter_mut().enumerate() {
            *d = c.dinput[r * w + self.obs_len];
        }
    }

    pub fn tensors(&self) -> Vec<Tensor> {
        tensors_of(self.trunk.layers.iter())
    }
}
