//! Equation (6) with Table 1, in the precedence the paper leaves implicit:
//! reach, then collision, then the late-step penalty, then the shaped distance term.

use super::config::RewardConfig;

/// What happened in the step, for the reward's precedence.
#[derive(Debug, Clone, Copy)]
pub struct StepFacts {
    pub reached: bool,
    pub collided: bool,
    /// Distance to the target before and after the step (the straight line's, or the way
    /// round's with `sim.reward.distance = "geodesic"`).
    pub prev_distance: f64,
    pub distance: f64,
    /// The 1-based number of this step in its episode.
    pub step: u32,
    /// Units travelled per step (v · dt).
    pub step_length: f64,
    /// The vehicle's clearance after the step (`clearance`), for the proximity cost.
    pub clearance: f64,
}

/// The gap the laser sees between the vehicle's body and the nearest obstacle: over the beams,
/// the range (from the centre) less the distance from the centre to the body's edge along
/// that beam (`edges`, [`super::lidar::Lidar::body_edges`]).
pub fn clearance(edges: &[f64], ranges: &[f64]) -> f64 {
    edges
        .iter()
        .zip(ranges)
        .map(|(e, r)| r - e)
        .fold(f64::INFINITY, f64::min)
}

pub fn reward(cfg: &RewardConfig, f: &StepFacts) -> f64 {
    if f.reached {
        return cfg.r_reach;
    }
    if f.collided {
        return cfg.r_collision;
    }
    let r = paper_shaping(cfg, f);
    if cfg.r_proximity == 0.0 {
        // The paper's reward, bit for bit (adding a zero cost could turn -0.0 into 0.0).
        return r;
    }
    let near = (1.0 - f.clearance / cfg.proximity_range).clamp(0.0, 1.0);
    r + cfg.r_proximity * near
}

/// The paper's terms for a step that neither reached nor collided.
fn paper_shaping(cfg: &RewardConfig, f: &StepFacts) -> f64 {
    let delta = f.distance - f.prev_distance;
    if delta > 0.0 && f.step > 2 * cfg.n_need {
        cfg.r_penalty
    } else if delta > 0.0 {
        cfg.lambda_grow * delta / f.step_length
    } else if delta < 0.0 {
        cfg.lambda_shrink * delta / f.step_length
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn facts(prev: f64, now: f64, step: u32) -> StepFacts {
        StepFacts {
            reached: false,
            collided: false,
            prev_distance: prev,
            distance: now,
            step,
            step_length: 5.0,
            clearance: 150.0,
        }
    }

    #[test]
    fn the_proximity_cost_grows_as_the_clearance_shrinks() {
        let c = RewardConfig {
            r_proximity: -0.2,
            ..RewardConfig::default()
        };
        let at = |clearance: f64| {
            reward(
                &c,
                &StepFacts {
                    clearance,
                    ..facts(100.0, 100.0, 3)
                },
            )
        };
        assert_eq!(at(150.0), 0.0);
        assert_eq!(at(20.0), 0.0);
        assert!((at(15.0) + 0.05).abs() < 1e-12);
        assert!((at(0.0) + 0.2).abs() < 1e-12);
        assert!((at(-3.0) + 0.2).abs() < 1e-12, "clamped");
        // Added to the paper's shaping; a reach or a collision ends the step without it.
        let f = StepFacts {
            clearance: 10.0,
            ..facts(105.0, 100.0, 3)
        };
        assert!((reward(&c, &f) - (0.11 - 0.1)).abs() < 1e-12);
        assert_eq!(reward(&c, &StepFacts { reached: true, ..f }), 1.0);
        assert_eq!(
            reward(
                &c,
                &StepFacts {
                    collided: true,
                    ..f
                }
            ),
            -1.0
        );
        // At the paper's 0 a close wall changes nothing.
        let paper = RewardConfig::default();
        assert_eq!(
            reward(&paper, &f),
            reward(
                &paper,
                &StepFacts {
                    clearance: 150.0,
                    ..f
                }
            )
        );
    }

    #[test]
    fn clearance_is_the_smallest_gap_over_the_beams() {
        // Edges 10 (ahead) and 5 (to a side): gaps 20 and 3.
        assert!((clearance(&[10.0, 5.0], &[30.0, 8.0]) - 3.0).abs() < 1e-12);
        assert_eq!(clearance(&[], &[]), f64::INFINITY);
    }

    #[test]
    fn each_branch() {
        let c = RewardConfig::default();
        let r = |f: StepFacts| reward(&c, &f);
        assert_eq!(
            r(StepFacts {
                reached: true,
                collided: true,
                ..facts(100.0, 110.0, 450)
            }),
            1.0
        );
        assert_eq!(
            r(StepFacts {
                collided: true,
                ..facts(100.0, 110.0, 450)
            }),
            -1.0
        );
        assert_eq!(r(facts(100.0, 105.0, 401)), -0.2);
        // Step 400 is not past 2 * n_need: the shaped term applies, -0.1 * 5 / 5.
        assert!((r(facts(100.0, 105.0, 400)) + 0.1).abs() < 1e-12);
        // Shrinking is rewarded, also late in the episode: -0.11 * -5 / 5.
        assert!((r(facts(105.0, 100.0, 450)) - 0.11).abs() < 1e-12);
        assert!((r(facts(102.5, 100.0, 3)) - 0.055).abs() < 1e-12);
        assert_eq!(r(facts(100.0, 100.0, 450)), 0.0);
    }
}
