//! What the agent is told about its target, in one of two versioned layouts. Both are
//! `beams + 3` floats and start with the ranges divided by the lidar's reach, in [0, 1]:
//!
//! - `paper` (layout v1, the default): `(x_target − x, y_target − y) / 800` in the world's
//!   frame, then the heading wrapped to (−π, π] divided by π. The heading's wrap at ±π is a
//!   jump of 2 in one input for a turn of a fraction of a degree, and the same bearing to the
//!   target is a different input for every heading.
//! - `egocentric` (layout v2): the distance to the target / 800, then the cosine and sine of
//!   its bearing relative to the heading (positive: to the left). Continuous everywhere, and
//!   the same situation is the same input whichever way the map is turned.

use super::agent::wrap_angle;
use super::geometry::Vec2;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The divisor of the target's offset (paper) or distance (egocentric) in the observation.
pub const POSITION_SCALE: f64 = 800.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Observation {
    #[default]
    Paper,
    Egocentric,
}

impl Observation {
    pub fn layout_version(self) -> u32 {
        match self {
            Observation::Paper => 1,
            Observation::Egocentric => 2,
        }
    }

    pub fn from_layout_version(v: u32) -> Option<Observation> {
        match v {
            1 => Some(Observation::Paper),
            2 => Some(Observation::Egocentric),
            _ => None,
        }
    }

    /// The config value that names it.
    pub fn name(self) -> &'static str {
        match self {
            Observation::Paper => "paper",
            Observation::Egocentric => "egocentric",
        }
    }

    pub fn is_paper(&self) -> bool {
        *self == Observation::Paper
    }

    /// Writes the three target inputs for the offset `d` (target − agent) and `heading`
    /// (already wrapped to (−π, π], as the simulator keeps it).
    pub fn write_goal(self, d: Vec2, heading: f64, out: &mut [f32]) {
        match self {
            Observation::Paper => {
                out[0] = (d.x / POSITION_SCALE) as f32;
                out[1] = (d.y / POSITION_SCALE) as f32;
                out[2] = (heading / PI) as f32;
            }
            Observation::Egocentric => {
                let bearing = d.y.atan2(d.x) - heading;
                out[0] = (d.norm() / POSITION_SCALE) as f32;
                out[1] = bearing.cos() as f32;
                out[2] = bearing.sin() as f32;
            }
        }
    }

    /// The target's bearing relative to the heading, radians in (−π, π], read back from the
    /// three target inputs.
    pub fn goal_bearing(self, goal: &[f32]) -> f64 {
        match self {
            Observation::Paper => {
                let (dx, dy) = (f64::from(goal[0]), f64::from(goal[1]));
                wrap_angle(dy.atan2(dx) - f64::from(goal[2]) * PI)
            }
            Observation::Egocentric => f64::from(goal[2]).atan2(f64::from(goal[1])),
        }
    }

    /// Rewrites the three target inputs of a paper observation in this layout (a policy that
    /// learned the egocentric layout, driven by a simulator producing the paper's). The
    /// inverse does not exist: the egocentric layout does not hold the heading.
    pub fn from_paper(self, goal: &[f32], out: &mut [f32]) {
        let d = Vec2::new(
            f64::from(goal[0]) * POSITION_SCALE,
            f64::from(goal[1]) * POSITION_SCALE,
        );
        self.write_goal(d, f64::from(goal[2]) * PI, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ego(d: Vec2, heading: f64) -> [f32; 3] {
        let mut o = [0.0; 3];
        Observation::Egocentric.write_goal(d, heading, &mut o);
        o
    }

    fn close(a: [f32; 3], b: [f32; 3]) {
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() < 1e-6, "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn egocentric_hand_computed_cases() {
        // Dead ahead, 400 away, heading east.
        close(ego(Vec2::new(400.0, 0.0), 0.0), [0.5, 1.0, 0.0]);
        // Dead ahead heading north.
        close(ego(Vec2::new(0.0, 80.0), PI / 2.0), [0.1, 1.0, 0.0]);
        // Behind.
        close(ego(Vec2::new(-800.0, 0.0), 0.0), [1.0, -1.0, 0.0]);
        // To the left (counter-clockwise) of a heading east, and to the right.
        close(ego(Vec2::new(0.0, 160.0), 0.0), [0.2, 0.0, 1.0]);
        close(ego(Vec2::new(0.0, -160.0), 0.0), [0.2, 0.0, -1.0]);
        // Across the ±π wrap: headings just either side of π see the target behind them
        // with bearings just either side of 0 and the same cosine — no jump.
        let a = ego(Vec2::new(100.0, 0.0), PI - 1e-3);
        let b = ego(Vec2::new(100.0, 0.0), -PI + 1e-3);
        close(a, [0.125, -(1e-3f64).cos() as f32, -(1e-3f64).sin() as f32]);
        assert!((a[1] - b[1]).abs() < 1e-6 && (a[2] + b[2]).abs() < 1e-6);
        // The paper's layout jumps by ~2 in its heading input for the same 2e-3 rad turn.
        let mut p = [[0.0f32; 3]; 2];
        Observation::Paper.write_goal(Vec2::new(100.0, 0.0), PI - 1e-3, &mut p[0]);
        Observation::Paper.write_goal(Vec2::new(100.0, 0.0), -PI + 1e-3, &mut p[1]);
        assert!((p[0][2] - p[1][2]).abs() > 1.99);
    }

    #[test]
    fn bearing_reads_back_in_both_layouts_and_paper_converts() {
        for (d, h) in [
            (Vec2::new(300.0, -200.0), 2.5),
            (Vec2::new(-10.0, 1.0), -3.1),
            (Vec2::new(0.0, 500.0), 0.0),
        ] {
            let want = wrap_angle(d.y.atan2(d.x) - h);
            for o in [Observation::Paper, Observation::Egocentric] {
                let mut g = [0.0; 3];
                o.write_goal(d, h, &mut g);
                assert!((o.goal_bearing(&g) - want).abs() < 1e-5, "{o:?}");
            }
            let mut paper = [0.0; 3];
            Observation::Paper.write_goal(d, h, &mut paper);
            let mut conv = [0.0; 3];
            Observation::Egocentric.from_paper(&paper, &mut conv);
            close(conv, ego(d, h));
        }
    }

    #[test]
    fn layout_versions_round_trip() {
        for o in [Observation::Paper, Observation::Egocentric] {
            assert_eq!(
                Observation::from_layout_version(o.layout_version()),
                Some(o)
            );
        }
        assert_eq!(Observation::from_layout_version(3), None);
    }
}
