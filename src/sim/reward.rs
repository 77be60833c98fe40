//! Equation (6) with Table 1, in the precedence the paper leaves implicit:
//! reach, then collision, then the late-step penalty, then the shaped distance term.

use super::config::RewardConfig;

/// What happened in the step, for the reward's precedence.
#[derive(Debug, Clone, Copy)]
pub struct StepFacts {
    pub reached: bool,
    pub collided: bool,
    /// Distance to the target before and after the step.
    pub prev_distance: f64,
    pub distance: f64,
    /// The 1-based number of this step in its episode.
    pub step: u32,
    /// Units travelled per step (v · dt).
    pub step_length: f64,
}

pub fn reward(cfg: &RewardConfig, f: &StepFacts) -> f64 {
    let delta = f.distance - f.prev_distance;
    if f.reached {
        cfg.r_reach
    } else if f.collided {
        cfg.r_collision
    } else if delta > 0.0 && f.step > 2 * cfg.n_need {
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
        }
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
