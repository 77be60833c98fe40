//! The replay memory: a ring of transitions in flat buffers, sampled with replacement into a
//! preallocated batch: uniformly (the paper), or in proportion to each transition's last TD
//! error (`train.ddpg.priority_alpha` > 0, `rl::priority`).

use super::priority::Priorities;
use rand::RngExt;

#[derive(Debug, Clone, PartialEq)]
pub struct Replay {
    pub capacity: usize,
    pub obs_len: usize,
    pub obs: Vec<f32>,
    pub next: Vec<f32>,
    pub act: Vec<f32>,
    pub rew: Vec<f32>,
    /// 1.0 where the episode terminated (reach, collision): no bootstrap.
    pub term: Vec<f32>,
    pub len: usize,
    /// Where the next transition goes.
    pub pos: usize,
    /// Prioritised replay's priorities (none: uniform sampling).
    pub priorities: Option<Priorities>,
    /// 1.0 where the transition is a demonstration's (`train.demos`); empty when the run
    /// has none.
    pub demo: Vec<f32>,
}

/// A sampled batch (row-major), sized once.
#[derive(Debug, Clone)]
pub struct Batch {
    pub n: usize,
    pub obs: Vec<f32>,
    pub next: Vec<f32>,
    pub act: Vec<f32>,
    pub rew: Vec<f32>,
    pub term: Vec<f32>,
    /// TD3's target-policy smoothing noise, one clipped draw per sample (zero for DDPG).
    pub smooth: Vec<f32>,
    /// The replay slot each sample came from, for its new priority after the update.
    pub idx: Vec<usize>,
    /// Each sample's importance weight on the critic's loss: 1 when sampled uniformly.
    pub weight: Vec<f32>,
    /// The critic's auxiliary target for each sample (`train.ddpg.aux_clearance`; the
    /// trainer fills it from `next`, and leaves it 0 without the head).
    pub aux: Vec<f32>,
    /// 1.0 where the sample is a demonstration's (0 in a run without them).
    pub demo: Vec<f32>,
}

impl Batch {
    pub fn new(n: usize, obs_len: usize) -> Batch {
        Batch {
            n,
            obs: vec![0.0; n * obs_len],
            next: vec![0.0; n * obs_len],
            act: vec![0.0; n],
            smooth: vec![0.0; n],
            rew: vec![0.0; n],
            term: vec![0.0; n],
            idx: vec![0; n],
            weight: vec![1.0; n],
            aux: vec![0.0; n],
            demo: vec![0.0; n],
        }
    }
}

impl Replay {
    pub fn new(capacity: usize, obs_len: usize) -> Replay {
        Replay {
            capacity,
            obs_len,
            obs: vec![0.0; capacity * obs_len],
            next: vec![0.0; capacity * obs_len],
            act: vec![0.0; capacity],
            rew: vec![0.0; capacity],
            term: vec![0.0; capacity],
            len: 0,
            pos: 0,
            priorities: None,
            demo: Vec::new(),
        }
    }

    /// Marking which transitions are demonstrations' (`train.demos` > 0).
    pub fn with_demos(mut self, on: bool) -> Replay {
        self.demo = if on {
            vec![0.0; self.capacity]
        } else {
            Vec::new()
        };
        self
    }

    /// With prioritised replay at exponent `alpha` (0: uniform, and no tree).
    pub fn with_priorities(mut self, alpha: f64) -> Replay {
        self.priorities = (alpha > 0.0).then(|| Priorities::new(self.capacity, alpha));
        self
    }

    pub fn push(&mut self, obs: &[f32], act: f32, rew: f32, next: &[f32], terminated: bool) {
        self.push_marked(obs, act, rew, next, terminated, false);
    }

    /// `push`, marking the transition a demonstration's or not (in a memory that marks).
    pub fn push_marked(
        &mut self,
        obs: &[f32],
        act: f32,
        rew: f32,
        next: &[f32],
        terminated: bool,
        demo: bool,
    ) {
        let n = self.obs_len;
        let i = self.pos;
        if let Some(d) = self.demo.get_mut(i) {
            *d = if demo { 1.0 } else { 0.0 };
        }
        self.obs[i * n..(i + 1) * n].copy_from_slice(obs);
        self.next[i * n..(i + 1) * n].copy_from_slice(next);
        self.act[i] = act;
        self.rew[i] = rew;
        self.term[i] = if terminated { 1.0 } else { 0.0 };
        if let Some(p) = &mut self.priorities {
            p.set(i, p.max);
        }
        self.pos = (self.pos + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Fills `out` with `out.n` transitions. Prioritised, `beta` is the importance weights'
    /// exponent (unused when uniform).
    pub fn sample(&self, rng: &mut impl rand::Rng, beta: f64, out: &mut Batch) {
        assert!(self.len > 0, "sampling an empty replay memory");
        if let Some(p) = &self.priorities {
            p.sample(self.len, beta, rng, &mut out.idx, &mut out.weight);
        }
        let n = self.obs_len;
        for r in 0..out.n {
            let i = match self.priorities {
                Some(_) => out.idx[r],
                None => rng.random_range(0..self.len),
            };
            out.idx[r] = i;
            out.obs[r * n..(r + 1) * n].copy_from_slice(&self.obs[i * n..(i + 1) * n]);
            out.next[r * n..(r + 1) * n].copy_from_slice(&self.next[i * n..(i + 1) * n]);
            out.act[r] = self.act[i];
            out.rew[r] = self.rew[i];
            out.term[r] = self.term[i];
            if let Some(&d) = self.demo.get(i) {
                out.demo[r] = d;
            }
        }
    }

    /// After an update: each sampled slot's priority from its TD error `δ = Q − y`
    /// (nothing to do when uniform).
    pub fn reprioritise(&mut self, idx: &[usize], td_errors: impl Iterator<Item = f32>) {
        if let Some(p) = &mut self.priorities {
            for (&i, e) in idx.iter().zip(td_errors) {
                p.set_error(i, e);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn ring_overwrites_the_oldest() {
        let mut r = Replay::new(3, 2);
        for k in 0..5 {
            let k = k as f32;
            r.push(&[k, k], k, k, &[k + 1.0, k + 1.0], k == 4.0);
        }
        assert_eq!((r.len, r.pos), (3, 2));
        // Slots hold transitions 3, 4, 2 (0 and 1 were overwritten).
        assert_eq!(r.act, vec![3.0, 4.0, 2.0]);
        assert_eq!(r.term, vec![0.0, 1.0, 0.0]);
        assert_eq!(&r.next[2..4], &[5.0, 5.0]);
        let mut b = Batch::new(64, 2);
        r.sample(&mut rand_chacha::ChaCha8Rng::seed_from_u64(1), 0.0, &mut b);
        for i in 0..64 {
            assert!([2.0, 3.0, 4.0].contains(&b.act[i]));
            assert_eq!(b.obs[2 * i], b.act[i]);
            assert_eq!(b.next[2 * i], b.act[i] + 1.0);
            assert_eq!(b.term[i], if b.act[i] == 4.0 { 1.0 } else { 0.0 });
        }
    }

    #[test]
    fn prioritised_sampling_favours_large_errors_and_new_transitions_start_at_the_largest() {
        let mut r = Replay::new(4, 1).with_priorities(1.0);
        for k in 0..3 {
            let k = k as f32;
            r.push(&[k], k, 0.0, &[k], false);
        }
        let p = r.priorities.as_ref().unwrap();
        assert_eq!(&p.leaf, &[1.0, 1.0, 1.0, 0.0]);
        // Slot 1's error is far the largest; slot 3 was never written and is never drawn.
        r.reprioritise(&[0, 1, 2], [0.0, 9.0, 0.0].into_iter());
        let mut b = Batch::new(8, 1);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut ones = 0;
        for _ in 0..100 {
            r.sample(&mut rng, 1.0, &mut b);
            for s in 0..8 {
                assert!(b.idx[s] < 3);
                assert_eq!(b.act[s], b.idx[s] as f32);
                ones += usize::from(b.idx[s] == 1);
                // β = 1: each weighs p_min / p_i over the batch's priorities.
                let leaf = &r.priorities.as_ref().unwrap().leaf;
                let least = b.idx.iter().map(|&j| leaf[j]).fold(f32::MAX, f32::min);
                assert!((b.weight[s] - least / leaf[b.idx[s]]).abs() < 1e-6);
            }
        }
        assert!(ones > 790, "slot 1 drawn {ones} of 800 times");
        // A new transition takes the largest priority so far (9.001).
        r.push(&[3.0], 3.0, 0.0, &[3.0], false);
        let p = r.priorities.as_ref().unwrap();
        assert_eq!(p.leaf[3], p.leaf[1]);
    }

    #[test]
    fn uniform_sampling_weighs_every_sample_one_and_records_its_slot() {
        let mut r = Replay::new(5, 1);
        for k in 0..5 {
            r.push(&[k as f32], k as f32, 0.0, &[0.0], false);
        }
        let mut b = Batch::new(16, 1);
        r.sample(&mut rand_chacha::ChaCha8Rng::seed_from_u64(2), 0.7, &mut b);
        assert!(b.weight.iter().all(|&w| w == 1.0));
        for s in 0..16 {
            assert_eq!(b.act[s], b.idx[s] as f32);
        }
        let before = r.clone();
        r.reprioritise(&b.idx, std::iter::repeat(1.0));
        assert_eq!(r, before);
    }
}
