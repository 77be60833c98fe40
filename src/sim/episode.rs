//! Episode draws. An episode is a start pose, a target and this episode's random obstacles;
//! every draw is a pure function of its coordinates:
//! - evaluation episode k of (map, seed): the paper's "fixed set of random episodes", the same
//!   for every run, policy, controller and thread count;
//! - training episode k: a new start every episode, a new target every `target_redraw_every`;
//!   a share `hard_starts` of them start hard ([`Drawer::is_hard_start`]).

use super::agent::Pose;
use super::config::SimConfig;
use super::geometry::Vec2;
use super::grid::Grid;
use super::world::World;
use crate::map::{Map, Obstacle};
use crate::seed::{self, Stream};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeSpec {
    pub start: Pose,
    pub target: Vec2,
    pub random: Vec<Obstacle>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DrawError {
    #[error(
        "{map}: no valid start/target pair (free for the agent, at least {min_distance} apart, joined by a collision-free path) after {tries} tries"
    )]
    NoValidPair {
        map: String,
        min_distance: f64,
        tries: u32,
    },
    #[error("{map}: no free space for the agent ({clearance:.1} units clearance) anywhere")]
    NoFreeSpace { map: String, clearance: f64 },
    #[error(
        "{map}: its occupancy grid would have {} cells of {} units, over the budget of {budget}; raise sim.grid_cell or use a smaller map",
        crate::sim::config::num(*.cells),
        crate::sim::config::num(*.cell)
    )]
    GridTooLarge {
        map: String,
        cells: f64,
        cell: f64,
        budget: u64,
    },
}

/// Steps of a constant action a hard start must survive: 3 s at the paper's step, half a
/// circle at its largest turn.
pub const SURVIVE_STEPS: u32 = 30;

/// Headings a hard start's position tries before the draw moves on.
pub const HEADING_TRIES: u32 = 8;

/// Cells the episode drawer's occupancy grid may have (a byte or two each).
pub const GRID_CELL_BUDGET: u64 = 16_000_000;

/// Draws episodes for one map. Holds the static occupancy grid so that each draw only
/// rasterises the random obstacles.
#[derive(Debug, Clone)]
pub struct Drawer {
    map_name: String,
    map_key: u64,
    random: Option<crate::map::RandomSpec>,
    n_static: usize,
    world: World,
    grid: Grid,
    cfg: SimConfig,
    /// The survival test's broad phase.
    candidates: Vec<u32>,
}

impl Drawer {
    pub fn new(map: &Map, cfg: &SimConfig) -> Result<Drawer, DrawError> {
        let cells = (map.size[0] / cfg.grid_cell).ceil() * (map.size[1] / cfg.grid_cell).ceil();
        // Finite: sizes and sim.grid_cell are validated finite and positive.
        if cells > GRID_CELL_BUDGET as f64 {
            return Err(DrawError::GridTooLarge {
                map: format!("{} (map {})", map.source, map.name),
                cells,
                cell: cfg.grid_cell,
                budget: GRID_CELL_BUDGET,
            });
        }
        let world = World::new(map);
        let grid = Grid::new(&world, cfg.grid_cell, cfg.agent_width / 2.0);
        let d = Drawer {
            map_name: format!("{} (map {})", map.source, map.name),
            map_key: seed::hash_str(&map.name),
            random: map.random,
            n_static: map.obstacles.len(),
            world,
            grid,
            cfg: cfg.clone(),
            candidates: Vec::new(),
        };
        d.check_free_space()?;
        Ok(d)
    }

    /// Rejects a map on which no point clears the agent (checked on a coarse lattice).
    fn check_free_space(&self) -> Result<(), DrawError> {
        let r = self.cfg.clearance();
        let step = (r / 2.0).max(1.0);
        let [w, h] = self.world.size;
        let mut y = r;
        while y <= h - r {
            let mut x = r;
            while x <= w - r {
                if self.world.clearance_at(Vec2::new(x, y)) > r {
                    return Ok(());
                }
                x += step;
            }
            y += step;
        }
        Err(DrawError::NoFreeSpace {
            map: self.map_name.clone(),
            clearance: r,
        })
    }

    pub fn map_key(&self) -> u64 {
        self.map_key
    }

    /// The world the draws test positions against (without random obstacles until a draw
    /// places them).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// For each of `points`, whether the draws' path test joins it to `a`.
    pub fn reachable(&mut self, a: Vec2, points: &[Vec2]) -> Vec<bool> {
        self.grid.reachable(a, points)
    }

    fn random_obstacles(&self, rng: &mut ChaCha8Rng) -> Vec<Obstacle> {
        let Some(spec) = self.random else {
            return Vec::new();
        };
        let [w, h] = self.world.size;
        (0..spec.count)
            .map(|_| Obstacle::Rect {
                x: rng.random_range(0.0..w - spec.size),
                y: rng.random_range(0.0..h - spec.size),
                w: spec.size,
                h: spec.size,
                angle: 0.0,
            })
            .collect()
    }

    fn free_point(&self, rng: &mut ChaCha8Rng, tries: &mut u32) -> Option<Vec2> {
        let r = self.cfg.clearance();
        let [w, h] = self.world.size;
        while *tries < self.cfg.max_draw_tries {
            *tries += 1;
            let p = Vec2::new(rng.random_range(r..w - r), rng.random_range(r..h - r));
            if self.world.clearance_at(p) > r {
                return Some(p);
            }
        }
        None
    }

    fn valid_pair(&mut self, start: Vec2, target: Vec2) -> bool {
        (target - start).norm() >= self.cfg.min_start_target_distance
            && self.grid.connected(start, target)
    }

    fn set_random(&mut self, random: &[Obstacle]) {
        if self.random.is_some() {
            self.world.set_random(random);
            self.grid.rebuild(&self.world, self.n_static);
        }
    }

    fn no_pair(&self, tries: u32) -> DrawError {
        DrawError::NoValidPair {
            map: self.map_name.clone(),
            min_distance: self.cfg.min_start_target_distance,
            tries,
        }
    }

    /// Draws start and target from one stream.
    fn draw_pair(&mut self, rng: &mut ChaCha8Rng) -> Result<EpisodeSpec, DrawError> {
        let random = self.random_obstacles(rng);
        self.set_random(&random);
        let mut tries = 0;
        while tries < self.cfg.max_draw_tries {
            let start = self
                .free_point(rng, &mut tries)
                .ok_or_else(|| self.no_pair(tries))?;
            let target = self
                .free_point(rng, &mut tries)
                .ok_or_else(|| self.no_pair(tries))?;
            if self.valid_pair(start, target) {
                let heading = super::agent::wrap_angle(rng.random_range(-PI..PI));
                return Ok(EpisodeSpec {
                    start: Pose {
                        pos: start,
                        heading,
                    },
                    target,
                    random,
                });
            }
        }
        Err(self.no_pair(tries))
    }

    /// Evaluation episode `k` of this map under `seed`.
    pub fn eval_episode(&mut self, seed: u64, k: u64) -> Result<EpisodeSpec, DrawError> {
        let mut rng = seed::rng(seed, Stream::EvalEpisode, self.map_key, k);
        self.draw_pair(&mut rng)
    }

    /// Whether `start` is a hard start for `target` among the obstacles of the last draw:
    /// beside an obstacle that stands in the straight drive to the target, and heading so
    /// that the vehicle can live through its first steps. That is the situation the late
    /// collisions come from: beside a wall, the target round its end.
    pub fn is_hard_start(&mut self, start: Pose, target: Vec2) -> bool {
        // A start that does not clear the body is none; the draws' own starts all do
        // (`free_point`), so `start_for` skips this test.
        self.world.clearance_at(start.pos) > self.cfg.clearance()
            && self.blocked_beside(start.pos, target)
            && self.survivable(start)
    }

    /// The obstacle nearest the start (the border is none: it hides nothing) within
    /// `sim.hard_start_gap` beyond the clearance every start has, and that same obstacle met
    /// short of the target by one of three rays to it (along the centre line and the body's
    /// two sides). For a start that clears the body.
    fn blocked_beside(&self, start: Vec2, target: Vec2) -> bool {
        let to = target - start;
        let distance = to.norm();
        if distance == 0.0 {
            return false;
        }
        let r = self.cfg.clearance();
        let shapes = self.world.shapes();
        let Some((near, gap)) = shapes
            .iter()
            .map(|s| s.distance_to_point(start))
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1))
        else {
            return false;
        };
        if gap > r + self.cfg.hard_start_gap {
            return false;
        }
        let dir = to / distance;
        let side = Vec2::new(-dir.y, dir.x) * (self.cfg.agent_width / 2.0);
        [-1.0, 0.0, 1.0].into_iter().any(|s| {
            shapes[near]
                .cast_ray(start + side * s, dir, distance)
                .is_some()
        })
    }

    /// Whether one of the constant actions (straight, full left, full right) runs
    /// [`SURVIVE_STEPS`] steps from `pose` without a collision: a vehicle facing a wall a few
    /// units off cannot turn away in time (its turning radius is ~48 units), and a start it
    /// cannot survive teaches nothing about steering.
    fn survivable(&mut self, pose: Pose) -> bool {
        let (world, cfg, near) = (&self.world, &self.cfg, &mut self.candidates);
        [0.0, -1.0, 1.0].into_iter().any(|a| {
            let mut p = pose;
            for _ in 0..SURVIVE_STEPS {
                let next = p.stepped(a, cfg);
                if world.step_touches(&p, &next, cfg, near) {
                    return false;
                }
                p = next;
            }
            true
        })
    }

    /// A start for `target` within `budget` tries, its heading uniform; a hard one
    /// ([`Drawer::is_hard_start`]) if `hard`, its heading drawn up to
    /// [`HEADING_TRIES`] times until the vehicle can survive it.
    fn start_for(
        &mut self,
        target: Vec2,
        rng: &mut ChaCha8Rng,
        budget: u32,
        hard: bool,
    ) -> Option<Pose> {
        let mut tries = 0;
        while tries < budget {
            let pos = self.free_point(rng, &mut tries)?;
            if !hard {
                if self.valid_pair(pos, target) {
                    let heading = rng.random_range(-PI..PI);
                    return Some(Pose { pos, heading });
                }
                continue;
            }
            if !self.blocked_beside(pos, target) {
                continue;
            }
            let pose = (0..HEADING_TRIES)
                .map(|_| Pose {
                    pos,
                    heading: rng.random_range(-PI..PI),
                })
                .find(|&p| self.survivable(p));
            // The path search last: it is the dearest test.
            if let Some(pose) = pose
                && self.valid_pair(pos, target)
            {
                return Some(pose);
            }
        }
        None
    }

    /// Training episode `k`: the start (and random obstacles) from episode k's stream, the
    /// target from target epoch `k / target_redraw_every`. Where that target admits no start
    /// (it sits in a pocket, or a random obstacle covers it) the episode draws both itself.
    /// A hard episode (`sim.hard_starts`, decided by a stream of its own) looks for a hard
    /// start first, from that stream, and where the target has none within the budget
    /// starts as a plain one would.
    pub fn train_episode(&mut self, seed: u64, k: u64) -> Result<EpisodeSpec, DrawError> {
        let epoch = k / self.cfg.target_redraw_every;
        let mut target_rng = seed::rng(seed, Stream::TrainTarget, self.map_key, epoch);
        let mut rng = seed::rng(seed, Stream::TrainStart, self.map_key, k);
        let mut hard_rng = seed::rng(seed, Stream::TrainHardStart, self.map_key, k);
        let hard = self.cfg.hard_starts > 0.0 && hard_rng.random::<f64>() < self.cfg.hard_starts;
        let random = self.random_obstacles(&mut rng);
        self.set_random(&random);
        let mut tries = 0;
        // `free_point` checks against this episode's random obstacles too.
        if let Some(target) = self.free_point(&mut target_rng, &mut tries) {
            let budget = self.cfg.max_draw_tries / 4;
            let hard_start = if hard {
                self.start_for(target, &mut hard_rng, budget, true)
            } else {
                None
            };
            let start = hard_start.or_else(|| self.start_for(target, &mut rng, budget, false));
            if let Some(start) = start {
                return Ok(EpisodeSpec {
                    start,
                    target,
                    random,
                });
            }
        }
        self.draw_pair(&mut rng)
    }
}
