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

/// How far an obstacle may reach into the agent's body during a step's turn without the step
/// counting as a collision, in map units: the sweep's tolerance.
pub const SWEEP_TOLERANCE: f64 = 1e-3;

/// A radius around a step's start that holds every box `sweep_touches` asks about: the half
/// diagonal, the step, and the largest growth of the turn's boxes (at a corner, √2 times it),
/// with the tolerance as a margin for rounding.
pub fn sweep_bound(cfg: &SimConfig) -> f64 {
    let grow = cfg.clearance() * cfg.max_turn_deg.to_radians().min(PI) / 2.0;
    cfg.clearance() + cfg.step_length() + grow * std::f64::consts::SQRT_2 + SWEEP_TOLERANCE
}

/// Whether the agent touches anything `hits` reports between `from` and `to`
/// (`to = from.stepped(..)`): during the in-place turn, then the move along the new heading.
///
/// The move's sweep is exactly one box stretched by the step length. The turn's is not a box:
/// it is covered by bisection. Every point of the footprint lies within `r·|Δ|/2` of where it
/// is at the middle heading of an interval of width `Δ` (`r` the half diagonal), so the box at
/// that middle, grown by this, holds every pose of the interval: where it touches nothing the
/// interval is clear; where the box itself touches, the step collides; else the interval is
/// halved, down to a growth of `SWEEP_TOLERANCE`. So a collision is found whenever an obstacle
/// reaches deeper than the tolerance into the body at some heading of the turn (deeper: a point
/// of it lies that far inside the body's edges), and never reported where no pose touches. Most
/// steps are far from everything and cost two box queries.
pub fn sweep_touches(
    from: &Pose,
    to: &Pose,
    cfg: &SimConfig,
    mut hits: impl FnMut(&Obb) -> bool,
) -> bool {
    let half = Vec2::new(cfg.agent_length / 2.0, cfg.agent_width / 2.0);
    let travel = to.pos - from.pos;
    let moved = Obb::new(
        from.pos + travel / 2.0,
        Vec2::new(half.x + travel.norm() / 2.0, half.y),
        to.heading,
    );
    if hits(&moved) {
        return true;
    }
    let turn = wrap_angle(to.heading - from.heading);
    if turn == 0.0 {
        return false;
    }
    // Depth-first over (start, width) of heading intervals; the growth halves with each level,
    // from r·|turn|/2 (0.59 units for the paper's agent, 10 levels; at most 1.1e5 for the
    // largest body and turn the config allows, 27), and the stack holds one entry per level
    // more.
    let radius = half.norm();
    let mut stack = [(0.0f64, 0.0f64); 32];
    stack[0] = (from.heading, turn);
    let mut len = 1;
    while len > 0 {
        len -= 1;
        let (start, width) = stack[len];
        let mid = start + width / 2.0;
        let grow = radius * width.abs() / 2.0;
        if !hits(&Obb::new(from.pos, half + Vec2::new(grow, grow), mid)) {
            continue;
        }
        if hits(&Obb::new(from.pos, half, mid)) {
            return true;
        }
        if grow <= SWEEP_TOLERANCE {
            continue;
        }
        if len + 2 > stack.len() {
            // Unreachable for a validated config; undecided counts as touching.
            return true;
        }
        stack[len] = (mid, width / 2.0);
        stack[len + 1] = (start, width / 2.0);
        len += 2;
    }
    false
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
    fn sweep_far_from_everything_asks_two_boxes_that_cover_start_and_end() {
        let cfg = SimConfig::default();
        let p = Pose {
            pos: Vec2::new(50.0, 50.0),
            heading: 0.2,
        };
        let q = p.stepped(-1.0, &cfg);
        let mut asked = Vec::new();
        assert!(!sweep_touches(&p, &q, &cfg, |b| {
            asked.push(*b);
            false
        }));
        assert_eq!(asked.len(), 2);
        for b in &asked {
            for c in b.corners() {
                assert!((c - p.pos).norm() <= sweep_bound(&cfg));
            }
        }
        for c in q.footprint(&cfg).corners() {
            assert!(asked[0].distance_to_point(c) < 1e-9);
        }
        for c in p.footprint(&cfg).corners() {
            assert!(asked[1].distance_to_point(c) < 1e-9);
        }
        // Going straight has no turn to cover.
        let mut n = 0;
        assert!(!sweep_touches(&p, &p.stepped(0.0, &cfg), &cfg, |_| {
            n += 1;
            false
        }));
        assert_eq!(n, 1);
    }

    #[test]
    fn the_largest_body_and_turn_a_config_allows_fit_the_stack() {
        // The deepest refinement: grown boxes touch only where their interval holds one
        // heading, so the bisection follows that heading down to the tolerance (27 levels);
        // an exhausted stack would count as touching.
        let cfg = SimConfig {
            agent_length: crate::map::MAX_SIDE,
            agent_width: crate::map::MAX_SIDE,
            max_turn_deg: 180.0,
            ..SimConfig::default()
        };
        cfg.validate().unwrap();
        let p = Pose {
            pos: Vec2::zeros(),
            heading: 0.0,
        };
        let q = p.stepped(0.999, &cfg);
        let plain = Vec2::new(cfg.agent_length / 2.0, cfg.agent_width / 2.0);
        let (radius, target) = (plain.norm(), 1.0);
        let mut asked = 0usize;
        let touched = sweep_touches(&p, &q, &cfg, |b| {
            asked += 1;
            let grow = b.half.y - plain.y;
            let mid = b.axis.y.atan2(b.axis.x);
            grow > 0.0 && b.half.x == b.half.y && (mid - target).abs() <= grow / radius
        });
        assert!(!touched);
        assert!((2 * 27..2 * 60).contains(&asked), "{asked}");
    }

    #[test]
    fn sweep_refines_only_down_to_its_tolerance() {
        // A predicate that touches only the grown boxes: the bisection must stop by itself
        // (at the tolerance) and report no collision, having asked a bounded number of boxes.
        let cfg = SimConfig::default();
        let p = Pose {
            pos: Vec2::new(50.0, 50.0),
            heading: 0.2,
        };
        let q = p.stepped(1.0, &cfg);
        let plain = Vec2::new(cfg.agent_length / 2.0, cfg.agent_width / 2.0);
        let mut asked = 0usize;
        let touched = sweep_touches(&p, &q, &cfg, |b| {
            asked += 1;
            b.half != plain && b.half.y > plain.y
        });
        assert!(!touched);
        // 0.59 units down to 1e-3 is 10 halvings: at most 2^11 intervals, two boxes each.
        assert!(asked > 100 && asked < 5000, "{asked}");
    }
}
