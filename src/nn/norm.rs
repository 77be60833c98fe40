//! Layer normalisation without parameters of its own (Ba et al. 2016, with no gain or
//! bias), between a hidden layer's affine map and its activation: each sample's
//! pre-activations are centred and scaled to unit variance over the layer's units, then
//! activated. With ReLU that keeps about half of a layer's units on for every sample, where
//! the plain critic trains through a handful (README, "dead units"). It adds no
//! parameters, so the parameter layout, the checkpoints and the policy files stay as they are.

use super::linear::{Act, activate, activation_backward};

/// Added to the variance before its square root (PyTorch's default).
pub const EPS: f32 = 1e-5;

/// For each `n`-wide row of `z` (a sample's pre-activations, bias added): x̂ = (z − mean) ·
/// rstd into `xhat`, rstd = 1/√(var + ε) into `rstd` (one per row), and `z` replaced by
/// act(x̂). Mean and variance are accumulated in f64 over the row (two passes) rather than
/// from Σz² − (Σz)², which cancels for a row of large, nearly equal values.
pub fn forward(z: &mut [f32], n: usize, act: Act, xhat: &mut [f32], rstd: &mut [f32]) {
    let rows = z.len() / n;
    for ((z, xh), r) in z
        .chunks_exact_mut(n)
        .zip(xhat.chunks_exact_mut(n))
        .zip(&mut rstd[..rows])
    {
        let mean = z.iter().map(|&v| f64::from(v)).sum::<f64>() / n as f64;
        let var = z
            .iter()
            .map(|&v| (f64::from(v) - mean).powi(2))
            .sum::<f64>()
            / n as f64;
        let s = (1.0 / (var + f64::from(EPS)).sqrt()) as f32;
        let m = mean as f32;
        for (x, v) in xh.iter_mut().zip(z.iter_mut()) {
            *x = (*v - m) * s;
            *v = *x;
        }
        *r = s;
        activate(act, z);
    }
}

/// Turns `d`, the gradient w.r.t. the activated rows `y` that `forward` left, into the
/// gradient w.r.t. the pre-activations `z`, in place: through the activation (its slope
/// read off `y`), then dz = rstd · (dx̂ − mean(dx̂) − x̂ · mean(dx̂ · x̂)) per row.
pub fn backward(act: Act, y: &[f32], xhat: &[f32], rstd: &[f32], n: usize, d: &mut [f32]) {
    activation_backward(act, y, d);
    for ((d, xh), &s) in d.chunks_exact_mut(n).zip(xhat.chunks_exact(n)).zip(rstd) {
        let (mut m1, mut m2) = (0.0f64, 0.0f64);
        for (&g, &x) in d.iter().zip(xh) {
            m1 += f64::from(g);
            m2 += f64::from(g) * f64::from(x);
        }
        let (m1, m2) = ((m1 / n as f64) as f32, (m2 / n as f64) as f32);
        for (g, &x) in d.iter_mut().zip(xh) {
            *g = s * (*g - m1 - x * m2);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_come_out_centred_and_scaled() {
        // Two samples of four units; the second is the first shifted and scaled.
        let mut z = vec![1.0, 2.0, 3.0, 6.0, 103.0, 106.0, 109.0, 118.0];
        let (mut xh, mut r) = (vec![0.0; 8], vec![0.0; 2]);
        forward(&mut z, 4, Act::Identity, &mut xh, &mut r);
        // Row 1: mean 3, variance (4 + 1 + 0 + 9) / 4 = 3.5.
        let s = 1.0 / (3.5f32 + EPS).sqrt();
        for (got, want) in xh[..4].iter().zip([-2.0, -1.0, 0.0, 3.0]) {
            assert!((got - want * s).abs() < 1e-6, "{got} vs {}", want * s);
        }
        assert!((r[0] - s).abs() < 1e-6);
        // Row 2 is 3 × row 1 + 100: the same x̂ (up to ε), a third of the rstd.
        for (a, b) in xh[..4].iter().zip(&xh[4..]) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
        assert!((r[1] * 3.0 - r[0]).abs() < 1e-5);
        assert_eq!(z, xh, "identity leaves x̂");
        let mut z = vec![1.0, 2.0, 3.0, 6.0];
        forward(&mut z, 4, Act::Relu, &mut xh, &mut r);
        assert_eq!(&z[..3], &[0.0, 0.0, 0.0], "relu of x̂ ≤ 0");
        assert!((z[3] - 3.0 * s).abs() < 1e-6);
    }

    #[test]
    fn backward_matches_finite_differences() {
        // L = Σ w · act(LN(z)) over two rows of five; central differences in f64 of the
        // f32 forward, with no x̂ within the step of ReLU's kink.
        let z0: Vec<f32> = vec![0.45, -1.2, 0.8, 2.0, -0.4, 1.5, 0.1, -0.7, 0.9, -2.2];
        let w: Vec<f32> = vec![0.5, -1.0, 0.25, 0.8, -0.3, 1.1, -0.6, 0.4, 0.9, -0.2];
        for act in [Act::Relu, Act::LeakyRelu, Act::Tanh, Act::Identity] {
            let loss = |z: &[f32]| {
                let (mut z, mut xh, mut r) = (z.to_vec(), vec![0.0; 10], vec![0.0; 2]);
                forward(&mut z, 5, act, &mut xh, &mut r);
                z.iter().zip(&w).map(|(a, b)| f64::from(a * b)).sum::<f64>()
            };
            let (mut y, mut xh, mut r) = (z0.clone(), vec![0.0; 10], vec![0.0; 2]);
            forward(&mut y, 5, act, &mut xh, &mut r);
            let mut d = w.clone();
            backward(act, &y, &xh, &r, 5, &mut d);
            let h = 1e-3f32;
            for i in 0..10 {
                let (mut up, mut down) = (z0.clone(), z0.clone());
                up[i] += h;
                down[i] -= h;
                let num = (loss(&up) - loss(&down)) / (2.0 * f64::from(h));
                let ana = f64::from(d[i]);
                assert!(
                    (num - ana).abs() <= 1e-3 + 1e-2 * num.abs(),
                    "{act:?} z[{i}]: finite difference {num} vs backward {ana}"
                );
            }
        }
    }
}
