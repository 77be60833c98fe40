//! Adam with PyTorch's semantics (β 0.9/0.999, ε 1e-8 outside the square root, bias
//! correction), fused over a network's flat parameter buffer, and the soft target update.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    pub lr: f32,
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
    /// Steps taken.
    pub t: u64,
    #[serde(skip)]
    pub m: Vec<f32>,
    #[serde(skip)]
    pub v: Vec<f32>,
}

/// Moments below this are flushed to zero. Dead ReLUs give exact-zero gradients, and a
/// moment decaying by β each step turns subnormal after a few hundred steps, which made a
/// measured Adam loop 4.6x slower (PERF-NOTES.md). At 1e-30 a moment moves no parameter:
/// lr · m̂ / (√v̂ + ε) ≤ 3e-4 · 1e-30 / 1e-8.
const FLUSH: f32 = 1e-30;

impl Adam {
    pub fn new(n: usize, lr: f32) -> Adam {
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            t: 0,
            m: vec![0.0; n],
            v: vec![0.0; n],
        }
    }

    pub fn step(&mut self, p: &mut [f32], g: &[f32]) {
        self.step_tracking(p, g, None, 0.0);
    }

    /// One Adam step, then (when `target` is given) the soft update
    /// `target ← τ p + (1 − τ) target` with the new parameters, in the same pass: both are
    /// memory-bound, and one pass reads `p` once instead of twice.
    pub fn step_tracking(
        &mut self,
        p: &mut [f32],
        g: &[f32],
        target: Option<&mut [f32]>,
        tau: f32,
    ) {
        assert!(p.len() == g.len() && p.len() == self.m.len());
        let k = self.begin();
        self.apply(&k, 0..p.len(), p, g, target, tau);
    }

    /// Starts a step (counts it) and returns its coefficients, for a step taken range by
    /// range with `apply` (the bf16 mode packs each pair of weight rows right after its
    /// update, while they are in L1). Every element gets the same arithmetic either way.
    pub fn begin(&mut self) -> StepCoef {
        self.t += 1;
        let t = self.t as i32;
        let bc1 = 1.0 - self.beta1.powi(t);
        StepCoef {
            bc2_sqrt: (1.0 - self.beta2.powi(t)).sqrt(),
            step_size: self.lr / bc1,
        }
    }

    /// The step `k` over the elements `r` of `p` (and of `target` when given, whose whole
    /// buffer is indexed like `p`); `g` holds the gradient of exactly those elements.
    pub fn apply(
        &mut self,
        k: &StepCoef,
        r: std::ops::Range<usize>,
        p: &mut [f32],
        g: &[f32],
        target: Option<&mut [f32]>,
        tau: f32,
    ) {
        assert!(p.len() == self.m.len() && g.len() == r.len() && r.end <= p.len());
        assert!(target.as_ref().is_none_or(|t| t.len() == p.len()));
        let c = self.coef(k, tau);
        let (p, m, v) = (
            &mut p[r.clone()],
            &mut self.m[r.clone()],
            &mut self.v[r.clone()],
        );
        apply_to(&c, p, g, m, v, target.map(|t| &mut t[r]));
    }

    /// Step `k`'s constants with this optimiser's hyperparameters, for `apply_to`.
    pub fn coef(&self, k: &StepCoef, tau: f32) -> Coef {
        Coef {
            step_size: k.step_size,
            bc2_sqrt: k.bc2_sqrt,
            b1: self.beta1,
            b2: self.beta2,
            eps: self.eps,
            tau,
        }
    }
}

/// The step over slices of equal length: parameters `p`, gradient `g`, moments `m` and `v`
/// (and `t`, the target, when given); what `Adam::apply` runs on its own moments' range.
/// It lets disjoint ranges (one layer each) be stepped on different threads.
pub fn apply_to(
    c: &Coef,
    p: &mut [f32],
    g: &[f32],
    m: &mut [f32],
    v: &mut [f32],
    t: Option<&mut [f32]>,
) {
    assert!(g.len() == p.len() && m.len() == p.len() && v.len() == p.len());
    assert!(t.as_ref().is_none_or(|t| t.len() == p.len()));
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU has AVX-512F (checked just above).
        unsafe { sweep_avx512(c, p, g, m, v, t) };
        return;
    }
    sweep(c, p, g, m, v, t);
}

/// One step's constants (see `Adam::coef`).
#[derive(Debug, Clone, Copy)]
pub struct Coef {
    step_size: f32,
    bc2_sqrt: f32,
    b1: f32,
    b2: f32,
    eps: f32,
    tau: f32,
}

/// The fused Adam + soft-update loop. The same IEEE operations (no fused multiply-adds)
/// in every instantiation, so the AVX-512 one gives the baseline's bits, 16 lanes at a time
/// instead of 4: at SSE2 width the square root and division made the sweep compute-bound.
#[inline(always)]
fn sweep(c: &Coef, p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], t: Option<&mut [f32]>) {
    let (step_size, bc2_sqrt, b1, b2, eps, tau) =
        (c.step_size, c.bc2_sqrt, c.b1, c.b2, c.eps, c.tau);
    let update = |p: &mut f32, g: f32, m: &mut f32, v: &mut f32| {
        let mut mi = b1 * *m + (1.0 - b1) * g;
        let mut vi = b2 * *v + (1.0 - b2) * g * g;
        if mi.abs() < FLUSH {
            mi = 0.0;
        }
        if vi < FLUSH {
            vi = 0.0;
        }
        *m = mi;
        *v = vi;
        *p -= step_size * mi / (vi.sqrt() / bc2_sqrt + eps);
    };
    let pgmv = p.iter_mut().zip(g).zip(m).zip(v);
    match t {
        None => pgmv.for_each(|(((p, g), m), v)| update(p, *g, m, v)),
        Some(t) => pgmv.zip(t).for_each(|((((p, g), m), v), t)| {
            update(p, *g, m, v);
            *t = tau * *p + (1.0 - tau) * *t;
        }),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn sweep_avx512(
    c: &Coef,
    p: &mut [f32],
    g: &[f32],
    m: &mut [f32],
    v: &mut [f32],
    t: Option<&mut [f32]>,
) {
    sweep(c, p, g, m, v, t)
}

/// The per-step constants of one Adam step (see `Adam::begin`).
#[derive(Debug, Clone, Copy)]
pub struct StepCoef {
    step_size: f32,
    bc2_sqrt: f32,
}

/// θ' ← τ θ + (1 − τ) θ' (equations 4 and 5).
pub fn soft_update(target: &mut [f32], online: &[f32], tau: f32) {
    assert_eq!(target.len(), online.len());
    for (t, o) in target.iter_mut().zip(online) {
        *t = tau * o + (1.0 - tau) * *t;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_hand_computed_steps() {
        // Reference values by hand (and by torch.optim.Adam(lr=0.1) on p = [1.0, -2.0]):
        // step 1, g = [0.5, -1.0]: m̂ = g, v̂ = g², update = lr · g / (|g| + ε) ≈ lr · sign(g).
        let mut a = Adam::new(2, 0.1);
        let mut p = vec![1.0f32, -2.0];
        a.step(&mut p, &[0.5, -1.0]);
        assert!(
            (p[0] - 0.9).abs() < 1e-6 && (p[1] + 1.9).abs() < 1e-6,
            "{p:?}"
        );
        // Step 2, g = [0.1, 0.0]:
        // m = 0.9·0.05 + 0.1·0.1 = 0.055, m̂ = 0.055 / 0.19;
        // v = 0.999·0.00025 + 0.001·0.01 = 0.00026, v̂ = 0.00026 / (1 − 0.999²).
        a.step(&mut p, &[0.1, 0.0]);
        let mhat = 0.055f64 / 0.19;
        let vhat = 0.000_259_75f64 / (1.0 - 0.999f64 * 0.999);
        let want0 = 0.9 - 0.1 * mhat / (vhat.sqrt() + 1e-8);
        assert!(
            (f64::from(p[0]) - want0).abs() < 1e-6,
            "{} vs {want0}",
            p[0]
        );
        // Second coordinate: m = 0.9·(−0.1) = −0.09, v = 0.999·0.001.
        let mhat = -0.09f64 / 0.19;
        let vhat = 0.000_999f64 / (1.0 - 0.999f64 * 0.999);
        let want1 = -1.9 - 0.1 * mhat / (vhat.sqrt() + 1e-8);
        assert!(
            (f64::from(p[1]) - want1).abs() < 1e-6,
            "{} vs {want1}",
            p[1]
        );
        assert_eq!(a.t, 2);
    }

    #[test]
    fn zero_gradients_never_leave_subnormal_moments() {
        let mut a = Adam::new(1, 1e-3);
        let mut p = vec![0.0f32];
        a.step(&mut p, &[1e-3]);
        for _ in 0..2000 {
            a.step(&mut p, &[0.0]);
            assert!(a.m[0] == 0.0 || a.m[0].is_normal());
            assert!(a.v[0] == 0.0 || a.v[0].is_normal());
        }
        assert_eq!(a.m[0], 0.0);
    }

    #[test]
    fn fused_step_equals_step_then_soft_update() {
        let g: Vec<f32> = (0..50).map(|i| (i as f32 * 0.7).sin()).collect();
        let (mut p1, mut t1) = (vec![0.3f32; 50], vec![0.1f32; 50]);
        let (mut p2, mut t2) = (p1.clone(), t1.clone());
        let (mut a1, mut a2) = (Adam::new(50, 1e-2), Adam::new(50, 1e-2));
        for _ in 0..3 {
            a1.step(&mut p1, &g);
            soft_update(&mut t1, &p1, 0.01);
            a2.step_tracking(&mut p2, &g, Some(&mut t2), 0.01);
        }
        assert_eq!(p1, p2);
        assert_eq!(t1, t2);
    }

    #[test]
    fn soft_update_mixes() {
        let mut t = vec![1.0f32, 0.0];
        soft_update(&mut t, &[0.0, 2.0], 0.01);
        assert!((t[0] - 0.99).abs() < 1e-7 && (t[1] - 0.02).abs() < 1e-7);
    }
}
