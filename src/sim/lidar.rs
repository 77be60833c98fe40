//! The laser: `beams` rays from the agent centre spread evenly over the forward field of view
//! (relative angles -fov/2, -fov/2 + fov/(n-1), …, +fov/2), each reporting the distance to
//! the first obstacle or border up to `max_range`. The target is invisible to it.

use super::agent::Pose;
use super::config::SimConfig;
use super::geometry::Vec2;
use super::world::World;

/// Precomputed beam directions relative to the heading, and the scratch a scan needs, so
/// that scanning never allocates.
#[derive(Debug, Clone)]
pub struct Lidar {
    /// (cos, sin) of each beam's angle relative to the heading.
    relative: Vec<Vec2>,
    /// The distance from the centre to the body's edge along each beam.
    edges: Vec<f64>,
    max_range: f64,
    candidates: Vec<u32>,
}

impl Lidar {
    pub fn new(cfg: &SimConfig) -> Lidar {
        let n = cfg.beams;
        let fov = cfg.fov_deg.to_radians();
        let relative = (0..n)
            .map(|i| {
                let a = -fov / 2.0 + fov * i as f64 / (n - 1) as f64;
                Vec2::new(a.cos(), a.sin())
            })
            .collect::<Vec<Vec2>>();
        let edges = relative
            .iter()
            .map(|d| body_edge(*d, cfg.agent_length, cfg.agent_width))
            .collect();
        Lidar {
            relative,
            edges,
            max_range: cfg.max_range,
            candidates: Vec::with_capacity(64),
        }
    }

    /// The distance from the centre to the body's edge along each beam: a range less it is
    /// the gap between the body and what the beam hit.
    pub fn body_edges(&self) -> &[f64] {
        &self.edges
    }

    /// Beam angles relative to the heading, radians.
    pub fn relative_angles(&self) -> impl Iterator<Item = f64> + '_ {
        self.relative.iter().map(|v| v.y.atan2(v.x))
    }

    /// Scans from `pose` into `ranges` (one per beam).
    pub fn scan(&mut self, world: &World, pose: &Pose, ranges: &mut [f64]) {
        let (s, c) = pose.heading.sin_cos();
        let forward = Vec2::new(c, s);
        world.scan_candidates(pose.pos, forward, self.max_range, &mut self.candidates);
        for (r, rel) in ranges.iter_mut().zip(&self.relative) {
            let dir = Vec2::new(c * rel.x - s * rel.y, s * rel.x + c * rel.y);
            *r = world.cast_ray(pose.pos, dir, self.max_range, &self.candidates);
        }
    }
}

/// The distance from the centre of a `length` × `width` rectangle to its edge along the unit
/// direction `d` (relative to its heading).
pub fn body_edge(d: Vec2, length: f64, width: f64) -> f64 {
    (length / 2.0 / d.x.abs()).min(width / 2.0 / d.y.abs())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::Map;

    #[test]
    fn beams_span_the_forward_half_plane() {
        let l = Lidar::new(&SimConfig::default());
        let a: Vec<f64> = l.relative_angles().collect();
        assert_eq!(a.len(), 20);
        assert!((a[0] + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((a[19] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((a[1] - a[0] - std::f64::consts::PI / 19.0).abs() < 1e-12);
    }

    #[test]
    fn body_edges_along_front_side_and_diagonal_beams() {
        use std::f64::consts::FRAC_PI_2;
        // A 20 x 10 body: 10 to its front edge, 5 to its sides.
        let dir = |a: f64| Vec2::new(a.cos(), a.sin());
        assert!((body_edge(dir(0.0), 20.0, 10.0) - 10.0).abs() < 1e-12);
        assert!((body_edge(dir(FRAC_PI_2), 20.0, 10.0) - 5.0).abs() < 1e-12);
        assert!((body_edge(dir(-FRAC_PI_2), 20.0, 10.0) - 5.0).abs() < 1e-12);
        // 45 degrees leaves through the side, at 5 / sin 45 = 7.07.
        assert!((body_edge(dir(FRAC_PI_2 / 2.0), 20.0, 10.0) - 5.0 * 2f64.sqrt()).abs() < 1e-12);
        // Between the sides and the half diagonal (11.18, toward a corner).
        let cfg = SimConfig::default();
        let l = Lidar::new(&cfg);
        assert_eq!(l.body_edges().len(), 20);
        assert!((l.body_edges()[0] - 5.0).abs() < 1e-12);
        let corner = cfg.clearance() + 1e-12;
        assert!(l.body_edges().iter().all(|&e| (5.0..=corner).contains(&e)));
    }

    #[test]
    fn scan_sees_wall_border_and_nothing() {
        let map = Map::parse(
            "name = \"t\"\n[[obstacle]]\nshape = \"rect\"\nx = 150.0\ny = 0.0\nw = 10.0\nh = 800.0\n",
            "t.toml",
        )
        .unwrap();
        let world = World::new(&map);
        let mut l = Lidar::new(&SimConfig::default());
        let mut r = [0.0; 20];
        // Facing the wall 50 units ahead; the rightmost beam points at the bottom border.
        let pose = Pose {
            pos: Vec2::new(100.0, 60.0),
            heading: 0.0,
        };
        l.scan(&world, &pose, &mut r);
        assert!((r[0] - 60.0).abs() < 1e-9, "{r:?}");
        assert!((r[19] - 150.0).abs() < 1e-9, "{r:?}");
        // The middle beams hit the wall at 50 / cos(angle).
        let a = std::f64::consts::PI / 38.0;
        assert!((r[10] - 50.0 / a.cos()).abs() < 1e-9, "{r:?}");
    }
}
