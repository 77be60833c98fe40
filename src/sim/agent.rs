//! The agent's pose, its kinematics (rotate, then move) and its footprint over a step.

use super::config::SimConfig;
use super::geometry::{Obb, Vec2};
use std::f64::consts::PI;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub pos: Vec2,
    /// Radians counter-clockwise from +x, kept in (-π, π].
    pub heading: f64,
}

/// Wraps an angle to (-π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let mut a = a % (2.0 * PI);
    if a <= -PI {
        a += 2.0 * PI;
    } else if a > PI {
        a -= 2.0 * PI;
    }
    a
}

impl Pose {
    pub fn footprint(&self, cfg: &SimConfig) -> Obb {
        Obb::new(
            self.pos,
            Vec2::new(cfg.agent_length / 2.0, cfg.agent_width / 2.0),
            self.heading,
        )
    }

    /// The pose after one step of action `a` (clipped to [-1, 1]; NaN counts as 0).
    pub fn stepped(&self, a: f64, cfg: &SimConfig) -> Pose {
        let a = if a.is_nan() { 0.0 } else { a.clamp(-1.0, 1.0) };
        let heading = wrap_angle(self.heading + a * cfg.max_turn_deg.to_radians());
        let (s, c) = heading.sin_cos();
        Pose {
            pos: self.pos + cfg.step_length() * Vec2::new(c, s),
            heading,
        }
    }
}

/// Boxes whose union covers every pose the agent passes through between `from` and `to`
/// (`to = from.stepped(..)`), written into `out`.
///
/// The move is along the new heading, so its sweep is exactly one box stretched by the step
/// length. The in-place turn before it is sampled at intermediate headings, close enough that a
/// corner moves at most `ROTATION_SAMPLE` units between samples: far less than the thinnest
/// barrier we guarantee (1 unit).
pub fn swept_footprint(from: &Pose, to: &Pose, cfg: &SimConfig, out: &mut Vec<Obb>) {
    const ROTATION_SAMPLE: f64 = 0.25;
    out.clear();
    let half = Vec2::new(cfg.agent_length / 2.0, cfg.agent_width / 2.0);
    let turn = wrap_angle(to.heading - from.heading);
    let samples = (turn.abs() * half.norm() / ROTATION_SAMPLE).ceil() as usize;
    for i in 1..samples {
        let h = from.heading + turn * i as f64 / samples as f64;
        out.push(Obb::new(from.pos, half, h));
    }
    let travel = to.pos - from.pos;
    out.push(Obb::new(
        from.pos + travel / 2.0,
        Vec2::new(half.x + travel.norm() / 2.0, half.y),
        to.heading,
    ));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moves_five_units_along_new_heading() {
        let cfg = SimConfig::default();
        let p = Pose {
            pos: Vec2::new(100.0, 100.0),
            heading: 0.0,
        };
        let q = p.stepped(1.0, &cfg);
        assert!((q.heading - 6f64.to_radians()).abs() < 1e-12);
        assert!(((q.pos - p.pos).norm() - 5.0).abs() < 1e-12);
        assert!((q.pos.y - 100.0 - 5.0 * 6f64.to_radians().sin()).abs() < 1e-12);
    }

    #[test]
    fn action_is_clamped_to_six_degrees() {
        let cfg = SimConfig::default();
        let p = Pose {
            pos: Vec2::zeros(),
            heading: 0.5,
        };
        assert_eq!(p.stepped(7.0, &cfg), p.stepped(1.0, &cfg));
        assert_eq!(p.stepped(-3.0, &cfg), p.stepped(-1.0, &cfg));
        assert_eq!(p.stepped(f64::NAN, &cfg), p.stepped(0.0, &cfg));
        let half = p.stepped(0.5, &cfg);
        assert!((half.heading - 0.5 - 3f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn heading_wraps() {
        let cfg = SimConfig::default();
        let p = Pose {
            pos: Vec2::zeros(),
            heading: PI - 0.01,
        };
        let q = p.stepped(1.0, &cfg);
        assert!(q.heading < 0.0 && q.heading > -PI);
        assert_eq!(wrap_angle(-PI), PI);
        assert_eq!(wrap_angle(3.0 * PI), PI);
    }

    #[test]
    fn sweep_covers_start_and_end() {
        let cfg = SimConfig::default();
        let p = Pose {
            pos: Vec2::new(50.0, 50.0),
            heading: 0.2,
        };
        let q = p.stepped(-1.0, &cfg);
        let mut boxes = Vec::new();
        swept_footprint(&p, &q, &cfg, &mut boxes);
        assert!(boxes.len() >= 2);
        let last = boxes.last().unwrap();
        for c in q.footprint(&cfg).corners() {
            assert!(last.distance_to_point(c) < 1e-9);
        }
    }
}
