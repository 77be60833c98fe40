//! A chain of dense layers and the activations a batch leaves behind for backward.

use super::linear::{Act, Linear};

#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    pub layers: Vec<Linear>,
}

/// Per-layer outputs and their gradients, sized once for the largest batch.
#[derive(Debug, Clone)]
pub struct MlpCache {
    y: Vec<Vec<f32>>,
    d: Vec<Vec<f32>>,
    max_batch: usize,
}

impl MlpCache {
    pub fn new(mlp: &Mlp, max_batch: usize) -> MlpCache {
        let bufs = || {
            mlp.layers
                .iter()
                .map(|l| vec![0.0; l.out * max_batch])
                .collect()
        };
        MlpCache {
            y: bufs(),
            d: bufs(),
            max_batch,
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
        Mlp { layers }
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
        assert!(
            batch <= c.max_batch,
            "batch {batch} > cache {}",
            c.max_batch
        );
        for (i, l) in self.layers.iter().enumerate() {
            let (done, rest) = c.y.split_at_mut(i);
            let input = if i == 0 { x } else { &done[i - 1][..] };
            l.forward(p, input, batch, &mut rest[0]);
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
            l.activation_backward(&c.y[i][..len], &mut c.d[i][..len]);
            let (before, here) = c.d.split_at_mut(i);
            let input = if i == 0 { x } else { &c.y[i - 1][..] };
            let target: Option<&mut [f32]> = if i == 0 {
                dx.as_deref_mut()
            } else {
                Some(&mut before[i - 1][..])
            };
            l.backward(p, g.as_deref_mut(), input, &here[0][..len], batch, target);
        }
    }
}
