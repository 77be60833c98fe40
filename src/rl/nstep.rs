//! n-step returns: the window between the environment and the replay memory that turns
//! one-step transitions into (s_t, a_t, r_t + γ r_{t+1} + … + γ^{n−1} r_{t+n−1}, s_{t+n}),
//! which the update bootstraps with γ^n (`Ddpg::update`). A collision's cost then reaches n
//! steps back through one bootstrap instead of through n.
//!
//! An episode that terminates (reach, collision) flushes its window: every pending start
//! gets the rewards up to the end and no bootstrap. One truncated by the step limit (or
//! abandoned, or cut by a map switch in the interactive session) drops its last
//! min(n − 1, steps) starts: their windows are short, and every bootstrapped transition in
//! the memory is bootstrapped with the same γ^n. Truncations are rare (the recipe's
//! selected actors time out in 0–1 % of the bundled maps' evaluation episodes, 3.5 % of the
//! generated ones: README).

use super::replay::Replay;

/// The last `n` steps' observations, actions and rewards, preallocated (a step allocates
/// nothing).
#[derive(Debug, Clone)]
pub struct NStep {
    n: usize,
    gamma: f64,
    obs_len: usize,
    obs: Vec<f32>,
    act: Vec<f32>,
    rew: Vec<f64>,
    /// Index of the oldest pending step, and how many are pending.
    head: usize,
    len: usize,
    /// Which pending steps are a demonstration's.
    demo: Vec<bool>,
}

impl NStep {
    pub fn new(n: usize, gamma: f64, obs_len: usize) -> NStep {
        assert!(n >= 1, "an n-step window needs n >= 1");
        NStep {
            n,
            gamma,
            obs_len,
            obs: vec![0.0; n * obs_len],
            act: vec![0.0; n],
            rew: vec![0.0; n],
            head: 0,
            len: 0,
            demo: vec![false; n],
        }
    }

    /// Forgets the pending steps (at the start of every episode).
    pub fn clear(&mut self) {
        self.head = 0;
        self.len = 0;
    }

    pub fn pending(&self) -> usize {
        self.len
    }

    /// One environment step: `obs`, the action, the reward, then `next` and how the step
    /// ended (`terminated`: reach or collision; `done`: the episode is over, by either or by
    /// the step limit). Pushes every transition the step completes into `replay`, marked a
    /// demonstration's when its first step was (`demo`).
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        replay: &mut Replay,
        obs: &[f32],
        act: f32,
        rew: f64,
        next: &[f32],
        terminated: bool,
        done: bool,
        demo: bool,
    ) {
        if self.n == 1 {
            // The paper's one-step transition, exactly as it always was stored.
            replay.push_marked(obs, act, rew as f32, next, terminated, demo);
            return;
        }
        let slot = (self.head + self.len) % self.n;
        self.obs[slot * self.obs_len..(slot + 1) * self.obs_len].copy_from_slice(obs);
        self.act[slot] = act;
        self.rew[slot] = rew;
        self.demo[slot] = demo;
        self.len += 1;
        if terminated {
            while self.len > 0 {
                self.emit(replay, next, true);
            }
        } else if self.len == self.n {
            self.emit(replay, next, false);
        }
        if done {
            self.clear();
        }
    }

    /// Pushes the oldest pending start with the rewards of every pending step after it,
    /// and drops it from the window.
    fn emit(&mut self, replay: &mut Replay, next: &[f32], terminated: bool) {
        let mut ret = 0.0;
        for k in (0..self.len).rev() {
            ret = self.rew[(self.head + k) % self.n] + self.gamma * ret;
        }
        let h = self.head;
        replay.push_marked(
            &self.obs[h * self.obs_len..(h + 1) * self.obs_len],
            self.act[h],
            ret as f32,
            next,
            terminated,
            self.demo[h],
        );
        self.head = (self.head + 1) % self.n;
        self.len -= 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Steps with observation [k], action k and reward r_k = k + 1, the episode ending at
    /// step `last` (`terminated` or truncated).
    fn run(n: usize, steps: usize, terminated: bool) -> Replay {
        let mut r = Replay::new(32, 1);
        let mut w = NStep::new(n, 0.5, 1);
        for k in 0..steps {
            let end = k + 1 == steps;
            let kf = k as f32;
            w.push(
                &mut r,
                &[kf],
                kf,
                kf as f64 + 1.0,
                &[kf + 1.0],
                end && terminated,
                end,
                false,
            );
        }
        assert_eq!(w.pending(), 0, "an episode's end leaves nothing pending");
        r
    }

    #[test]
    fn three_steps_sum_discounted_rewards_and_bootstrap_from_three_ahead() {
        // n = 3, γ = 0.5, rewards 1, 2, 3, 4, 5, 6; truncated after 6 steps.
        let r = run(3, 6, false);
        assert_eq!(
            r.len, 4,
            "the last n − 1 starts of a truncated episode are dropped"
        );
        for s in 0..4 {
            let want = (s + 1) as f32 + 0.5 * (s + 2) as f32 + 0.25 * (s + 3) as f32;
            assert_eq!(r.obs[s], s as f32);
            assert_eq!(r.act[s], s as f32);
            assert_eq!(r.rew[s], want, "start {s}");
            assert_eq!(r.next[s], (s + 3) as f32, "bootstraps from s + n");
            assert_eq!(r.term[s], 0.0);
        }
    }

    #[test]
    fn a_termination_flushes_every_start_without_bootstrap() {
        // Terminated at step 4 (rewards 1..=5): starts 0, 1, 2 had full windows; 3 and 4 get
        // what remains, all with the final observation and no bootstrap.
        let r = run(3, 5, true);
        assert_eq!(r.len, 5);
        assert_eq!(
            &r.term[..5],
            &[0.0, 0.0, 1.0, 1.0, 1.0],
            "starts 0, 1 bootstrap"
        );
        assert_eq!(r.rew[2], 3.0 + 0.5 * 4.0 + 0.25 * 5.0);
        assert_eq!(r.rew[3], 4.0 + 0.5 * 5.0);
        assert_eq!(r.rew[4], 5.0);
        assert_eq!(&r.next[2..5], &[5.0, 5.0, 5.0]);
        assert_eq!(&r.next[..2], &[3.0, 4.0]);
    }

    #[test]
    fn an_episode_shorter_than_the_window() {
        assert_eq!(
            run(4, 2, false).len,
            0,
            "truncated before any window filled"
        );
        let r = run(4, 2, true);
        assert_eq!(r.len, 2);
        assert_eq!((r.rew[0], r.rew[1]), (1.0 + 0.5 * 2.0, 2.0));
        assert_eq!(&r.term[..2], &[1.0, 1.0]);
    }

    #[test]
    fn one_step_is_the_plain_transition() {
        for terminated in [false, true] {
            let r = run(1, 3, terminated);
            assert_eq!(r.len, 3);
            assert_eq!(&r.rew[..3], &[1.0, 2.0, 3.0]);
            assert_eq!(&r.next[..3], &[1.0, 2.0, 3.0]);
            assert_eq!(r.term[2], if terminated { 1.0 } else { 0.0 });
        }
    }

    #[test]
    fn a_cleared_window_forgets_its_steps() {
        let mut r = Replay::new(8, 1);
        let mut w = NStep::new(3, 0.5, 1);
        w.push(&mut r, &[0.0], 0.0, 1.0, &[1.0], false, false, false);
        w.push(&mut r, &[1.0], 1.0, 1.0, &[2.0], false, false, false);
        w.clear();
        w.push(&mut r, &[9.0], 9.0, 1.0, &[10.0], true, true, false);
        assert_eq!(r.len, 1);
        assert_eq!((r.obs[0], r.rew[0]), (9.0, 1.0));
    }

    #[test]
    fn a_demonstrations_transitions_are_marked_and_the_next_episodes_are_not() {
        for n in [1, 3] {
            let mut r = Replay::new(32, 1).with_demos(true);
            let mut w = NStep::new(n, 0.5, 1);
            for (episode, demo) in [(0, true), (1, false)] {
                for k in 0..5 {
                    let x = (10 * episode + k) as f32;
                    w.push(&mut r, &[x], x, 1.0, &[x + 1.0], k == 4, k == 4, demo);
                }
            }
            assert_eq!(r.len, 10, "n = {n}");
            for i in 0..r.len {
                // Each slot's observation tells its episode.
                let want = if r.obs[i] < 10.0 { 1.0 } else { 0.0 };
                assert_eq!(r.demo[i], want, "n = {n}, slot {i}");
            }
        }
        // A memory that does not mark holds no marks.
        let mut r = Replay::new(4, 1);
        NStep::new(1, 0.5, 1).push(&mut r, &[0.0], 0.0, 1.0, &[1.0], true, true, true);
        assert!(r.demo.is_empty());
    }
}
