//! A chain of dense layers and the activations a batch leaves behind for backward.

use super::adam::Coef;
use super::bf16::{self, Cache16, GradOut, LayerGrad, LayerStep, LayerW16, NetParams, Role};
use super::linear::{Act, Linear};
use super::norm;

/// A cache's bf16 operands, which a forward or backward with bf16 weights needs.
fn bf16_cache(c16: &mut Option<Cache16>) -> &mut Cache16 {
    c16.as_mut().expect("a bf16 cache for bf16 weights")
}

#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    pub layers: Vec<Linear>,
    /// `Some(act)`: every hidden layer is layer-normalised (`nn::norm`) before its
    /// activation `act`; those layers are then affine (`Act::Identity`) themselves.
    pub norm: Option<Act>,
    /// A cost `c · u²` on each sample's output pre-activation `u` (a tanh output layer only),
    /// added to that layer's gradient by every backward (`with_pre_tanh_cost`).
    pub pre_tanh_cost: f32,
    /// The |u| below which that cost is 0 (`c · mean max(|u| − free, 0)²`): 0 costs every u.
    pub pre_tanh_free: f32,
}

/// Per-layer outputs and their gradients, sized once for the largest batch.
#[derive(Debug, Clone)]
pub struct MlpCache {
    y: Vec<Vec<f32>>,
    d: Vec<Vec<f32>>,
    /// A normalised layer's x̂ (batch × out) and 1/σ (one per sample); empty elsewhere.
    xhat: Vec<Vec<f32>>,
    rstd: Vec<Vec<f32>>,
    max_batch: usize,
    /// The bf16 operands, for networks run on the matrix unit.
    c16: Option<Cache16>,
}

impl MlpCache {
    pub fn new(mlp: &Mlp, max_batch: usize) -> MlpCache {
        let bufs = || {
            mlp.layers
                .iter()
                .map(|l| vec![0.0; l.out * max_batch])
                .collect()
        };
        // x̂ and 1/σ only where a layer is normalised.
        let normed =
            |i: usize, len: usize| vec![0.0; if mlp.normed(i).is_some() { len } else { 0 }];
        let layers = 0..mlp.layers.len();
        MlpCache {
            y: bufs(),
            d: bufs(),
            xhat: layers
                .clone()
                .map(|i| normed(i, mlp.layers[i].out * max_batch))
                .collect(),
            rstd: layers.map(|i| normed(i, max_batch)).collect(),
            max_batch,
            c16: None,
        }
    }

    /// A cache that also holds the bf16 operands for the given role.
    pub fn new_bf16(mlp: &Mlp, max_batch: usize, role: Role) -> MlpCache {
        MlpCache {
            c16: Some(Cache16::new(&mlp.layers, max_batch, role)),
            ..MlpCache::new(mlp, max_batch)
        }
    }
}

impl Mlp {
    /// Layers `PREFIX.0`, `PREFIX.1`, … of the given output sizes, all with `hidden`
    /// activation except the last, which gets `last`. Parameters are laid out from `*offset`
    /// on, which advances past them.
    pub fn new(
        prefix: &str,
        inp: usize,
        sizes: &[usize],
        hidden: Act,
        last: Act,
        offset: &mut usize,
    ) -> Mlp {
        let mut layers = Vec::with_capacity(sizes.len());
        let mut i = inp;
        for (k, &o) in sizes.iter().enumerate() {
            let l = Linear {
                name: format!("{prefix}.{k}"),
                inp: i,
                out: o,
                offset: *offset,
                act: if k + 1 == sizes.len() { last } else { hidden },
            };
            *offset += l.n_params();
            layers.push(l);
            i = o;
        }
        Mlp {
            layers,
            norm: None,
            pre_tanh_cost: 0.0,
            pre_tanh_free: 0.0,
        }
    }

    /// This chain with every hidden layer layer-normalised before its activation: the
    /// hidden layers become affine, and their activation follows the normalisation.
    pub fn normalised(mut self) -> Mlp {
        let n = self.layers.len();
        if n > 1 {
            self.norm = Some(self.layers[0].act);
            self.layers[..n - 1]
                .iter_mut()
                .for_each(|l| l.act = Act::Identity);
        }
        self
    }

    /// The activation that follows layer `i`'s normalisation, if it is normalised.
    fn normed(&self, i: usize) -> Option<Act> {
        self.norm.filter(|_| i + 1 < self.layers.len())
    }

    /// Normalises and activates layer `i`'s affine output in `c.y[i]`.
    fn norm_forward(&self, i: usize, c: &mut MlpCache, batch: usize) {
        if let Some(act) = self.normed(i) {
            let n = self.layers[i].out;
            let y = &mut c.y[i][..batch * n];
            norm::forward(y, n, act, &mut c.xhat[i], &mut c.rstd[i]);
        }
    }

    /// Turns `c.d[i]`, the gradient w.r.t. layer `i`'s output, into the gradient w.r.t.
    /// its pre-activation (through the normalisation too, where there is one).
    /// This network with the cost `c · mean max(|u| − free, 0)²` on its tanh output's
    /// pre-activations `u` added to every backward's loss (a batch of N samples, `free` 0:
    /// `2 c u / N` on each `u`). With `free` > 0 only an output near ±1 pays, where tanh'
    /// vanishes (`free` 3: |a| past 0.995), so the hard turns below it stay free.
    pub fn with_pre_tanh_cost(mut self, c: f32, free: f32) -> Mlp {
        assert_eq!(self.layers.last().map(|l| l.act), Some(Act::Tanh));
        self.pre_tanh_cost = c;
        self.pre_tanh_free = free;
        self
    }

    fn pre_activation_grad(&self, i: usize, c: &mut MlpCache, batch: usize) {
        let l = &self.layers[i];
        let len = batch * l.out;
        l.activation_backward(&c.y[i][..len], &mut c.d[i][..len]);
        if self.pre_tanh_cost > 0.0 && i + 1 == self.layers.len() {
            // u from y = tanh u. A y that rounds to ±1 (|u| past ~9, where tanh' is 0 in f32
            // and no gradient of the loss reaches the actor again) reads as |u| = 8.3, so the
            // cost still pulls it back.
            let k = 2.0 * self.pre_tanh_cost / batch as f32;
            let edge = 1.0 - f32::EPSILON;
            let free = self.pre_tanh_free;
            for (d, &y) in c.d[i][..len].iter_mut().zip(&c.y[i][..len]) {
                let u = y.clamp(-edge, edge).atanh();
                if free == 0.0 {
                    *d += k * u;
                } else if u.abs() > free {
                    *d += k * (u.abs() - free).copysign(u);
                }
            }
        }
        if let Some(act) = self.normed(i) {
            let (y, d) = (&c.y[i][..len], &mut c.d[i][..len]);
            norm::backward(act, y, &c.xhat[i][..len], &c.rstd[i], l.out, d);
        }
    }

    pub fn inp(&self) -> usize {
        self.layers[0].inp
    }

    pub fn out(&self) -> usize {
        self.layers.last().map_or(0, |l| l.out)
    }

    /// PyTorch's default initialisation, except the output layer when `output_bound > 0`:
    /// uniform in ±`output_bound` then.
    pub fn init(&self, p: &mut [f32], rng: &mut impl rand::Rng, output_bound: f32) {
        let n = self.layers.len();
        for (i, l) in self.layers.iter().enumerate() {
            if i + 1 == n && output_bound > 0.0 {
                l.init_uniform(p, rng, output_bound);
            } else {
                l.init(p, rng);
            }
        }
    }

    pub fn forward(&self, p: &[f32], x: &[f32], batch: usize, c: &mut MlpCache) {
        self.forward_with(p, None, x, batch, c);
    }

    /// The forward pass, on the matrix unit in bf16 when `w16` (this chain's bf16 weights)
    /// is given; the cache must then hold bf16 operands.
    pub fn forward_with(
        &self,
        p: &[f32],
        w16: Option<&[LayerW16]>,
        x: &[f32],
        batch: usize,
        c: &mut MlpCache,
    ) {
        assert!(
            batch <= c.max_batch,
            "batch {batch} > cache {}",
            c.max_batch
        );
        if let Some(w16) = w16 {
            bf16_cache(&mut c.c16).set_input(0, x, batch, self.inp());
            let n = self.layers.len();
            for (i, l) in self.layers.iter().enumerate() {
                // A normalised layer's statistics are taken over its f32 outputs (written as
                // for the last layer), and the next layer's bf16 input is then rounded from
                // the normalised, activated rows.
                let normed = self.normed(i).is_some();
                let last = i + 1 == n || normed;
                bf16::forward(
                    l,
                    p,
                    &w16[i],
                    bf16_cache(&mut c.c16),
                    i,
                    batch,
                    &mut c.y[i],
                    last,
                );
                if normed {
                    self.norm_forward(i, c, batch);
                    let y = &c.y[i][..batch * l.out];
                    bf16_cache(&mut c.c16).set_input(i + 1, y, batch, l.out);
                }
            }
            return;
        }
        for (i, l) in self.layers.iter().enumerate() {
            let (done, rest) = c.y.split_at_mut(i);
            let input = if i == 0 { x } else { &done[i - 1][..] };
            l.forward(p, input, batch, &mut rest[0]);
            self.norm_forward(i, c, batch);
        }
    }

    pub fn output<'a>(&self, c: &'a MlpCache, batch: usize) -> &'a [f32] {
        &c.y[self.layers.len() - 1][..batch * self.out()]
    }

    /// Backpropagates `dy` (the gradient w.r.t. the output after its activation) through the
    /// batch of the last `forward`, whose input was `x`. Weight gradients go to `g` when
    /// given (overwritten, not accumulated); the input gradient to `dx` when given.
    #[allow(clippy::too_many_arguments)]
    pub fn backward(
        &self,
        p: &[f32],
        g: Option<&mut [f32]>,
        x: &[f32],
        dy: &[f32],
        batch: usize,
        c: &mut MlpCache,
        dx: Option<&mut [f32]>,
    ) {
        self.backward_with(p, None, g, x, dy, batch, c, dx);
    }

    /// `backward` on the matrix unit in bf16 when `w16` is given (the input `x` is then
    /// read from the cache's bf16 copy).
    #[allow(clippy::too_many_arguments)]
    pub fn backward_with(
        &self,
        p: &[f32],
        w16: Option<&[LayerW16]>,
        mut g: Option<&mut [f32]>,
        x: &[f32],
        dy: &[f32],
        batch: usize,
        c: &mut MlpCache,
        dx: Option<&mut [f32]>,
    ) {
        let n = self.layers.len();
        c.d[n - 1][..batch * self.out()].copy_from_slice(&dy[..batch * self.out()]);
        let mut dx = dx;
        for i in (0..n).rev() {
            let l = &self.layers[i];
            let len = batch * l.out;
            self.pre_activation_grad(i, c, batch);
            let (before, here) = c.d.split_at_mut(i);
            let input = if i == 0 { x } else { &c.y[i - 1][..] };
            let target: Option<&mut [f32]> = if i == 0 {
                dx.as_deref_mut()
            } else {
                Some(&mut before[i - 1][..])
            };
            match w16 {
                None => l.backward(p, g.as_deref_mut(), input, &here[0][..len], batch, target),
                Some(w16) => bf16::backward(
                    l,
                    &w16[i],
                    match g.as_deref_mut() {
                        Some(g) => GradOut::Layer(&mut g[l.offset..l.offset + l.n_params()]),
                        None => GradOut::None,
                    },
                    &here[0][..len],
                    bf16_cache(&mut c.c16),
                    i,
                    batch,
                    target,
                ),
            }
        }
    }

    /// The bf16 backward with each layer's optimiser step fused in: layer by layer from the
    /// top, its input gradient first (from its weights as they are), then its weight
    /// gradient into the cache's L2-sized scratch, then `step(base + i, layer, its bf16
    /// weights, its gradient)`, which may update that layer's weights: no lower layer reads
    /// them. The gradient never round-trips through memory.
    #[allow(clippy::too_many_arguments)]
    pub fn backward_step(
        &self,
        w16: &mut [LayerW16],
        base: usize,
        dy: &[f32],
        batch: usize,
        c: &mut MlpCache,
        mut dx: Option<&mut [f32]>,
        step: &mut LayerStep,
    ) {
        let n = self.layers.len();
        c.d[n - 1][..batch * self.out()].copy_from_slice(&dy[..batch * self.out()]);
        for i in (0..n).rev() {
            let l = &self.layers[i];
            let len = batch * l.out;
            self.pre_activation_grad(i, c, batch);
            let c16 = bf16_cache(&mut c.c16);
            let (before, here) = c.d.split_at_mut(i);
            let target: Option<&mut [f32]> = if i == 0 {
                dx.as_deref_mut()
            } else {
                Some(&mut before[i - 1][..])
            };
            let dz = &here[0][..len];
            bf16::backward(l, &w16[i], GradOut::Scratch, dz, c16, i, batch, target);
            step(base + i, l, &mut w16[i], c16.grad(l));
        }
    }

    /// `backward_step` (without an input gradient) for two threads: each layer's step goes
    /// to `rayon::join` beside the backward of the layers below it, for the other thread to
    /// take once it is idle. The two-thread update's critic half runs this: its fused steps
    /// outlast the actor half by ~30 %, and the actor's thread would otherwise wait. The
    /// gradients go to `g`, a buffer of every layer's `bf16::strided_len` region in order
    /// (on 64-byte lines), not to the L2 scratch, since a layer's step may now run after
    /// the products below it. The bits are `backward_step`'s: each layer's step is
    /// elementwise, whichever thread takes it.
    ///
    /// For one chain that is the whole network in `net` and `g` (the critic's trunk: its
    /// first layer at offset 0, its target copies indexed like its layers).
    #[allow(clippy::too_many_arguments)]
    pub fn backward_step_parallel(
        &self,
        w16: &mut [LayerW16],
        dy: &[f32],
        batch: usize,
        c: &mut MlpCache,
        g: &mut [f32],
        net: NetParams,
        coef: &Coef,
    ) {
        let n = self.layers.len();
        c.d[n - 1][..batch * self.out()].copy_from_slice(&dy[..batch * self.out()]);
        self.step_down(n - 1, w16, batch, c, g, net, coef);
    }

    /// Layer `i`'s backward, then its step beside layers `0..i`'s (recursively).
    #[allow(clippy::too_many_arguments)]
    fn step_down(
        &self,
        i: usize,
        w16: &mut [LayerW16],
        batch: usize,
        c: &mut MlpCache,
        g: &mut [f32],
        net: NetParams,
        coef: &Coef,
    ) {
        let l = &self.layers[i];
        let len = batch * l.out;
        self.pre_activation_grad(i, c, batch);
        let (before, here) = c.d.split_at_mut(i);
        let target = before.last_mut().map(|d| &mut d[..]);
        let at = self.layers[..i].iter().map(bf16::strided_len).sum();
        let (g_below, g_l) = g.split_at_mut(at);
        let g_l = &mut g_l[..bf16::strided_len(l)];
        let c16 = bf16_cache(&mut c.c16);
        let dz = &here[0][..len];
        bf16::backward(l, &w16[i], GradOut::Strided(g_l), dz, c16, i, batch, target);
        let (below, layer, t16) = net.split_top(i, l);
        let (w_below, w_l) = w16.split_at_mut(i);
        let grad = LayerGrad::strided(g_l, l);
        rayon::join(
            || {
                if i > 0 {
                    self.step_down(i - 1, w_below, batch, c, g_below, below, coef);
                }
            },
            || bf16::step_layer_packed(coef, l, layer, grad, &mut w_l[0], t16),
        );
    }
}
