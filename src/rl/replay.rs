//! The replay memory: a ring of transitions in flat buffers, sampled uniformly with
//! replacement into a preallocated batch.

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
        }
    }

    pub fn push(&mut self, obs: &[f32], act: f32, rew: f32, next: &[f32], terminated: bool) {
        let n = self.obs_len;
        let i = self.pos;
        self.obs[i * n..(i + 1) * n].copy_from_slice(obs);
        self.next[i * n..(i + 1) * n].copy_from_slice(next);
        self.act[i] = act;
        self.rew[i] = rew;
        self.term[i] = if terminated { 1.0 } else { 0.0 };
        self.pos = (self.pos + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    pub fn sample(&self, rng: &mut impl rand::Rng, out: &mut Batch) {
        assert!(self.len > 0, "sampling an empty replay memory");
        let n = self.obs_len;
        for r in 0..out.n {
            let i = rng.random_range(0..self.len);
            out.obs[r * n..(r + 1) * n].copy_from_slice(&self.obs[i * n..(i + 1) * n]);
            out.next[r * n..(r + 1) * n].copy_from_slice(&self.next[i * n..(i + 1) * n]);
            out.act[r] = self.act[i];
            out.rew[r] = self.rew[i];
            out.term[r] = self.term[i];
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
        r.sample(&mut rand_chacha::ChaCha8Rng::seed_from_u64(1), &mut b);
        for i in 0..64 {
            assert!([2.0, 3.0, 4.0].contains(&b.act[i]));
            assert_eq!(b.obs[2 * i], b.act[i]);
            assert_eq!(b.next[2 * i], b.act[i] + 1.0);
            assert_eq!(b.term[i], if b.act[i] == 4.0 { 1.0 } else { 0.0 });
        }
    }
}
