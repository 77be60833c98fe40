//! The actors (§2.3, Fig. 2). Hierarchical: an obstacle module on [ranges, heading] and a goal
//! module on [dx, dy, heading], their outputs concatenated into a shared trunk that ends in
//! one tanh unit. Flat ("original network"): the whole observation straight into the trunk.
//! With `past_scans` earlier scans after the observation (`crate::memory`), the obstacle
//! module reads them beside the current ranges; the goal module reads the target alone.

use super::bf16::{LayerStep, LayerW16, NetW16, Role};
use super::linear::{Act, Linear};
use super::mlp::{Mlp, MlpCache};
use super::{NetConfig, Tensor, tensors_of};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ActorKind {
    Flat,
    Hierarchical,
}

impl std::fmt::Display for ActorKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ActorKind::Flat => "flat",
            ActorKind::Hierarchical => "hierarchical",
        })
    }
}

/// Splits the trunk's input gradient `dconcat` (batch × (obstacle + goal outputs)) back
/// into the two modules' output gradients, written into `buf` (the forward's `concat`,
/// no longer needed).
fn split_concat<'b>(
    buf: &'b mut [f32],
    dconcat: &[f32],
    om: &Mlp,
    gm: &Mlp,
    batch: usize,
) -> (&'b mut [f32], &'b mut [f32]) {
    let (wo, wg) = (om.out(), gm.out());
    let (dobst, dgoal) = buf[..batch * (wo + wg)].split_at_mut(batch * wo);
    for r in 0..batch {
        let row = &dconcat[r * (wo + wg)..(r + 1) * (wo + wg)];
        dobst[r * wo..(r + 1) * wo].copy_from_slice(&row[..wo]);
        dgoal[r * wg..(r + 1) * wg].copy_from_slice(&row[wo..]);
    }
    (dobst, dgoal)
}

#[derive(Debug, Clone, PartialEq)]
pub struct ActorNet {
    pub kind: ActorKind,
    pub beams: usize,
    /// Earlier scans after the observation in each input row, and the steps between them
    /// (which the network never reads, but whoever builds its input must: `crate::memory`).
    pub past_scans: usize,
    pub past_stride: usize,
    /// Hierarchical only: (obstacle module, goal module).
    pub modules: Option<(Mlp, Mlp)>,
    pub trunk: Mlp,
    pub n_params: usize,
}

#[derive(Debug, Clone)]
pub struct ActorCache {
    input: Vec<f32>,
    obstacle_in: Vec<f32>,
    goal_in: Vec<f32>,
    concat: Vec<f32>,
    dconcat: Vec<f32>,
    modules: Option<(MlpCache, MlpCache)>,
    trunk: MlpCache,
}

impl ActorNet {
    pub fn new(kind: ActorKind, beams: usize, net: &NetConfig) -> ActorNet {
        let mut off = 0;
        let obs_len = net.input_len(beams);
        let scans = net.scan_len(beams);
        let mut trunk_sizes = net.trunk.clone();
        trunk_sizes.push(1);
        let (modules, trunk_in) = match kind {
            ActorKind::Flat => (None, obs_len),
            ActorKind::Hierarchical => {
                let o = Mlp::new(
                    "actor.obstacle",
                    scans + 1,
                    &net.obstacle,
                    Act::Relu,
                    Act::Relu,
                    &mut off,
                );
                let g = Mlp::new("actor.goal", 3, &net.goal, Act::Relu, Act::Relu, &mut off);
                let n = o.out() + g.out();
                (Some((o, g)), n)
            }
        };
        let trunk = Mlp::new(
            "actor.trunk",
            trunk_in,
            &trunk_sizes,
            Act::Relu,
            Act::Tanh,
            &mut off,
        );
        ActorNet {
            kind,
            beams,
            past_scans: net.past_scans,
            past_stride: net.past_stride,
            modules,
            trunk,
            n_params: off,
        }
    }

    /// Floats in one input row: the observation, then the earlier scans.
    pub fn obs_len(&self) -> usize {
        self.beams * (1 + self.past_scans) + 3
    }

    pub fn cache(&self, max_batch: usize) -> ActorCache {
        self.cache_with(max_batch, None)
    }

    /// A cache with bf16 operands too, for `forward_with` and `backward_with` on bf16
    /// weights in the given role.
    pub fn cache_with(&self, max_batch: usize, bf16: Option<Role>) -> ActorCache {
        let mlp_cache = |m: &Mlp| match bf16 {
            None => MlpCache::new(m, max_batch),
            Some(role) => MlpCache::new_bf16(m, max_batch, role),
        };
        let (ob, gb, cb) = match &self.modules {
            Some((o, g)) => (o.inp(), g.inp(), o.out() + g.out()),
            None => (0, 0, 0),
        };
        ActorCache {
            input: vec![0.0; self.obs_len() * max_batch],
            obstacle_in: vec![0.0; ob * max_batch],
            goal_in: vec![0.0; gb * max_batch],
            concat: vec![0.0; cb * max_batch],
            dconcat: vec![0.0; cb * max_batch],
            modules: self
                .modules
                .as_ref()
                .map(|(o, g)| (mlp_cache(o), mlp_cache(g))),
            trunk: mlp_cache(&self.trunk),
        }
    }

    /// Every layer in parameter order (the order of `tensors` and of `NetW16`).
    pub fn layers(&self) -> impl Iterator<Item = &Linear> {
        let mods = self
            .modules
            .iter()
            .flat_map(|(o, g)| o.layers.iter().chain(&g.layers));
        mods.chain(&self.trunk.layers)
    }

    /// bf16 copies of the weights (`with_pi` when they will be backpropagated through).
    pub fn w16(&self, p: &[f32], with_pi: bool) -> NetW16 {
        let mut w = NetW16::new(self.layers(), with_pi);
        w.pack_all(self.layers(), p);
        w
    }

    /// Layers in the (obstacle, goal) modules: where each part starts in parameter order.
    fn module_lens(&self) -> (usize, usize) {
        self.modules
            .as_ref()
            .map_or((0, 0), |(o, g)| (o.layers.len(), g.layers.len()))
    }

    /// The bf16 weights, if any, of (obstacle module, goal module, trunk).
    #[allow(clippy::type_complexity)]
    fn split<'w>(
        &self,
        w16: Option<&'w NetW16>,
    ) -> (
        Option<&'w [LayerW16]>,
        Option<&'w [LayerW16]>,
        Option<&'w [LayerW16]>,
    ) {
        let Some(w) = w16 else {
            return (None, None, None);
        };
        let (no, ng) = self.module_lens();
        let (o, rest) = w.layers.split_at(no);
        let (g, t) = rest.split_at(ng);
        (Some(o), Some(g), Some(t))
    }

    /// PyTorch's default initialisation; the tanh output layer uniform in ±`output_bound`
    /// when it is positive (see `NetConfig::output_init`).
    pub fn init(&self, p: &mut [f32], rng: &mut impl rand::Rng, output_bound: f32) {
        if let Some((o, g)) = &self.modules {
            o.init(p, rng, 0.0);
            g.init(p, rng, 0.0);
        }
        self.trunk.init(p, rng, output_bound);
    }

    /// Actions in [-1, 1] (batch × 1) for `batch` observations (batch × obs_len, row-major).
    pub fn forward<'c>(
        &self,
        p: &[f32],
        obs: &[f32],
        batch: usize,
        c: &'c mut ActorCache,
    ) -> &'c [f32] {
        self.forward_with(p, None, obs, batch, c)
    }

    /// `forward`, on the matrix unit when `w16` holds the weights' bf16 copies.
    pub fn forward_with<'c>(
        &self,
        p: &[f32],
        w16: Option<&NetW16>,
        obs: &[f32],
        batch: usize,
        c: &'c mut ActorCache,
    ) -> &'c [f32] {
        let (w_obst, w_goal, w_trunk) = self.split(w16);
        let n = self.obs_len();
        let b = self.beams;
        c.input[..batch * n].copy_from_slice(&obs[..batch * n]);
        match &self.modules {
            None => self
                .trunk
                .forward_with(p, w_trunk, &c.input, batch, &mut c.trunk),
            Some((om, gm)) => {
                let (oc, gc) = c.modules.as_mut().expect("hierarchical cache");
                // Obstacle module: [ranges, earlier scans, heading (or the bearing's sine)].
                let w = n - 2;
                for (r, row) in c.input[..batch * n].chunks_exact(n).enumerate() {
                    let o = &mut c.obstacle_in[r * w..(r + 1) * w];
                    o[..b].copy_from_slice(&row[..b]);
                    o[b..w - 1].copy_from_slice(&row[b + 3..]);
                    o[w - 1] = row[b + 2];
                    c.goal_in[r * 3..r * 3 + 3].copy_from_slice(&row[b..b + 3]);
                }
                om.forward_with(p, w_obst, &c.obstacle_in, batch, oc);
                gm.forward_with(p, w_goal, &c.goal_in, batch, gc);
                let (wo, wg) = (om.out(), gm.out());
                let (yo, yg) = (om.output(oc, batch), gm.output(gc, batch));
                for r in 0..batch {
                    let row = &mut c.concat[r * (wo + wg)..(r + 1) * (wo + wg)];
                    row[..wo].copy_from_slice(&yo[r * wo..(r + 1) * wo]);
                    row[wo..].copy_from_slice(&yg[r * wg..(r + 1) * wg]);
                }
                self.trunk
                    .forward_with(p, w_trunk, &c.concat, batch, &mut c.trunk);
            }
        }
        self.trunk.output(&c.trunk, batch)
    }

    /// Weight gradients into `g` for the gradient `da` (batch × 1) of the last forward's
    /// actions. The observation's own gradient is never needed.
    pub fn backward(&self, p: &[f32], g: &mut [f32], da: &[f32], batch: usize, c: &mut ActorCache) {
        self.backward_with(p, None, g, da, batch, c);
    }

    /// `backward`, on the matrix unit when `w16` holds the weights' bf16 copies (the last
    /// forward must have used them too).
    pub fn backward_with(
        &self,
        p: &[f32],
        w16: Option<&NetW16>,
        g: &mut [f32],
        da: &[f32],
        batch: usize,
        c: &mut ActorCache,
    ) {
        let (w_obst, w_goal, w_trunk) = self.split(w16);
        match &self.modules {
            None => self.trunk.backward_with(
                p,
                w_trunk,
                Some(g),
                &c.input,
                da,
                batch,
                &mut c.trunk,
                None,
            ),
            Some((om, gm)) => {
                self.trunk.backward_with(
                    p,
                    w_trunk,
                    Some(&mut *g),
                    &c.concat,
                    da,
                    batch,
                    &mut c.trunk,
                    Some(&mut c.dconcat),
                );
                let (oc, gc) = c.modules.as_mut().expect("hierarchical cache");
                let (dobst, dgoal) = split_concat(&mut c.concat, &c.dconcat, om, gm, batch);
                om.backward_with(
                    p,
                    w_obst,
                    Some(&mut *g),
                    &c.obstacle_in,
                    dobst,
                    batch,
                    oc,
                    None,
                );
                gm.backward_with(p, w_goal, Some(g), &c.goal_in, dgoal, batch, gc, None);
            }
        }
    }

    /// The bf16 backward with the optimiser step fused in, layer by layer (see
    /// `Mlp::backward_step`); `step` gets each layer's index in parameter order.
    pub fn backward_step(
        &self,
        w16: &mut NetW16,
        da: &[f32],
        batch: usize,
        c: &mut ActorCache,
        step: &mut LayerStep,
    ) {
        let (no, ng) = self.module_lens();
        let (w_obst, rest) = w16.layers.split_at_mut(no);
        let (w_goal, w_trunk) = rest.split_at_mut(ng);
        match &self.modules {
            None => self
                .trunk
                .backward_step(w_trunk, 0, da, batch, &mut c.trunk, None, step),
            Some((om, gm)) => {
                let base = no + ng;
                self.trunk.backward_step(
                    w_trunk,
                    base,
                    da,
                    batch,
                    &mut c.trunk,
                    Some(&mut c.dconcat),
                    step,
                );
                let (oc, gc) = c.modules.as_mut().expect("hierarchical cache");
                let (dobst, dgoal) = split_concat(&mut c.concat, &c.dconcat, om, gm, batch);
                om.backward_step(w_obst, 0, dobst, batch, oc, None, step);
                gm.backward_step(w_goal, no, dgoal, batch, gc, None, step);
            }
        }
    }

    pub fn tensors(&self) -> Vec<Tensor> {
        tensors_of(self.layers())
    }
}
