//! Shadow actors (`train.shadow_actors`): more actors, each from its own initialisation,
//! trained on every update's sample against the one critic exactly as the actor is (eq. 3),
//! but never acting and never feeding the critic's target. The run's episodes, critic and
//! actor are what they are without them; what they add is members for an ensemble whose
//! disagreement comes from the initialisation alone, at the price of one actor update each.

use super::config::TrainConfig;
use crate::nn::{ActorCache, ActorNet, Adam, CriticCache, CriticNet};

#[derive(Debug, Clone)]
pub struct Shadow {
    pub p: Vec<f32>,
    /// The average of its weights (`train.actor_average` > 0), kept as the actor's is: the
    /// weights that stand for it in the ensemble.
    pub avg: Option<Vec<f32>>,
    g: Vec<f32>,
    pub adam: Adam,
    actor_c: ActorCache,
    critic_c: CriticCache,
    a_pi: Vec<f32>,
    da: Vec<f32>,
}

impl Shadow {
    /// Shadow `index` (from 0) of a run seeded `seed` under `t`: its own stream of the
    /// initialisation, keyed past the actor's, so the run's own draws are unchanged.
    pub fn new(
        actor: &ActorNet,
        critic: &CriticNet,
        t: &TrainConfig,
        seed: u64,
        index: usize,
    ) -> Shadow {
        let mut rng = crate::seed::rng(seed, crate::seed::Stream::Init, 1 + index as u64, 0);
        let mut p = vec![0.0; actor.n_params];
        actor.init(&mut p, &mut rng, t.net.output_init as f32);
        let batch = t.ddpg.batch;
        Shadow {
            g: vec![0.0; actor.n_params],
            adam: Adam::new(actor.n_params, t.ddpg.actor_lr as f32),
            actor_c: actor.cache(batch),
            critic_c: critic.cache(batch),
            a_pi: vec![0.0; batch],
            da: vec![0.0; batch],
            avg: (t.actor_average > 0.0).then(|| p.clone()),
            p,
        }
    }

    /// The weights that stand for it: the average when one is kept.
    pub fn params(&self) -> &[f32] {
        self.avg.as_deref().unwrap_or(&self.p)
    }

    /// One step of eq. 3 on the sample's observations `obs` (batch × obs_len): ascend
    /// mean Q(s, μ_shadow(s)) through the critic's parameters `critic_p` as they were at the
    /// start of the update (the actor's own gradient is taken there too). `ascend` is the
    /// loss gradient w.r.t. the critic's outputs, −1/N on each sample's Q.
    pub fn step(
        &mut self,
        actor: &ActorNet,
        critic: &CriticNet,
        critic_p: &[f32],
        obs: &[f32],
        ascend: &[f32],
        n: usize,
    ) {
        self.a_pi
            .copy_from_slice(actor.forward(&self.p, obs, n, &mut self.actor_c));
        critic.forward(critic_p, obs, &self.a_pi, n, &mut self.critic_c);
        critic.backward_action_with(critic_p, None, ascend, n, &mut self.critic_c, &mut self.da);
        actor.backward(&self.p, &mut self.g, &self.da, n, &mut self.actor_c);
        self.adam.step(&mut self.p, &self.g);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rl::ddpg::Ddpg;
    use crate::rl::ddpg::tests::{agent as ddpg_agent, batch as sample, td3_agent};
    use crate::rl::replay::Batch;

    fn agent(td3: bool) -> Ddpg {
        if td3 { td3_agent(4) } else { ddpg_agent(4) }
    }

    /// Distinct samples for update `k`.
    fn batch(k: usize) -> Batch {
        let mut b = sample(4, 8, 0.0);
        b.rew.iter_mut().for_each(|r| *r += 0.1 * k as f32);
        b.obs.rotate_left(k);
        b
    }

    fn config(average: bool) -> TrainConfig {
        let mut t = TrainConfig::default();
        t.ddpg.batch = 4;
        t.net.output_init = 3e-3;
        t.actor_average = if average { 1e-3 } else { 0.0 };
        t
    }

    fn with_shadows(mut d: Ddpg, n: usize) -> Ddpg {
        let t = config(false);
        d.shadows = (0..n)
            .map(|i| Shadow::new(&d.actor, &d.critic, &t, 7, i))
            .collect();
        d
    }

    #[test]
    fn shadows_change_no_bit_of_the_learners_own_update() {
        for td3 in [false, true] {
            let (mut plain, mut shadowed) = (agent(td3), with_shadows(agent(td3), 2));
            for k in 0..6 {
                let b = batch(k);
                let (s1, s2) = (plain.update(&b, false), shadowed.update(&b, k % 2 == 1));
                assert_eq!(s1, s2);
            }
            assert!(plain.actor_p == shadowed.actor_p && plain.actor_t == shadowed.actor_t);
            assert!(plain.critic_p == shadowed.critic_p && plain.critic_t == shadowed.critic_t);
            // ... while the shadows learn, each its own way.
            let [a, b] = &shadowed.shadows[..] else {
                panic!("two shadows")
            };
            assert!(a.p != b.p && a.p != shadowed.actor_p);
            let steps = if td3 { 3 } else { 6 };
            assert_eq!((a.adam.t, b.adam.t), (steps, steps), "td3 {td3}");
        }
    }

    #[test]
    fn a_shadow_that_starts_as_the_actor_steps_exactly_as_the_actor_does() {
        for td3 in [false, true] {
            let mut d = with_shadows(agent(td3), 1);
            d.shadows[0].p.clone_from(&d.actor_p);
            for k in 0..5 {
                d.update(&batch(k), false);
                assert!(d.shadows[0].p == d.actor_p, "update {k}, td3 {td3}");
            }
            assert_eq!(d.shadows[0].adam.t, d.actor_adam.t);
        }
    }

    #[test]
    fn each_shadow_draws_its_own_initialisation_and_repeats_for_a_seed() {
        let d = agent(false);
        let t = config(true);
        let make = |seed, i| Shadow::new(&d.actor, &d.critic, &t, seed, i);
        let (a, b, c) = (make(7, 0), make(7, 1), make(8, 0));
        assert!(a.p == make(7, 0).p);
        assert!(a.p != b.p && a.p != c.p && a.p != d.actor_p);
        // The average starts at the initialisation, and stands for the shadow.
        assert_eq!(a.avg.as_deref(), Some(&a.p[..]));
        assert!(make(7, 0).params() == a.p);
    }
}
