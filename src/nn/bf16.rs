//! The bf16 side of a dense layer: weight copies in the two layouts the matrix unit reads,
//! the per-batch activation buffers, and the layer's forward and backward on `amx::matmul`.
//! The f32 parameters stay the masters (biases, activations' f32 values and every gradient
//! are f32); only the operands of the three products are rounded to bf16.
//!
//! The three products of a layer with input X (batch × in), weight W (out × in):
//! - forward  Yᵀ = W · Xᵀ   A = W (row-major `w`),       B = X paired along features (`xf`)
//! - data     dX = dZ · W   A = dZ (row-major `dz`),     B = W paired along outputs (`wpi`)
//! - weights  dW = dZᵀ · X  A = dZᵀ (row-major `dzt`),   B = X paired along the batch (`xb`)
//!
//! Forward is taken as Yᵀ so that W is an A operand in its own row-major layout: each
//! weight then needs two copies, not three.

use super::adam::{Adam, Coef, StepCoef, apply_to};
use super::aligned::Aligned;
use super::amx::{self, pad};
use super::linear::Linear;

/// `even` and `odd` (two rows, or two rows of Yᵀ) rounded into one pair row; with no `odd`
/// (the last row of an odd count) the partner slots are the zero padding.
fn pair_row(even: &[f32], odd: Option<&[f32]>, dst: &mut [u16]) {
    match odd {
        Some(odd) => amx::interleave(even, odd, dst),
        None => {
            amx::interleave(even, even, dst);
            dst.iter_mut().skip(1).step_by(2).for_each(|h| *h = 0);
        }
    }
}

/// A layer's weight in bf16: `w` (pad(out) rows × pad(in), row-major) and `wpi` (pad(out)/2
/// pair rows × 2·pad(in): rows 2r and 2r + 1 of W interleaved). Padding stays zero.
#[derive(Debug, Clone, PartialEq)]
pub struct LayerW16 {
    pub w: Aligned<u16>,
    /// Empty for networks that never backpropagate (the targets).
    pub wpi: Aligned<u16>,
}

impl LayerW16 {
    pub fn new(l: &Linear, with_pi: bool) -> LayerW16 {
        let (o, i) = (pad(l.out), pad(l.inp));
        LayerW16 {
            w: Aligned::zeroed(o * i),
            wpi: Aligned::zeroed(if with_pi { o * i } else { 0 }),
        }
    }

    /// Rewrites rows `o0..o1` of the copies from the layer's f32 weight `wt` (out × in);
    /// `o0` even, and `o1 - o0` at most 2 unless `o1` is `l.out` (whole layers are packed
    /// pair by pair).
    pub fn pack_rows(&mut self, l: &Linear, wt: &[f32], o0: usize, o1: usize) {
        debug_assert!(o0.is_multiple_of(2) && o1 <= l.out);
        let (inp, ip) = (l.inp, pad(l.inp));
        for o in o0..o1 {
            amx::convert(
                &wt[o * inp..(o + 1) * inp],
                &mut self.w[o * ip..o * ip + inp],
            );
        }
        if self.wpi.is_empty() {
            return;
        }
        for o in (o0..o1).step_by(2) {
            let row = &mut self.wpi[(o / 2) * 2 * ip..(o / 2) * 2 * ip + 2 * inp];
            let odd = (o + 1 < l.out).then(|| &wt[(o + 1) * inp..(o + 2) * inp]);
            pair_row(&wt[o * inp..(o + 1) * inp], odd, row);
        }
    }
}

/// bf16 copies of every layer of a network, in parameter order.
#[derive(Debug, Clone, PartialEq)]
pub struct NetW16 {
    pub layers: Vec<LayerW16>,
}

impl NetW16 {
    pub fn new<'a>(layers: impl IntoIterator<Item = &'a Linear>, with_pi: bool) -> NetW16 {
        NetW16 {
            layers: layers
                .into_iter()
                .map(|l| LayerW16::new(l, with_pi))
                .collect(),
        }
    }

    /// Packs every layer from the f32 parameters (at start, after a load).
    pub fn pack_all<'a>(&mut self, layers: impl IntoIterator<Item = &'a Linear>, p: &[f32]) {
        for (w, l) in self.layers.iter_mut().zip(layers) {
            w.pack_rows(l, l.weight(p), 0, l.out);
        }
    }
}

/// A layer's gradient as the fused step reads it from `Cache16`'s scratch: weight row `o` at
/// `w[o · stride..][..inp]`, then the bias. The stride keeps every row on a 64-byte line, so
/// the weight-gradient product (K = the batch: its cost is storing C) stores whole lines.
#[derive(Debug, Clone, Copy)]
pub struct LayerGrad<'a> {
    pub w: &'a [f32],
    pub stride: usize,
    pub b: &'a [f32],
}

impl LayerGrad<'_> {
    /// Row `o` of the weight gradient.
    pub fn row(&self, o: usize, inp: usize) -> &[f32] {
        &self.w[o * self.stride..o * self.stride + inp]
    }
}

/// The weight-gradient row stride of the scratch: `inp` rounded up to 16 f32 (64 bytes).
fn grad_stride(inp: usize) -> usize {
    inp.div_ceil(16) * 16
}

/// A layer's region in a network's strided gradient buffer (`GradOut::Strided`): its
/// weight rows `grad_stride(inp)` apart, then its bias, rounded up to a whole line so that
/// the next layer's region starts on one.
pub fn strided_len(l: &Linear) -> usize {
    (l.out * grad_stride(l.inp) + l.out).div_ceil(16) * 16
}

/// Layer `l`'s gradient region at the start of `g` (weight rows `grad_stride(inp)` apart,
/// then the bias), with its row stride: where `backward` writes what `LayerGrad::strided`
/// reads.
fn strided_region<'a>(g: &'a mut [f32], l: &Linear) -> (&'a mut [f32], usize) {
    let stride = grad_stride(l.inp);
    (&mut g[..l.out * stride + l.out], stride)
}

impl<'a> LayerGrad<'a> {
    /// Layer `l`'s gradient in its region of a strided buffer.
    pub fn strided(g: &'a [f32], l: &Linear) -> LayerGrad<'a> {
        let stride = grad_stride(l.inp);
        let (w, b) = g.split_at(l.out * stride);
        LayerGrad {
            w,
            stride,
            b: &b[..l.out],
        }
    }
}

/// One layer's share of an Adam step `k` with the soft update (exactly
/// `Adam::step_tracking`'s arithmetic) from the layer's gradient `grad`, rewriting the
/// layer's bf16 copies in the online (`w`) and target (`t`) networks: `step_layer_packed`
/// on the layer's slices of the whole buffers.
#[allow(clippy::too_many_arguments)]
pub fn adam_layer_packed(
    adam: &mut Adam,
    k: &StepCoef,
    l: &Linear,
    p: &mut [f32],
    grad: LayerGrad,
    target: Option<(&mut [f32], &mut LayerW16)>,
    tau: f32,
    w: &mut LayerW16,
) {
    let r = l.offset..l.offset + l.n_params();
    let c = adam.coef(k, tau);
    let (t, t16) = match target {
        Some((t, t16)) => (Some(&mut t[r.clone()]), Some(t16)),
        None => (None, None),
    };
    let s = LayerParams {
        p: &mut p[r.clone()],
        m: &mut adam.m[r.clone()],
        v: &mut adam.v[r],
        t,
    };
    step_layer_packed(&c, l, s, grad, w, t16);
}

/// One layer's slices (its `n_params` elements each) of a network's parameters, Adam
/// moments and, for a step that moves the target too, target parameters.
pub struct LayerParams<'a> {
    pub p: &'a mut [f32],
    pub m: &'a mut [f32],
    pub v: &'a mut [f32],
    pub t: Option<&'a mut [f32]>,
}

/// A network's parameters, Adam moments and (when the step moves it) target with its bf16
/// copies, for layers `0..n`: cut layer by layer from the top by `split_top`, so that each
/// layer's step can own its slices on another thread.
pub struct NetParams<'a> {
    pub p: &'a mut [f32],
    pub m: &'a mut [f32],
    pub v: &'a mut [f32],
    pub t: Option<(&'a mut [f32], &'a mut [LayerW16])>,
}

impl<'a> NetParams<'a> {
    /// Splits off layer `i` (`l`), the last one held: what is below it, and its own slices
    /// with its target copies.
    pub fn split_top(
        self,
        i: usize,
        l: &Linear,
    ) -> (NetParams<'a>, LayerParams<'a>, Option<&'a mut LayerW16>) {
        let (at, n) = (l.offset, l.n_params());
        let (p, p_l) = self.p.split_at_mut(at);
        let (m, m_l) = self.m.split_at_mut(at);
        let (v, v_l) = self.v.split_at_mut(at);
        let (t, t_l, t16) = match self.t {
            Some((t, t16)) => {
                let (t, t_l) = t.split_at_mut(at);
                let (t16, t16_l) = t16.split_at_mut(i);
                (Some((t, t16)), Some(&mut t_l[..n]), Some(&mut t16_l[0]))
            }
            None => (None, None, None),
        };
        let layer = LayerParams {
            p: &mut p_l[..n],
            m: &mut m_l[..n],
            v: &mut v_l[..n],
            t: t_l,
        };
        (NetParams { p, m, v, t }, layer, t16)
    }
}

/// The fused step of one layer on its own slices, so that layers can be stepped on
/// different threads. It goes two weight rows at a time and packs them right after their
/// update, while they are in L1: the step is memory-bound, and a separate packing sweep
/// would read every weight again. `t16` (the target's copies) is packed when `s.t` is given.
pub fn step_layer_packed(
    c: &Coef,
    l: &Linear,
    s: LayerParams,
    grad: LayerGrad,
    w: &mut LayerW16,
    mut t16: Option<&mut LayerW16>,
) {
    assert_eq!(grad.b.len(), l.out);
    let LayerParams { p, m, v, mut t } = s;
    assert!(p.len() == l.n_params() && t.is_some() == t16.is_some());
    let (inp, nw) = (l.inp, l.out * l.inp);
    for o0 in (0..l.out).step_by(2) {
        let o1 = (o0 + 2).min(l.out);
        // Row by row: the gradient's rows are `stride` apart. Adam is elementwise, so the
        // bits are those of one sweep.
        for o in o0..o1 {
            let r = o * inp..(o + 1) * inp;
            let t = t.as_mut().map(|t| &mut t[r.clone()]);
            apply_to(
                c,
                &mut p[r.clone()],
                grad.row(o, inp),
                &mut m[r.clone()],
                &mut v[r],
                t,
            );
        }
        w.pack_rows(l, &p[..nw], o0, o1);
        if let (Some(t), Some(t16)) = (t.as_deref(), t16.as_mut()) {
            t16.pack_rows(l, &t[..nw], o0, o1);
        }
    }
    let t = t.map(|t| &mut t[nw..]);
    apply_to(c, &mut p[nw..], grad.b, &mut m[nw..], &mut v[nw..], t);
}

/// The per-layer step a fused backward calls: (layer index in parameter order, the layer,
/// its bf16 weights, its gradient: strided weight rows and the bias, see `LayerGrad`).
pub type LayerStep<'a> = dyn FnMut(usize, &Linear, &mut LayerW16, LayerGrad) + 'a;

/// What a network's bf16 cache serves, which decides what its forward keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Forward only (the target networks): hidden layers stay in bf16, transposed.
    Forward,
    /// Forward and input gradients (the critic under the actor's step).
    Backward,
    /// Forward and every gradient.
    Train,
}

/// One layer's bf16 activation buffers, sized for `bp` = pad(max batch) rows.
#[derive(Debug, Clone)]
pub struct LayerBufs {
    /// The layer's input, paired along features (B of the forward): pad(in) · bp.
    xf: Aligned<u16>,
    /// The layer's input, paired along the batch (B of the weight gradient): bp · pad(in).
    /// Empty where no weight gradient is taken.
    xb: Aligned<u16>,
    /// dZ row-major (A of the data gradient): bp · pad(out).
    dz: Aligned<u16>,
    /// dZᵀ row-major (A of the weight gradient): pad(out) · bp.
    dzt: Aligned<u16>,
}

/// The bf16 buffers of a chain of layers.
#[derive(Debug, Clone)]
pub struct Cache16 {
    bp: usize,
    role: Role,
    layers: Vec<LayerBufs>,
    /// The forward's Yᵀ (out × batch) before its transpose.
    c: Aligned<f32>,
    /// Rows rounded to bf16 before they are rearranged (bp · pad(widest input)).
    tmp: Aligned<u16>,
    /// One layer's gradient for a fused backward-and-step, as `LayerGrad` reads it (weight
    /// rows `grad_stride(inp)` apart, then the bias): small enough to stay in L2 from its
    /// product to its Adam step (empty without weight gradients).
    g: Aligned<f32>,
}

/// Where `backward` puts a layer's weight and bias gradient.
pub enum GradOut<'a> {
    None,
    /// This layer's own `n_params` slice of a network gradient.
    Layer(&'a mut [f32]),
    /// The cache's scratch (`Cache16::grad`), for a step fused into the backward.
    Scratch,
    /// This layer's region of a strided buffer (`strided_len`), on 64-byte lines if the
    /// region is.
    Strided(&'a mut [f32]),
}

impl Cache16 {
    pub fn new(layers: &[Linear], max_batch: usize, role: Role) -> Cache16 {
        let weight_grads = role == Role::Train;
        let bp = pad(max_batch.max(1));
        let (mut c, mut widest, mut params) = (0, 0, 0);
        let layers = layers
            .iter()
            .map(|l| {
                let (o, i) = (pad(l.out), pad(l.inp));
                c = c.max(l.out * bp);
                widest = widest.max(i);
                params = params.max(l.out * grad_stride(l.inp) + l.out);
                let if_wg = |n: usize| Aligned::zeroed(if weight_grads { n } else { 0 });
                LayerBufs {
                    xf: Aligned::zeroed(i * bp),
                    xb: if_wg(bp * i),
                    dz: Aligned::zeroed(bp * o),
                    dzt: if_wg(o * bp),
                }
            })
            .collect();
        Cache16 {
            bp,
            role,
            layers,
            c: Aligned::zeroed(c),
            tmp: Aligned::zeroed(bp * widest),
            g: Aligned::zeroed(if weight_grads { params } else { 0 }),
        }
    }

    /// The gradient the last `backward` with `GradOut::Scratch` wrote for layer `l`.
    pub fn grad(&self, l: &Linear) -> LayerGrad<'_> {
        LayerGrad::strided(&self.g, l)
    }

    /// Rounds a layer's input (batch × n, row-major f32) into its bf16 layouts.
    pub fn set_input(&mut self, layer: usize, x: &[f32], batch: usize, n: usize) {
        let (bp, np) = (self.bp, pad(n));
        let bufs = &mut self.layers[layer];
        let x = &x[..batch * n];
        // xf: row b's pair (2r, 2r + 1) goes to pair row r, slot b: round the rows, then
        // move the pairs as 32-bit units.
        for (b, row) in x.chunks_exact(n).enumerate() {
            let t = &mut self.tmp[b * np..(b + 1) * np];
            amx::convert(row, t);
            if n % 2 == 1 {
                t[n] = 0; // an odd width pairs its last feature with 0 (np > n then)
            }
        }
        for r in 0..n.div_ceil(2) {
            let dst = &mut bufs.xf[r * 2 * bp..r * 2 * bp + 2 * batch];
            for (b, d) in dst.chunks_exact_mut(2).enumerate() {
                d.copy_from_slice(&self.tmp[b * np + 2 * r..b * np + 2 * r + 2]);
            }
        }
        self.set_xb(layer, x, batch, n);
    }

    /// xb of a layer from its input (batch × n, row-major f32): rows b and b + 1
    /// interleaved; the batch is summed over in the weight gradient, so its padding is 0.
    fn set_xb(&mut self, layer: usize, x: &[f32], batch: usize, n: usize) {
        let (bp, np) = (self.bp, pad(n));
        let bufs = &mut self.layers[layer];
        if bufs.xb.is_empty() {
            return;
        }
        for r in 0..bp / 2 {
            let dst = &mut bufs.xb[r * 2 * np..r * 2 * np + 2 * n];
            let b = 2 * r;
            if b < batch {
                let odd = (b + 1 < batch).then(|| &x[(b + 1) * n..(b + 2) * n]);
                pair_row(&x[b * n..(b + 1) * n], odd, dst);
            } else {
                dst.fill(0);
            }
        }
    }
}

/// `y = act(x · Wᵀ + b)` for `batch` rows, from the layer's bf16 input already in `c`,
/// and the next layer's bf16 input (unless `last`). The product gives Yᵀ; bias and
/// activation are applied there (the same operations as `Linear::bias_activation`), the
/// next input's feature pairs are two consecutive rows of Yᵀ interleaved, and the f32 `y`
/// (a transpose) is written only where something reads it: the output, and the layers a
/// backward pass will go through.
#[allow(clippy::too_many_arguments)]
pub fn forward(
    l: &Linear,
    p: &[f32],
    w: &LayerW16,
    c: &mut Cache16,
    layer: usize,
    batch: usize,
    y: &mut [f32],
    last: bool,
) {
    let (bp, ip, out) = (c.bp, pad(l.inp), l.out);
    let yt = &mut c.c[..out * batch];
    amx::matmul(
        out,
        ip,
        batch,
        &w.w,
        ip,
        &c.layers[layer].xf,
        2 * bp,
        yt,
        batch,
    );
    l.bias_activation_t(p, yt, batch);
    let y = &mut y[..batch * out];
    if last || c.role != Role::Forward {
        amx::transpose(yt, out, batch, y);
    }
    if last {
        return;
    }
    let xf = &mut c.layers[layer + 1].xf;
    for r in 0..out.div_ceil(2) {
        let dst = &mut xf[r * 2 * bp..r * 2 * bp + 2 * batch];
        let odd = (2 * r + 1 < out).then(|| &yt[(2 * r + 1) * batch..(2 * r + 2) * batch]);
        pair_row(&yt[2 * r * batch..(2 * r + 1) * batch], odd, dst);
    }
    c.set_xb(layer + 1, y, batch, out);
}

/// Given `dz` (gradient w.r.t. the pre-activation, batch × out, f32): the weight and bias
/// gradients into `g` (when given) and `dx = dz · W` (when given), on the bf16 products.
#[allow(clippy::too_many_arguments)]
pub fn backward(
    l: &Linear,
    w: &LayerW16,
    g: GradOut,
    dz: &[f32],
    c: &mut Cache16,
    layer: usize,
    batch: usize,
    dx: Option<&mut [f32]>,
) {
    let (bp, op, ip) = (c.bp, pad(l.out), pad(l.inp));
    let (out, inp) = (l.out, l.inp);
    let dz = &dz[..batch * out];
    let bufs = &mut c.layers[layer];
    for (b, row) in dz.chunks_exact(out).enumerate() {
        amx::convert(row, &mut bufs.dz[b * op..b * op + out]);
    }
    // The weight gradient's rows and their stride: a layer's own slice is dense, the
    // scratch's rows start on lines.
    let g = match g {
        GradOut::None => None,
        GradOut::Layer(g) => Some((&mut g[..l.n_params()], inp)),
        GradOut::Scratch => Some(strided_region(&mut c.g, l)),
        GradOut::Strided(g) => Some(strided_region(g, l)),
    };
    if let Some((g, stride)) = g {
        assert!(!bufs.xb.is_empty(), "cache built without weight gradients");
        // dZᵀ, with the batch padding (summed over) zero.
        amx::convert_transposed(dz, batch, out, &mut bufs.dzt, bp);
        let (gw, gb) = g.split_at_mut(out * stride);
        amx::matmul(out, bp, inp, &bufs.dzt, bp, &bufs.xb, 2 * ip, gw, stride);
        gb.fill(0.0);
        for row in dz.chunks_exact(out) {
            gb.iter_mut().zip(row).for_each(|(g, d)| *g += d);
        }
    }
    if let Some(dx) = dx {
        assert!(!w.wpi.is_empty(), "weights packed without the data layout");
        amx::matmul(
            batch,
            op,
            inp,
            &bufs.dz,
            op,
            &w.wpi,
            2 * ip,
            &mut dx[..batch * inp],
            inp,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::amx::{bf16, f32_of};
    use crate::nn::linear::Act;
    use rand::{RngExt, SeedableRng};

    fn r16(x: f32) -> f64 {
        f64::from(f32_of(bf16(x)))
    }

    /// |got − Σ xy| within the f32 accumulation bound k·u·Σ|xy| (the bf16 products are
    /// exact in f32, so only the additions round).
    fn close(got: f32, terms: impl Iterator<Item = f64>, k: usize, what: &str) {
        let (mut want, mut mag) = (0.0, 0.0);
        for t in terms {
            want += t;
            mag += t.abs();
        }
        let tol = k as f64 * 2f64.powi(-24) * mag + 1e-30;
        assert!(
            (f64::from(got) - want).abs() <= tol,
            "{what}: {got} vs {want} (tolerance {tol:e})"
        );
    }

    /// Each of a layer's three bf16 products against f64 on the same bf16-rounded inputs,
    /// over the paper's odd shapes (3 and 21 inputs, 1-wide outputs) and K, N, batch not
    /// multiples of 16 or 32.
    #[test]
    fn the_three_products_match_f64_over_odd_shapes() {
        if !crate::nn::amx::available_for_tests() {
            return;
        }
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for (inp, out, batch) in [
            (3, 200, 32),
            (21, 300, 32),
            (300, 1, 32),
            (10, 1, 5),
            (37, 5, 7),
            (25, 300, 33),
            (400, 400, 32),
            (32, 64, 32),
        ] {
            let l = Linear {
                name: "l".into(),
                inp,
                out,
                offset: 0,
                act: Act::Identity,
            };
            let mut p = vec![0.0; l.n_params()];
            l.init(&mut p, &mut r);
            let x: Vec<f32> = (0..batch * inp)
                .map(|_| r.random_range(-1.0f32..1.0))
                .collect();
            let dz: Vec<f32> = (0..batch * out)
                .map(|_| r.random_range(-1.0f32..1.0))
                .collect();
            let mut w = LayerW16::new(&l, true);
            w.pack_rows(&l, &p, 0, out);
            let mut c = Cache16::new(std::slice::from_ref(&l), batch, Role::Train);
            c.set_input(0, &x, batch, inp);
            let mut y = vec![0.0; batch * out];
            forward(&l, &p, &w, &mut c, 0, batch, &mut y, true);
            let wt = l.weight(&p);
            let bias = l.bias(&p);
            for b in 0..batch {
                for o in 0..out {
                    let terms = (0..inp)
                        .map(|i| r16(x[b * inp + i]) * r16(wt[o * inp + i]))
                        .chain([f64::from(bias[o])]);
                    close(y[b * out + o], terms, inp + 1, "forward");
                }
            }
            let mut g = vec![0.0; l.n_params()];
            let mut dx = vec![0.0; batch * inp];
            backward(
                &l,
                &w,
                GradOut::Layer(&mut g),
                &dz,
                &mut c,
                0,
                batch,
                Some(&mut dx),
            );
            for b in 0..batch {
                for i in 0..inp {
                    let terms = (0..out).map(|o| r16(dz[b * out + o]) * r16(wt[o * inp + i]));
                    close(dx[b * inp + i], terms, out, "data gradient");
                }
            }
            // The fused step's scratch (rows on 64-byte lines) holds the same bits.
            backward(&l, &w, GradOut::Scratch, &dz, &mut c, 0, batch, None);
            let s = c.grad(&l);
            for o in 0..out {
                assert_eq!(s.row(o, inp), &g[o * inp..(o + 1) * inp], "scratch row {o}");
            }
            assert_eq!(s.b, &g[out * inp..], "scratch bias");
            for o in 0..out {
                for i in 0..inp {
                    let terms = (0..batch).map(|b| r16(dz[b * out + o]) * r16(x[b * inp + i]));
                    close(g[o * inp + i], terms, batch, "weight gradient");
                }
                // The bias gradient stays f32.
                let want: f32 = (0..batch).map(|b| dz[b * out + o]).sum();
                assert!((g[out * inp + o] - want).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn a_smaller_batch_after_a_larger_one_sums_no_stale_rows() {
        if !crate::nn::amx::available_for_tests() {
            return;
        }
        let l = Linear {
            name: "l".into(),
            inp: 5,
            out: 3,
            offset: 0,
            act: Act::Identity,
        };
        let p = vec![0.5; l.n_params()];
        let mut w = LayerW16::new(&l, true);
        w.pack_rows(&l, &p, 0, 3);
        let mut c = Cache16::new(std::slice::from_ref(&l), 8, Role::Train);
        let mut y = vec![0.0; 8 * 3];
        let mut g = vec![0.0; l.n_params()];
        c.set_input(0, &[1.0; 40], 8, 5);
        forward(&l, &p, &w, &mut c, 0, 8, &mut y, true);
        backward(
            &l,
            &w,
            GradOut::Layer(&mut g),
            &[1.0; 24],
            &mut c,
            0,
            8,
            None,
        );
        assert_eq!(g[0], 8.0);
        c.set_input(0, &[1.0; 10], 2, 5);
        forward(&l, &p, &w, &mut c, 0, 2, &mut y, true);
        backward(&l, &w, GradOut::Scratch, &[1.0; 6], &mut c, 0, 2, None);
        let g = c.grad(&l);
        assert_eq!((g.w[0], g.b[0]), (2.0, 2.0));
    }
}
