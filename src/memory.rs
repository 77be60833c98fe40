//! The actor's short memory (`train.net.past_scans`, `train.net.past_stride`): the
//! simulator's observation followed by the laser inputs of a few earlier steps, so that a
//! network sees what one scan does not hold (what it has just passed, how the ranges moved as
//! it turned). Built the same way by the trainer and by a policy's controller, from the
//! observations of one episode in order; the simulator knows nothing of it.
//!
//! Layout of the input (`obs_len + past · beams` floats): the observation as the simulator
//! gives it (`beams` ranges, then the 3 target inputs), then for `i = 1 … past` the range
//! inputs of `i · stride` steps ago less the current ones, beam by beam. Before an episode
//! has that many steps, the oldest scan it has (its first) stands in.
//!
//! Differences, not the scans themselves: copies of ranges near 1 pull an Adam-stepped first
//! layer's pre-activations in step with the current ones, and an actor fed the raw scans
//! (`train.net.past_scans = 2`, seed 1 of experiment 5) sat saturated at ±1 for its first
//! 800 episodes, where experiment 5's seeds leave saturation within 100. A difference is 0
//! where nothing moved (every earlier scan at an episode's start), and says directly how the
//! ranges moved.

#[derive(Debug, Clone)]
pub struct ScanMemory {
    beams: usize,
    obs_len: usize,
    past: usize,
    stride: usize,
    /// The last `past · stride` scans before the current one, a ring written at `next`.
    ring: Vec<f32>,
    next: usize,
    /// Steps since the episode's first observation, and that observation's scan (which
    /// stands in for the scans before it: the ring is not filled at a start, so a start
    /// costs `past` scans' copies, not the ring's).
    steps: usize,
    first: Vec<f32>,
    input: Vec<f32>,
    previous: Vec<f32>,
}

impl ScanMemory {
    /// A memory of `past` earlier scans, `stride` (≥ 1) steps apart, for observations of
    /// `beams` (≥ 1) ranges and 3 target inputs.
    pub fn new(beams: usize, past: usize, stride: usize) -> ScanMemory {
        assert!(
            beams > 0 && stride > 0,
            "a memory of {beams} beams, stride {stride}"
        );
        let obs_len = beams + 3;
        let len = obs_len + past * beams;
        ScanMemory {
            beams,
            obs_len,
            past,
            stride,
            ring: vec![0.0; past * stride * beams],
            next: 0,
            steps: 0,
            first: vec![0.0; beams],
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
        assert_eq!(obs.len(), self.obs_len, "an observation of another layout");
        self.first.copy_from_slice(&obs[..self.beams]);
        self.steps = 0;
        self.next = 0;
        self.fill(obs);
        &self.input
    }

    /// The episode's next observation; the input before it becomes [`ScanMemory::previous`].
    pub fn push(&mut self, obs: &[f32]) -> &[f32] {
        assert_eq!(obs.len(), self.obs_len, "an observation of another layout");
        std::mem::swap(&mut self.input, &mut self.previous);
        let b = self.beams;
        if !self.ring.is_empty() {
            let at = self.next * b;
            self.ring[at..at + b].copy_from_slice(&self.previous[..b]);
            self.next = (self.next + 1) % (self.ring.len() / b);
        }
        self.steps += 1;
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
        self.input[..n].copy_from_slice(obs);
        let depth = self.ring.len() / b;
        for i in 1..=self.past {
            let ago = i * self.stride;
            let out = n + (i - 1) * b;
            let scan = if ago > self.steps {
                &self.first[..]
            } else {
                // The scan `ago` steps back was written `ago` slots before `next`.
                let slot = (self.next + depth - ago) % depth;
                &self.ring[slot * b..(slot + 1) * b]
            };
            for ((x, &then), &now) in self.input[out..out + b].iter_mut().zip(scan).zip(&obs[..b]) {
                *x = then - now;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An observation of 2 beams whose ranges read `t` and `2t + 0.5`, and target inputs 9.
    fn obs(t: f32) -> [f32; 5] {
        [t, 2.0 * t + 0.5, 9.0, 9.0, 9.0]
    }

    #[test]
    fn no_past_scans_is_the_observation_itself() {
        let mut m = ScanMemory::new(2, 0, 1);
        assert_eq!(m.start(&obs(1.0)), obs(1.0));
        assert_eq!(m.push(&obs(2.0)), obs(2.0));
        assert_eq!(m.previous(), obs(1.0));
    }

    #[test]
    fn past_scans_are_earlier_ranges_stride_apart_less_the_current_ones() {
        let mut m = ScanMemory::new(2, 2, 3);
        assert_eq!(m.input_len(), 5 + 4);
        // At the start the first scan stands in for every earlier one: nothing moved.
        assert_eq!(
            m.start(&obs(0.0)),
            [0.0, 0.5, 9.0, 9.0, 9.0, 0.0, 0.0, 0.0, 0.0]
        );
        for t in 1..=9 {
            let input = m.push(&obs(t as f32)).to_vec();
            let now = t as f32;
            // Steps back from step `at`, the first scan standing in before the episode.
            let moved = |at: i32, k: i32| ((at - k).max(0) - at) as f32;
            let want = [
                now,
                2.0 * now + 0.5,
                9.0,
                9.0,
                9.0,
                moved(t, 3),
                2.0 * moved(t, 3),
                moved(t, 6),
                2.0 * moved(t, 6),
            ];
            assert_eq!(input, want, "step {t}");
            // The input before this step's is kept for the transition.
            let before = (t - 1) as f32;
            assert_eq!(m.previous()[..2], [before, 2.0 * before + 0.5]);
            assert_eq!(m.previous()[5..7], [moved(t - 1, 3), 2.0 * moved(t - 1, 3)]);
        }
    }

    #[test]
    fn a_new_episode_forgets_the_last() {
        let mut m = ScanMemory::new(2, 1, 1);
        m.start(&obs(0.0));
        m.push(&obs(1.0));
        m.push(&obs(2.0));
        assert_eq!(m.start(&obs(7.0))[5..], [0.0, 0.0]);
        assert_eq!(m.push(&obs(8.0))[5..], [-1.0, -2.0]);
    }
}
