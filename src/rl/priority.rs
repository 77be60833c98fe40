//! Prioritised replay's bookkeeping (Schaul et al., 2016, the proportional variant): a
//! priority per replay slot in a sum tree, sampled in proportion, and the importance weights
//! that undo the bias. Not in the paper (`train.ddpg.priority_alpha` = 0 leaves it out).
//!
//! The leaves are f32 (what a checkpoint stores) and the sums f64, each recomputed from its two
//! children whenever a leaf changes rather than adjusted by a difference, so they hold no
//! drift and a tree rebuilt from its leaves is the same tree bit for bit.

use rand::RngExt;

/// Added to |δ| so that no stored transition falls to probability 0 (rewards here are of
/// order 0.1–5, so 1e-3 is far below any error that matters).
pub const PRIORITY_EPS: f64 = 1e-3;

#[derive(Debug, Clone, PartialEq)]
pub struct Priorities {
    /// The exponent α on `|δ| + ε` (0 would be uniform; the trainer then builds no tree).
    pub alpha: f64,
    /// Each slot's priority `p_i = (|δ_i| + ε)^α`; 0 for a slot never written.
    pub leaf: Vec<f32>,
    /// `sum[size + i]` is `leaf[i]`, `sum[k]` is `sum[2k] + sum[2k + 1]`; `sum[1]` the total.
    sum: Vec<f64>,
    size: usize,
    /// The largest priority given so far: what a new transition gets, so that it is sampled
    /// at least once soon after it arrives.
    pub max: f32,
}

impl Priorities {
    pub fn new(capacity: usize, alpha: f64) -> Priorities {
        let size = capacity.max(1).next_power_of_two();
        Priorities {
            alpha,
            leaf: vec![0.0; capacity],
            sum: vec![0.0; 2 * size],
            size,
            max: 1.0,
        }
    }

    pub fn total(&self) -> f64 {
        self.sum[1]
    }

    /// Slot `i` takes priority `p`.
    pub fn set(&mut self, i: usize, p: f32) {
        self.leaf[i] = p;
        let mut k = self.size + i;
        self.sum[k] = f64::from(p);
        while k > 1 {
            k /= 2;
            self.sum[k] = self.sum[2 * k] + self.sum[2 * k + 1];
        }
        self.max = self.max.max(p);
    }

    /// A TD error's priority `(|δ| + ε)^α`.
    fn of_error(td_error: f32, alpha: f64) -> f32 {
        (f64::from(td_error).abs() + PRIORITY_EPS).powf(alpha) as f32
    }

    /// The smallest priority an error gives (δ = 0).
    fn least(alpha: f64) -> f32 {
        Self::of_error(0.0, alpha)
    }

    /// Slot `i`'s priority from its TD error.
    pub fn set_error(&mut self, i: usize, td_error: f32) {
        self.set(i, Self::of_error(td_error, self.alpha));
    }

    /// After the leaves were written from outside (a checkpoint): every sum again, bottom up.
    /// Refuses a priority that is negative or not finite, and one set on a slot at or past
    /// `len` (never written, so it must be 0).
    pub fn rebuild(&mut self, len: usize, max: f32) -> Result<(), String> {
        if !(max.is_finite() && max > 0.0) {
            return Err(format!("the largest replay priority {max} is not positive"));
        }
        let least = Self::least(self.alpha);
        for (i, &p) in self.leaf.iter().enumerate() {
            if !(p.is_finite() && p >= 0.0 && p <= max) {
                return Err(format!(
                    "replay priority {p} at slot {i} is not in [0, {max}] (the largest recorded)"
                ));
            }
            if i >= len && p != 0.0 {
                return Err(format!(
                    "replay priority {p} at slot {i}, past the {len} transitions held"
                ));
            }
            if i < len && p < least {
                return Err(format!(
                    "replay priority {p} at slot {i}, below (0 + {PRIORITY_EPS})^{} = {least}, \
                     the least an error gives",
                    self.alpha
                ));
            }
        }
        self.sum.fill(0.0);
        for (i, &p) in self.leaf.iter().enumerate() {
            self.sum[self.size + i] = f64::from(p);
        }
        for k in (1..self.size).rev() {
            self.sum[k] = self.sum[2 * k] + self.sum[2 * k + 1];
        }
        self.max = max;
        Ok(())
    }

    /// The slot where the running sum of priorities passes `u` (0 ≤ u < total). Never a slot
    /// of priority 0, whatever the rounding: a subtree summing to 0 is not entered.
    pub fn find(&self, mut u: f64) -> usize {
        let mut k = 1;
        while k < self.size {
            let left = self.sum[2 * k];
            if u < left || self.sum[2 * k + 1] == 0.0 {
                k *= 2;
            } else {
                u -= left;
                k = 2 * k + 1;
            }
        }
        k - self.size
    }

    /// Draws `idx.len()` slots, one from each of as many equal slices of the total (stratified,
    /// as Schaul et al. do), and their importance weights `(len · P(i))^−β` divided by the
    /// batch's largest: `(p_min / p_i)^β`, in f64, exactly 1 for the batch's smallest
    /// priority. `len` is the slots held, which the ring fills from 0, so no slot at or past
    /// it has a priority and none is drawn.
    pub fn sample(
        &self,
        len: usize,
        beta: f64,
        rng: &mut impl rand::Rng,
        idx: &mut [usize],
        weight: &mut [f32],
    ) {
        let total = self.total();
        assert!(total > 0.0, "sampling an empty prioritised replay memory");
        let slice = total / idx.len() as f64;
        let mut smallest = f32::INFINITY;
        for (r, i) in idx.iter_mut().enumerate() {
            let u = ((r as f64 + rng.random::<f64>()) * slice).min(total);
            *i = self.find(u);
            debug_assert!(*i < len && self.leaf[*i] > 0.0);
            smallest = smallest.min(self.leaf[*i]);
        }
        for (&i, w) in idx.iter().zip(weight.iter_mut()) {
            *w = (f64::from(smallest) / f64::from(self.leaf[i])).powf(beta) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn sums_match_the_leaves_after_any_writes_and_a_rebuild_repeats_them() {
        let mut p = Priorities::new(13, 0.6);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..200 {
            let i = rng.random_range(0..13);
            p.set(i, rng.random_range(0.02f32..2.0));
        }
        let brute: f64 = p.leaf.iter().map(|&x| f64::from(x)).sum();
        assert!((p.total() - brute).abs() < 1e-12 * brute);
        let mut q = p.clone();
        q.sum.fill(7.0);
        q.rebuild(13, p.max).unwrap();
        assert_eq!(q, p);
    }

    #[test]
    fn find_walks_to_the_slot_holding_the_running_sum() {
        let mut p = Priorities::new(5, 1.0);
        for (i, x) in [1.0, 0.0, 2.0, 0.5, 0.5].into_iter().enumerate() {
            p.set(i, x);
        }
        // Running sums: [0, 1) slot 0, slot 1 empty, [1, 3) slot 2, [3, 3.5) 3, [3.5, 4) 4.
        for (u, want) in [
            (0.0, 0),
            (0.99, 0),
            (1.0, 2),
            (2.99, 2),
            (3.0, 3),
            (3.6, 4),
            (3.999, 4),
        ] {
            assert_eq!(p.find(u), want, "u = {u}");
        }
        // Past the total (rounding) lands on the last slot with a priority, not an empty one.
        assert_eq!(p.find(4.5), 4);
    }

    #[test]
    fn sampling_follows_the_priorities_and_weights_undo_them() {
        let mut p = Priorities::new(4, 1.0);
        let prio = [1.0, 2.5, 3.0, 3.5];
        for (i, x) in prio.into_iter().enumerate() {
            p.set(i, x);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        // Seven slices of the total 10 end inside slots, so which slot a slice's draw lands
        // in is up to the draw.
        let (mut idx, mut w) = (vec![0; 7], vec![0.0; 7]);
        let mut count = [0u32; 4];
        for _ in 0..6000 {
            p.sample(4, 0.5, &mut rng, &mut idx, &mut w);
            let smallest = idx.iter().map(|&j| prio[j]).fold(f32::MAX, f32::min);
            for (&i, &wi) in idx.iter().zip(&w) {
                count[i] += 1;
                // w ∝ (1/p_i)^β, the batch's smallest p at exactly 1.
                let want = (smallest / prio[i]).sqrt();
                assert!((wi - want).abs() < 1e-6 && wi <= 1.0, "{wi} against {want}");
                if prio[i] == smallest {
                    assert_eq!(wi, 1.0);
                }
            }
        }
        // Slot i holds p_i / 10 of the mass, of 42 000 draws.
        for (i, &c) in count.iter().enumerate() {
            let want = 4200.0 * f64::from(prio[i]);
            assert!(
                (f64::from(c) - want).abs() < 0.03 * want,
                "slot {i}: {c} of 42 000"
            );
        }
    }

    #[test]
    fn beta_zero_weighs_every_sample_alike_and_errors_set_priorities_by_alpha() {
        let mut p = Priorities::new(3, 0.5);
        p.set_error(0, -0.999);
        p.set_error(1, 3.999);
        p.set_error(2, 0.0);
        assert_eq!(p.leaf[0], 1.0);
        assert_eq!(p.leaf[1], 2.0);
        assert!((f64::from(p.leaf[2]) - PRIORITY_EPS.sqrt()).abs() < 1e-8);
        assert_eq!(p.max, 2.0);
        let (mut idx, mut w) = (vec![0; 6], vec![0.0; 6]);
        p.sample(3, 0.0, &mut ChaCha8Rng::seed_from_u64(1), &mut idx, &mut w);
        assert!(w.iter().all(|&x| x == 1.0));
    }

    #[test]
    fn a_rebuild_refuses_what_no_run_writes() {
        let mut p = Priorities::new(4, 0.6);
        p.leaf.copy_from_slice(&[1.0, 0.5, 0.0, 0.0]);
        assert!(p.rebuild(2, 1.0).is_ok());
        for (leaf, len, max, what) in [
            ([1.0, f32::NAN, 0.0, 0.0], 2, 1.0, "not in"),
            ([1.0, -0.5, 0.0, 0.0], 2, 1.0, "not in"),
            ([1.0, 2.0, 0.0, 0.0], 2, 1.0, "not in"),
            ([1.0, 0.5, 0.3, 0.0], 2, 1.0, "past the 2"),
            ([1.0, 0.0, 0.0, 0.0], 2, 1.0, "the least an error gives"),
            ([1.0, 1e-4, 0.0, 0.0], 2, 1.0, "the least an error gives"),
            ([1.0, 0.5, 0.0, 0.0], 2, f32::INFINITY, "not positive"),
        ] {
            p.leaf.copy_from_slice(&leaf);
            let e = p.rebuild(len, max).unwrap_err();
            assert!(e.contains(what), "{e}");
        }
    }
}
