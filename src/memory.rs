//! The actor's short memory (`train.net.past_scans`, `train.net.past_stride`): the
//! simulator's observation followed by the laser inputs of a few earlier steps, so that a
//! network sees what one scan does not hold (what it has just passed, how the ranges moved as
//! it turned). Built the same way by the trainer and by a policy's controller, from the
//! observations of one episode in order; the simulator knows nothing of it.
//!
//! Layout of the input (`obs_len + past · beams` floats): the observation as the simulator
//! gives it (`beams` ranges, then the 3 target inputs), then for `i = 1 … past` the ranges of
//! `i · stride` steps ago. Before an episode has that many steps, the oldest scan it has
//! (its first) stands in.

#[derive(Debug, Clone)]
pub struct ScanMemory {
    beams: usize,
    obs_len: usize,
    past: usize,
    stride: usize,
    /// The last `past · stride` scans before the current one, a ring written at `next`.
    ring: Vec<f32>,
    next: usize,
    input: Vec<f32>,
    previous: Vec<f32>,
}

impl ScanMemory {
    /// A memory of `past` earlier scans, `stride` steps apart, for observations of `beams`
    /// ranges and 3 target inputs.
    pub fn new(beams: usize, past: usize, stride: usize) -> ScanMemory {
        let obs_len = beams + 3;
        let depth = past * stride.max(1);
        let len = obs_len + past * beams;
        ScanMemory {
            beams,
            obs_len,
            past,
            stride: stride.max(1),
            ring: vec![0.0; depth * beams],
            next: 0,
            input: vec![0.0; len],
            previous: vec![0.0; len],
        }
    }

    /// Floats in the input a network reads.
    pub fn input_len(&self) -> usize {
        self.input.len()
    }

    /// A new episode whose first observation is `obs`: every earlier scan is this one.
    pub fn start(&mut self, obs: &[f32]) -> &[f32] {
        let b = self.beams;
        for slot in self.ring.chunks_exact_mut(b) {
            slot.copy_from_slice(&obs[..b]);
        }
        self.next = 0;
        self.fill(obs);
        &self.input
    }

    /// The episode's next observation; the input before it becomes [`ScanMemory::previous`].
    pub fn push(&mut self, obs: &[f32]) -> &[f32] {
        std::mem::swap(&mut self.input, &mut self.previous);
        let b = self.beams;
        if !self.ring.is_empty() {
            let at = self.next * b;
            self.ring[at..at + b].copy_from_slice(&self.previous[..b]);
            self.next = (self.next + 1) % (self.ring.len() / b);
        }
        self.fill(obs);
        &self.input
    }

    /// The input for the current observation.
    pub fn input(&self) -> &[f32] {
        &self.input
    }

    /// The input for the observation before the current one (after a [`ScanMemory::push`]).
    pub fn previous(&self) -> &[f32] {
        &self.previous
    }

    fn fill(&mut self, obs: &[f32]) {
        let (b, n) = (self.beams, self.obs_len);
        self.input[..n].copy_from_slice(&obs[..n]);
        let depth = self.ring.len() / b.max(1);
        for i in 1..=self.past {
            // The scan `i · stride` steps ago was written `i · stride` slots before `next`.
            let slot = (self.next + depth - i * self.stride) % depth;
            let out = n + (i - 1) * b;
            self.input[out..out + b].copy_from_slice(&self.ring[slot * b..(slot + 1) * b]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An observation of 2 beams whose ranges read `t` and `t + 0.5`, and target inputs 9.
    fn obs(t: f32) -> [f32; 5] {
        [t, t + 0.5, 9.0, 9.0, 9.0]
    }

    #[test]
    fn no_past_scans_is_the_observation_itself() {
        let mut m = ScanMemory::new(2, 0, 1);
        assert_eq!(m.start(&obs(1.0)), obs(1.0));
        assert_eq!(m.push(&obs(2.0)), obs(2.0));
        assert_eq!(m.previous(), obs(1.0));
    }

    #[test]
    fn past_scans_are_the_ranges_of_earlier_steps_stride_apart() {
        let mut m = ScanMemory::new(2, 2, 3);
        assert_eq!(m.input_len(), 5 + 4);
        // At the start the first scan stands in for every earlier one.
        assert_eq!(
            m.start(&obs(0.0)),
            [0.0, 0.5, 9.0, 9.0, 9.0, 0.0, 0.5, 0.0, 0.5]
        );
        for t in 1..=9 {
            let input = m.push(&obs(t as f32)).to_vec();
            let ago = |k: i32| (t - k).max(0) as f32;
            let want = [
                t as f32,
                t as f32 + 0.5,
                9.0,
                9.0,
                9.0,
                ago(3),
                ago(3) + 0.5,
                ago(6),
                ago(6) + 0.5,
            ];
            assert_eq!(input, want, "step {t}");
            // The input before this step's is kept for the transition.
            let before = (t - 1) as f32;
            assert_eq!(m.previous()[..2], [before, before + 0.5]);
            assert_eq!(m.previous()[5..7], [ago(4), ago(4) + 0.5]);
        }
    }

    #[test]
    fn a_new_episode_forgets_the_last() {
        let mut m = ScanMemory::new(2, 1, 1);
        m.start(&obs(0.0));
        m.push(&obs(1.0));
        m.push(&obs(2.0));
        assert_eq!(m.start(&obs(7.0))[5..], [7.0, 7.5]);
        assert_eq!(m.push(&obs(8.0))[5..], [7.0, 7.5]);
    }
}
