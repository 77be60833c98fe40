//! The one interface every policy implements: an observation in, an action in [-1, 1] out.
//! Classical controllers here see only the observation, exactly like a learned actor.

use crate::planner::Verdict;
use crate::sim::{Env, Observation, RangeScale, SimConfig};

pub trait Controller: Send + Sync {
    /// A short label for reports (`apf`, `policy:NAME`).
    fn name(&self) -> String;
    /// The action for `obs` (in the layout of the simulator's `observation`).
    fn act(&mut self, obs: &[f32]) -> f64;
    /// Called when an episode starts, with the environment just reset. Only a privileged
    /// controller (the planner, which sees the whole map) looks at it; a policy reading past
    /// scans starts its memory afresh.
    fn begin(&mut self, _env: &Env) {}
    /// The next `act` starts a new memory, as at an episode's start, without the episode
    /// (the session's field view asks about positions no episode passed through). Only a
    /// controller that remembers earlier observations (a policy reading past scans) cares.
    fn forget(&mut self) {}
    /// What a privileged controller established about the episode under way.
    fn verdict(&self) -> Option<Verdict> {
        None
    }
    /// A fresh copy for another thread (evaluation runs episodes in parallel).
    fn clone_box(&self) -> Box<dyn Controller>;
}

/// The observation decoded into geometric quantities.
struct Decoded {
    /// Target angle relative to the heading, radians in (-π, π].
    goal_angle: f64,
}

#[derive(Debug, Clone)]
struct Geometry {
    beams: usize,
    /// Relative beam angles (radians).
    angles: Vec<f64>,
    /// How the ranges were written into the observation.
    scale: RangeScale,
    max_turn: f64,
    observation: Observation,
}

impl Geometry {
    fn new(cfg: &SimConfig) -> Geometry {
        let lidar = crate::sim::lidar::Lidar::new(cfg);
        Geometry {
            beams: cfg.beams,
            angles: lidar.relative_angles().collect(),
            scale: RangeScale::of_lidar(cfg, &lidar),
            max_turn: cfg.max_turn_deg.to_radians(),
            observation: cfg.observation,
        }
    }

    /// Beam `i`'s range from its input.
    fn range(&self, obs: &[f32], i: usize) -> f64 {
        self.scale.range(i, obs[i])
    }

    fn decode(&self, obs: &[f32]) -> Decoded {
        let n = self.beams;
        Decoded {
            goal_angle: self.observation.goal_bearing(&obs[n..n + 3]),
        }
    }

    fn steer_to(&self, relative: f64) -> f64 {
        (relative / self.max_turn).clamp(-1.0, 1.0)
    }
}

/// Turns toward the target and ignores obstacles: the floor every method must beat.
#[derive(Debug, Clone)]
pub struct Straight {
    g: Geometry,
}

impl Straight {
    pub fn new(cfg: &SimConfig) -> Straight {
        Straight {
            g: Geometry::new(cfg),
        }
    }
}

impl Controller for Straight {
    fn name(&self) -> String {
        "straight".into()
    }
    fn act(&mut self, obs: &[f32]) -> f64 {
        self.g.steer_to(self.g.decode(obs).goal_angle)
    }
    fn clone_box(&self) -> Box<dyn Controller> {
        Box::new(self.clone())
    }
}

/// Artificial potential field (Khatib 1986), the classical local method the paper cites:
/// a unit attraction toward the target plus, for every beam closer than `influence`, a
/// repulsion away from its hit point growing as (1/d − 1/influence). The agent steers toward
/// the resulting force.
#[derive(Debug, Clone)]
pub struct Apf {
    g: Geometry,
    pub influence: f64,
    pub gain: f64,
}

impl Apf {
    pub fn new(cfg: &SimConfig) -> Apf {
        Apf {
            g: Geometry::new(cfg),
            // Chosen by a sweep over influence {40..100} x gain {10..160} on `--map all`
            // (seed 0, the reported set itself: apf figures are tuned, not held out); 60/40 was
            // best or near it on every map.
            influence: 60.0,
            gain: 40.0,
        }
    }
}

impl Controller for Apf {
    fn name(&self) -> String {
        "apf".into()
    }
    fn act(&mut self, obs: &[f32]) -> f64 {
        let d = self.g.decode(obs);
        let (mut fx, mut fy) = (d.goal_angle.cos(), d.goal_angle.sin());
        for (i, &a) in self.g.angles.iter().enumerate() {
            let r = self.g.range(obs, i).max(1e-3);
            if r < self.influence {
                let w = self.gain * (1.0 / r - 1.0 / self.influence);
                fx -= w * a.cos();
                fy -= w * a.sin();
            }
        }
        self.g.steer_to(fy.atan2(fx))
    }
    fn clone_box(&self) -> Box<dyn Controller> {
        Box::new(self.clone())
    }
}

/// The hand-written controllers by the name `--controller` takes. `planner` is privileged: it
/// sees the whole map (see [`crate::planner`]), the others only the observation.
pub fn classical(name: &str, cfg: &SimConfig) -> Option<Box<dyn Controller>> {
    match name {
        "straight" => Some(Box::new(Straight::new(cfg))),
        "apf" => Some(Box::new(Apf::new(cfg))),
        "planner" => Some(Box::new(crate::planner::Planner::new(cfg))),
        _ => None,
    }
}

/// Several controllers steering as one: the mean of their actions (`eval --ensemble`).
/// Each keeps its own state (a policy's memory of past scans), fed every observation.
pub struct Ensemble {
    members: Vec<Box<dyn Controller>>,
}

impl Ensemble {
    pub fn new(members: Vec<Box<dyn Controller>>) -> Ensemble {
        assert!(!members.is_empty(), "an ensemble of no controllers");
        Ensemble { members }
    }
}

impl Controller for Ensemble {
    fn name(&self) -> String {
        let names: Vec<String> = self.members.iter().map(|m| m.name()).collect();
        format!("ensemble({})", names.join(", "))
    }
    fn act(&mut self, obs: &[f32]) -> f64 {
        let sum: f64 = self.members.iter_mut().map(|m| m.act(obs)).sum();
        sum / self.members.len() as f64
    }
    fn begin(&mut self, env: &Env) {
        for m in &mut self.members {
            m.begin(env);
        }
    }
    fn forget(&mut self) {
        for m in &mut self.members {
            m.forget();
        }
    }
    fn clone_box(&self) -> Box<dyn Controller> {
        Box::new(Ensemble {
            members: self.members.iter().map(|m| m.clone_box()).collect(),
        })
    }
}

pub const CLASSICAL: [&str; 3] = [
    "straight",
    "apf",
    "planner (privileged: sees the whole map)",
];

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(dx: f32, dy: f32, heading: f32) -> Vec<f32> {
        let mut o = vec![1.0; 20];
        o.extend([dx, dy, heading]);
        o
    }

    /// Steers by a fixed amount, and counts the episodes and forgettings it is told of.
    #[derive(Clone)]
    struct Fixed {
        a: f64,
        told: std::sync::Arc<std::sync::atomic::AtomicUsize>,
    }

    fn fixed(a: f64) -> Fixed {
        Fixed {
            a,
            told: Default::default(),
        }
    }

    impl Controller for Fixed {
        fn name(&self) -> String {
            format!("fixed:{}", self.a)
        }
        fn act(&mut self, _obs: &[f32]) -> f64 {
            self.a
        }
        fn begin(&mut self, _env: &Env) {
            self.told.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        }
        fn forget(&mut self) {
            self.told.fetch_add(10, std::sync::atomic::Ordering::SeqCst);
        }
        fn clone_box(&self) -> Box<dyn Controller> {
            Box::new(self.clone())
        }
    }

    #[test]
    fn an_ensemble_steers_by_the_mean_of_its_members() {
        let members = |a: &[f64]| -> Vec<Box<dyn Controller>> {
            a.iter()
                .map(|&a| Box::new(fixed(a)) as Box<dyn Controller>)
                .collect()
        };
        let mut e = Ensemble::new(members(&[0.2, 0.6, -1.0]));
        let o = obs(10.0, 0.0, 0.0);
        assert!((e.act(&o) - (-0.2 / 3.0)).abs() < 1e-12);
        assert_eq!(e.name(), "ensemble(fixed:0.2, fixed:0.6, fixed:-1)");
        // Its copy for another thread steers the same.
        assert!((e.clone_box().act(&o) - e.act(&o)).abs() < 1e-15);
        // One member: that member.
        assert_eq!(Ensemble::new(members(&[0.35])).act(&o), 0.35);
    }

    #[test]
    fn an_ensemble_tells_every_member_of_an_episode() {
        let cfg = SimConfig::default();
        let map = crate::map::Map::resolve("env1").unwrap();
        let env = Env::new(&map, &cfg);
        let (a, b) = (fixed(0.0), fixed(0.5));
        let (ta, tb) = (a.told.clone(), b.told.clone());
        let mut e = Ensemble::new(vec![Box::new(a), Box::new(b)]);
        e.begin(&env);
        e.forget();
        e.forget();
        use std::sync::atomic::Ordering::SeqCst;
        assert_eq!((ta.load(SeqCst), tb.load(SeqCst)), (21, 21));
    }

    #[test]
    fn straight_turns_toward_the_target() {
        let cfg = SimConfig::default();
        let mut c = Straight::new(&cfg);
        assert_eq!(c.act(&obs(0.1, 0.0, 0.0)), 0.0);
        assert_eq!(c.act(&obs(0.0, 0.1, 0.0)), 1.0);
        assert_eq!(c.act(&obs(0.0, -0.1, 0.0)), -1.0);
        // 3 degrees left of the heading: half a turn.
        let a = 3f32.to_radians();
        assert!((c.act(&obs(a.cos(), a.sin(), 0.0)) - 0.5).abs() < 1e-5);
    }

    #[test]
    fn apf_turns_away_from_a_close_obstacle_ahead_right() {
        let cfg = SimConfig::default();
        let mut c = Apf::new(&cfg);
        let mut o = obs(0.5, 0.0, 0.0);
        // Beams 5..10 point right of the heading; an obstacle there at 20 units.
        for r in &mut o[5..10] {
            *r = 20.0 / 150.0;
        }
        assert!(c.act(&o) > 0.5);
    }
}
