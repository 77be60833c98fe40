//! A dense layer as a descriptor into its network's flat parameter buffer: weight (out, in)
//! row-major like PyTorch's `nn.Linear`, then bias (out). Keeping every parameter of a network
//! in one buffer makes Adam and the soft update single fused loops.

use super::gemm::{gemm, rm, tr};
use rand::RngExt;

/// Dot product with 16 independent partial sums, so that the compiler can keep them in
/// vector registers (a single running sum would serialise every addition).
fn dot(a: &[f32], b: &[f32]) -> f32 {
    const L: usize = 16;
    let mut acc = [0.0f32; L];
    let (ca, cb) = (a.chunks_exact(L), b.chunks_exact(L));
    let (ta, tb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..L {
            acc[l] += x[l] * y[l];
        }
    }
    let tail: f32 = ta.iter().zip(tb).map(|(x, y)| x * y).sum();
    acc.iter().sum::<f32>() + tail
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Act {
    Relu,
    /// `max(z, LEAKY_SLOPE · z)`: a unit that is negative on every input still passes a
    /// gradient, so it can come back (the README's dead-unit measurements of the critic).
    #[serde(rename = "leaky_relu")]
    LeakyRelu,
    Tanh,
    Identity,
}

/// The negative side's slope of `Act::LeakyRelu` (Maas et al. 2013; PyTorch's default).
pub const LEAKY_SLOPE: f32 = 0.01;

/// Leaky ReLU as a select, so that it vectorizes.
#[inline(always)]
fn leaky(z: f32) -> f32 {
    if z > 0.0 { z } else { LEAKY_SLOPE * z }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Linear {
    /// Dotted name, e.g. `actor.trunk.0`; tensors are `NAME.weight` and `NAME.bias`.
    pub name: String,
    pub inp: usize,
    pub out: usize,
    /// Offset of the weight in the parameter buffer; the bias follows it.
    pub offset: usize,
    pub act: Act,
}

impl Linear {
    pub fn n_params(&self) -> usize {
        self.out * self.inp + self.out
    }

    pub fn weight<'a>(&self, p: &'a [f32]) -> &'a [f32] {
        &p[self.offset..self.offset + self.out * self.inp]
    }

    pub fn bias<'a>(&self, p: &'a [f32]) -> &'a [f32] {
        let b = self.offset + self.out * self.inp;
        &p[b..b + self.out]
    }

    /// PyTorch's default: weight and bias uniform in ±1/√fan_in.
    pub fn init(&self, p: &mut [f32], rng: &mut impl rand::Rng) {
        self.init_uniform(p, rng, 1.0 / (self.inp as f32).sqrt());
    }

    /// Weight and bias uniform in ±`bound`.
    pub fn init_uniform(&self, p: &mut [f32], rng: &mut impl rand::Rng, bound: f32) {
        for x in &mut p[self.offset..self.offset + self.n_params()] {
            *x = rng.random_range(-bound..bound);
        }
    }

    /// `y = act(x · Wᵀ + b)` for `batch` rows.
    pub fn forward(&self, p: &[f32], x: &[f32], batch: usize, y: &mut [f32]) {
        let y = &mut y[..batch * self.out];
        if batch == 1 {
            // Acting is one row: a GEMM would pack the whole weight matrix first (measured
            // 245 µs for the paper's actor); dot products over W's contiguous rows do not.
            let x = &x[..self.inp];
            for (v, row) in y.iter_mut().zip(self.weight(p).chunks_exact(self.inp)) {
                *v = dot(row, x);
            }
        } else {
            self.gemm_forward(p, x, batch, y);
        }
        self.bias_activation(p, y);
    }

    fn gemm_forward(&self, p: &[f32], x: &[f32], batch: usize, y: &mut [f32]) {
        gemm(
            batch,
            self.inp,
            self.out,
            x,
            rm(self.inp),
            self.weight(p),
            tr(self.inp),
            0.0,
            y,
            rm(self.out),
        );
    }

    pub(crate) fn bias_activation(&self, p: &[f32], y: &mut [f32]) {
        let b = self.bias(p);
        for row in y.chunks_exact_mut(self.out) {
            match self.act {
                Act::Relu => row
                    .iter_mut()
                    .zip(b)
                    .for_each(|(v, b)| *v = (*v + b).max(0.0)),
                Act::LeakyRelu => row.iter_mut().zip(b).for_each(|(v, b)| *v = leaky(*v + b)),
                Act::Tanh => row
                    .iter_mut()
                    .zip(b)
                    .for_each(|(v, b)| *v = (*v + b).tanh()),
                Act::Identity => row.iter_mut().zip(b).for_each(|(v, b)| *v += b),
            }
        }
    }

    /// `bias_activation` on the transpose (out × batch): the same operation per element.
    pub(crate) fn bias_activation_t(&self, p: &[f32], yt: &mut [f32], batch: usize) {
        let b = self.bias(p);
        for (row, b) in yt.chunks_exact_mut(batch).zip(b) {
            match self.act {
                Act::Relu => row.iter_mut().for_each(|v| *v = (*v + b).max(0.0)),
                Act::LeakyRelu => row.iter_mut().for_each(|v| *v = leaky(*v + b)),
                Act::Tanh => row.iter_mut().for_each(|v| *v = (*v + b).tanh()),
                Act::Identity => row.iter_mut().for_each(|v| *v += b),
            }
        }
    }

    /// Turns `d`, the gradient w.r.t. this layer's output `y`, into the gradient w.r.t. its
    /// pre-activation, in place.
    pub fn activation_backward(&self, y: &[f32], d: &mut [f32]) {
        activation_backward(self.act, y, d);
    }

    /// Given `dz` (gradient w.r.t. the pre-activation, batch × out) and the layer's input `x`:
    /// writes the weight and bias gradients into `g` (when given) and `dx = dz · W` (when given).
    pub fn backward(
        &self,
        p: &[f32],
        g: Option<&mut [f32]>,
        x: &[f32],
        dz: &[f32],
        batch: usize,
        dx: Option<&mut [f32]>,
    ) {
        if let Some(g) = g {
            let (gw, gb) =
                g[self.offset..self.offset + self.n_params()].split_at_mut(self.out * self.inp);
            gemm(
                self.out,
                batch,
                self.inp,
                dz,
                tr(self.out),
                x,
                rm(self.inp),
                0.0,
                gw,
                rm(self.inp),
            );
            gb.fill(0.0);
            for row in dz[..batch * self.out].chunks_exact(self.out) {
                gb.iter_mut().zip(row).for_each(|(g, d)| *g += d);
            }
        }
        if let Some(dx) = dx {
            gemm(
                batch,
                self.out,
                self.inp,
                dz,
                rm(self.out),
                self.weight(p),
                rm(self.inp),
                0.0,
                dx,
                rm(self.inp),
            );
        }
    }
}

/// `act` in place (a normalised layer applies it after its normalisation: `nn::norm`).
pub fn activate(act: Act, v: &mut [f32]) {
    match act {
        Act::Relu => v.iter_mut().for_each(|v| *v = v.max(0.0)),
        Act::LeakyRelu => v.iter_mut().for_each(|v| *v = leaky(*v)),
        Act::Tanh => v.iter_mut().for_each(|v| *v = v.tanh()),
        Act::Identity => {}
    }
}

/// Turns `d`, the gradient w.r.t. `y = act(z)`, into the gradient w.r.t. `z`, in place.
pub fn activation_backward(act: Act, y: &[f32], d: &mut [f32]) {
    match act {
        // A select rather than a conditional store, so that it vectorizes (the branchy
        // form was 11 % of a bf16 update).
        Act::Relu => d
            .iter_mut()
            .zip(y)
            .for_each(|(d, y)| *d = if *y <= 0.0 { 0.0 } else { *d }),
        // y has the sign of the pre-activation.
        Act::LeakyRelu => d
            .iter_mut()
            .zip(y)
            .for_each(|(d, y)| *d = if *y > 0.0 { *d } else { LEAKY_SLOPE * *d }),
        Act::Tanh => d.iter_mut().zip(y).for_each(|(d, y)| *d *= 1.0 - y * y),
        Act::Identity => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn one_row_forward_matches_the_batched_one() {
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for (inp, out) in [(3, 200), (21, 300), (300, 1), (37, 5)] {
            let l = Linear {
                name: "l".into(),
                inp,
                out,
                offset: 0,
                act: Act::Tanh,
            };
            let mut p = vec![0.0; l.n_params()];
            l.init(&mut p, &mut r);
            let x: Vec<f32> = (0..2 * inp).map(|i| (i as f32 * 0.31).cos()).collect();
            let (mut one, mut two) = (vec![0.0; out], vec![0.0; 2 * out]);
            l.forward(&p, &x, 1, &mut one);
            l.forward(&p, &x, 2, &mut two);
            for (a, b) in one.iter().zip(&two[..out]) {
                assert!((a - b).abs() < 1e-5, "{a} vs {b}");
            }
        }
    }
}
