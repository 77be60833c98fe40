//! The environment: `reset` to an episode, `step` with an action, read the observation
//! (`beams + 3` floats in the layout `sim.observation` names, see [`super::observation`]).

use super::agent::Pose;
use super::config::SimConfig;
use super::episode::EpisodeSpec;
use super::geodesic::{Fidelity, PathField};
use super::geometry::Vec2;
use super::lidar::Lidar;
use super::range_inputs::RangeScale;
use super::reward::{StepFacts, clearance, reward};
use super::world::World;
use crate::map::Map;

pub use super::observation::POSITION_SCALE;

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Event {
    None,
    Reach,
    Collision,
    Timeout,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub reward: f64,
    /// Reach or collision: the episode's value ends here (no bootstrap).
    pub terminated: bool,
    /// The step limit: the episode stops but its value does not end (bootstrap).
    pub truncated: bool,
    pub event: Event,
}

impl Step {
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

fn fill_observation(
    cfg: &SimConfig,
    scale: &RangeScale,
    ranges: &[f64],
    target: Vec2,
    pose: &Pose,
    out: &mut [f32],
) {
    let n = cfg.beams;
    scale.write(ranges, &mut out[..n]);
    cfg.observation
        .write_goal(target - pose.pos, pose.heading, &mut out[n..n + 3]);
}

#[derive(Debug, Clone)]
pub struct Env {
    cfg: SimConfig,
    world: World,
    n_static: usize,
    lidar: Lidar,
    scale: RangeScale,
    pose: Pose,
    start: Pose,
    target: Vec2,
    t: u32,
    distance: f64,
    path_length: f64,
    done: bool,
    ranges: Vec<f64>,
    obs: Vec<f32>,
    /// The shapes near the current step, reused so a step does not allocate.
    near: Vec<u32>,
    /// With `sim.reward.distance = "geodesic"`: the way round the obstacles to this
    /// episode's target, and its length from the current pose (infinite where the grid finds
    /// none).
    field: Option<PathField>,
    progress: f64,
}

impl Env {
    pub fn new(map: &Map, cfg: &SimConfig) -> Env {
        let world = World::new(map);
        let field = (!cfg.reward.distance.is_euclidean())
            .then(|| PathField::new(&world, cfg, Fidelity::Faithful));
        let lidar = Lidar::new(cfg);
        let n = cfg.beams;
        let pose = Pose {
            pos: Vec2::new(map.size[0] / 2.0, map.size[1] / 2.0),
            heading: 0.0,
        };
        Env {
            cfg: cfg.clone(),
            n_static: map.obstacles.len(),
            world,
            scale: RangeScale::of_lidar(cfg, &lidar),
            lidar,
            pose,
            start: pose,
            target: pose.pos,
            t: 0,
            distance: 0.0,
            path_length: 0.0,
            done: true,
            ranges: vec![0.0; n],
            obs: vec![0.0; n + 3],
            near: Vec::with_capacity(map.obstacles.len()),
            field,
            progress: 0.0,
        }
    }

    pub fn reset(&mut self, spec: &EpisodeSpec) -> &[f32] {
        if !spec.random.is_empty() || self.world.obstacles.len() != self.n_static {
            self.world.set_random(&spec.random);
            if let Some(f) = &mut self.field {
                f.mark_free(&self.world, &self.cfg);
            }
        }
        self.near.clear();
        self.near.reserve(self.world.shapes().len());
        self.pose = spec.start;
        self.start = spec.start;
        self.target = spec.target;
        self.t = 0;
        self.distance = (self.target - self.pose.pos).norm();
        if let Some(f) = &mut self.field {
            f.solve(self.target);
            self.progress = f.distance(self.pose.pos);
        }
        self.path_length = 0.0;
        self.done = false;
        self.observe();
        &self.obs
    }

    fn observe(&mut self) {
        self.lidar.scan(&self.world, &self.pose, &mut self.ranges);
        fill_observation(
            &self.cfg,
            &self.scale,
            &self.ranges,
            self.target,
            &self.pose,
            &mut self.obs,
        );
    }

    /// The observation an agent at `pose` would get here, for this episode's target (the
    /// session's view of what a policy would do elsewhere on the map). `lidar` is a copy of
    /// [`Env::lidar`], `ranges` and `out` the observation's buffers.
    pub fn observe_at(&self, pose: &Pose, lidar: &mut Lidar, ranges: &mut [f64], out: &mut [f32]) {
        lidar.scan(&self.world, pose, ranges);
        fill_observation(&self.cfg, &self.scale, ranges, self.target, pose, out);
    }

    /// One step with action `a` in [-1, 1] (clipped). Stepping a finished episode is a bug in
    /// the caller and panics in debug builds; in release it returns the last outcome again.
    pub fn step(&mut self, a: f64) -> Step {
        debug_assert!(!self.done, "step after the episode ended");
        let next = self.pose.stepped(a, &self.cfg);
        let collided = self
            .world
            .step_touches(&self.pose, &next, &self.cfg, &mut self.near);
        self.path_length += (next.pos - self.pose.pos).norm();
        self.pose = next;
        self.t += 1;
        let prev = self.distance;
        self.distance = (self.target - self.pose.pos).norm();
        let reached = self.distance <= self.cfg.reach_radius;
        // The shaped term's distances, before and after: the straight line's, or the way
        // round's where the grid has one at both ends (a pose the grid cannot connect, rare
        // beside a wall, pays this step as the paper does).
        let (prev_progress, progress) = match &self.field {
            None => (prev, self.distance),
            Some(f) => {
                let (before, after) = (self.progress, f.distance(self.pose.pos));
                self.progress = after;
                if before.is_finite() && after.is_finite() {
                    (before, after)
                } else {
                    (prev, self.distance)
                }
            }
        };
        // The laser reads the new pose before the reward, which may cost its closeness.
        self.observe();
        let clearance = if self.cfg.reward.r_proximity == 0.0 {
            f64::INFINITY
        } else {
            clearance(self.lidar.body_edges(), &self.ranges)
        };
        let r = reward(
            &self.cfg.reward,
            &StepFacts {
                reached,
                collided,
                prev_distance: prev_progress,
                distance: progress,
                step: self.t,
                step_length: self.cfg.step_length(),
                clearance,
            },
        );
        let terminated = reached || collided;
        let truncated = !terminated && self.t >= self.cfg.max_steps;
        let event = if reached {
            Event::Reach
        } else if collided {
            Event::Collision
        } else if truncated {
            Event::Timeout
        } else {
            Event::None
        };
        self.done = terminated || truncated;
        Step {
            reward: r,
            terminated,
            truncated,
            event,
        }
    }

    pub fn observation(&self) -> &[f32] {
        &self.obs
    }
    pub fn ranges(&self) -> &[f64] {
        &self.ranges
    }
    pub fn pose(&self) -> Pose {
        self.pose
    }
    pub fn start(&self) -> Pose {
        self.start
    }
    pub fn target(&self) -> Vec2 {
        self.target
    }
    pub fn steps(&self) -> u32 {
        self.t
    }
    pub fn path_length(&self) -> f64 {
        self.path_length
    }
    pub fn distance(&self) -> f64 {
        self.distance
    }
    pub fn is_done(&self) -> bool {
        self.done
    }
    pub fn world(&self) -> &World {
        &self.world
    }
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }
    pub fn lidar(&self) -> &Lidar {
        &self.lidar
    }
}
