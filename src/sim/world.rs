//! The obstacles of one episode (the map's own plus any random ones) and the queries over all
//! of them at once, with a bounding-circle broad phase so that a query only looks at
//! obstacles that can matter.

use super::agent::{Pose, sweep_bound, sweep_touches};
use super::config::SimConfig;
use super::geometry::{Obb, Shape, Vec2, cast_ray_to_border, obb_leaves_map};
use crate::map::{Map, Obstacle};

#[derive(Debug, Clone)]
pub struct World {
    pub size: [f64; 2],
    /// As the file states them, static first, then this episode's random ones.
    pub obstacles: Vec<Obstacle>,
    shapes: Vec<Shape>,
    n_static: usize,
}

impl World {
    pub fn new(map: &Map) -> World {
        World {
            size: map.size,
            obstacles: map.obstacles.clone(),
            shapes: map.obstacles.iter().map(Shape::from_obstacle).collect(),
            n_static: map.obstacles.len(),
        }
    }

    /// Replaces the random obstacles (keeps the map's own).
    pub fn set_random(&mut self, random: &[Obstacle]) {
        self.obstacles.truncate(self.n_static);
        self.shapes.truncate(self.n_static);
        self.obstacles.extend_from_slice(random);
        self.shapes.extend(random.iter().map(Shape::from_obstacle));
    }

    pub fn random_obstacles(&self) -> &[Obstacle] {
        &self.obstacles[self.n_static..]
    }

    pub fn shapes(&self) -> &[Shape] {
        &self.shapes
    }

    /// Distance from `p` to the map's border (0 outside the map).
    pub fn border_clearance(&self, p: Vec2) -> f64 {
        p.x.min(p.y)
            .min(self.size[0] - p.x)
            .min(self.size[1] - p.y)
            .max(0.0)
    }

    /// Distance from `p` to the nearest obstacle or border (0 when inside one).
    pub fn clearance_at(&self, p: Vec2) -> f64 {
        let border = self.border_clearance(p);
        self.shapes
            .iter()
            .map(|s| s.distance_to_point(p))
            .fold(border, f64::min)
    }

    /// Indices of the shapes whose bounding circle meets the disc at `center`, into `out`:
    /// the broad phase of a step's collision queries.
    pub fn near(&self, center: Vec2, radius: f64, out: &mut Vec<u32>) {
        out.clear();
        for (i, s) in self.shapes.iter().enumerate() {
            let reach = radius + s.bounding_radius();
            if (s.center() - center).norm_squared() <= reach * reach {
                out.push(i as u32);
            }
        }
    }

    /// Whether `obb` touches the border or one of the shapes `among` lists.
    pub fn touches(&self, obb: &Obb, among: &[u32]) -> bool {
        obb_leaves_map(obb, self.size)
            || among
                .iter()
                .any(|&i| self.shapes[i as usize].intersects_obb(obb))
    }

    /// Whether the agent touches the border or a shape on the step from `from` to `to`
    /// (`to = from.stepped(..)`): `agent::sweep_touches` over the shapes near `from`, `near`
    /// the broad phase's scratch.
    pub fn step_touches(
        &self,
        from: &Pose,
        to: &Pose,
        cfg: &SimConfig,
        near: &mut Vec<u32>,
    ) -> bool {
        self.near(from.pos, sweep_bound(cfg), near);
        sweep_touches(from, to, cfg, |b| self.touches(b, near))
    }

    /// Indices of the shapes a forward scan from `origin` along `heading` within `range` can
    /// hit, into `out`.
    pub fn scan_candidates(&self, origin: Vec2, heading: Vec2, range: f64, out: &mut Vec<u32>) {
        out.clear();
        for (i, s) in self.shapes.iter().enumerate() {
            let d = s.center() - origin;
            let r = s.bounding_radius();
            let reach = range + r;
            if d.norm_squared() <= reach * reach && d.dot(&heading) >= -r {
                out.push(i as u32);
            }
        }
    }

    /// Distance along the unit `dir` to the first obstacle or border, at most `max_range`.
    pub fn cast_ray(&self, origin: Vec2, dir: Vec2, max_range: f64, candidates: &[u32]) -> f64 {
        let mut best = cast_ray_to_border(self.size, origin, dir).min(max_range);
        for &i in candidates {
            if let Some(t) = self.shapes[i as usize].cast_ray(origin, dir, best) {
                best = best.min(t);
            }
        }
        best
    }
}
