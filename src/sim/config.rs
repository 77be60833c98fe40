//! Every number of the simulated world, with the paper's values as defaults (§3.1, §3.2,
//! Table 1). Overridable from the `[sim]` table of a config file.

use super::lidar::Lidar;
use super::observation::Observation;
use super::range_inputs::RangeInputs;
use serde::{Deserialize, Serialize};

/// Laser beams at most (each is a ray cast per step and an input of every network).
pub const MAX_BEAMS: usize = 1000;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Agent rectangle length along its heading and width across it.
    pub agent_length: f64,
    pub agent_width: f64,
    /// Speed (units per second) and time step (seconds): 5 units a step.
    pub speed: f64,
    pub dt: f64,
    /// Largest heading change per step, degrees (action 1.0).
    pub max_turn_deg: f64,
    pub beams: usize,
    /// Beams spread evenly over this forward field of view, degrees.
    pub fov_deg: f64,
    pub max_range: f64,
    /// The target is reached at a centre-to-centre distance at most this.
    pub reach_radius: f64,
    pub max_steps: u32,
    /// Smallest start-to-target distance of a drawn episode.
    pub min_start_target_distance: f64,
    /// Training draws a new target every this many episodes.
    pub target_redraw_every: u64,
    /// Occupancy-grid cell for the path-existence check.
    pub grid_cell: f64,
    /// Position samples tried before a draw gives up with an error.
    pub max_draw_tries: u32,
    /// Not in the paper (its 0 draws every training start uniformly, and is not written to
    /// files): the share of training episodes that start hard, beside an obstacle that stands
    /// in the straight drive to the target (`Drawer::is_hard_start`). Evaluation draws are
    /// never hard.
    #[serde(skip_serializing_if = "is_zero")]
    pub hard_starts: f64,
    /// A hard start's gap: its centre at most this beyond the clearance every start has
    /// (the agent's half diagonal) from the obstacle nearest it (the border does not count).
    #[serde(skip_serializing_if = "is_default_hard_start_gap")]
    pub hard_start_gap: f64,
    /// The target inputs' layout: "paper" (v1) or "egocentric" (v2). Not written when
    /// paper, so that paper runs write the files they always did.
    #[serde(skip_serializing_if = "Observation::is_paper")]
    pub observation: Observation,
    /// The range inputs' scale: "linear" (the paper's) or "log_clearance". Not written when
    /// linear.
    #[serde(skip_serializing_if = "RangeInputs::is_linear")]
    pub range_inputs: RangeInputs,
    pub reward: RewardConfig,
}

/// Equation (6) with Table 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RewardConfig {
    pub r_reach: f64,
    pub r_collision: f64,
    pub r_penalty: f64,
    pub n_need: u32,
    /// λ1, applied when the distance to the target grew.
    pub lambda_grow: f64,
    /// λ2, applied when it shrank.
    pub lambda_shrink: f64,
    /// Not in the paper (its 0 leaves the reward as it was, and is not written to files): a
    /// cost on every step that ends neither in a reach nor a collision, `r_proximity · (1 −
    /// c / proximity_range)` while the vehicle's clearance `c` (the smallest laser range less
    /// the body's extent along that beam) is under `proximity_range`.
    #[serde(skip_serializing_if = "is_zero")]
    pub r_proximity: f64,
    #[serde(skip_serializing_if = "is_default_proximity_range")]
    pub proximity_range: f64,
    /// Not in the paper (its "euclidean" is not written to files): the distance whose change
    /// the shaped term pays for. "geodesic" is the way round the obstacles
    /// ([`super::geodesic::PathField`]), so a detour round a wall is progress; the reach is
    /// still the straight line.
    #[serde(skip_serializing_if = "ProgressDistance::is_euclidean")]
    pub distance: ProgressDistance,
    /// Not in the paper (its 0 is not written to files), with `distance = "geodesic"` only:
    /// the way round counts a cell whose body-to-obstacle gap is under this margin up to
    /// twice its length (`1 + (1 − gap / margin)`), so the shortest way keeps off the walls
    /// and the progress paid near a wall's end leads away from it first.
    #[serde(skip_serializing_if = "is_zero")]
    pub geodesic_margin: f64,
}

/// A value from the user as an error message shows it: `{}` of f64 writes 1e-300 as 300
/// digits, so a value that small (or that large) is written with an exponent.
pub fn num(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e15).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// The most steps an episode may have (the paper's 500 × 200).
pub const MAX_STEPS: u32 = 100_000;

/// The largest `sim.reward.geodesic_margin`, in units (beyond the laser's 150 the agent could
/// not see what the margin charges for).
pub const MAX_GEODESIC_MARGIN: f64 = 100.0;

/// The distance of the reward's shaped term (`sim.reward.distance`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ProgressDistance {
    /// The paper's: the straight line to the target.
    #[default]
    Euclidean,
    /// Along free grid cells round the obstacles, to the target.
    Geodesic,
}

impl ProgressDistance {
    pub fn is_euclidean(&self) -> bool {
        *self == ProgressDistance::Euclidean
    }
}

/// `proximity_range` by default: two body widths.
pub const PROXIMITY_RANGE: f64 = 20.0;

/// For `skip_serializing_if`: an option that is off at 0 is not written.
pub(crate) fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

fn is_default_proximity_range(v: &f64) -> bool {
    *v == PROXIMITY_RANGE
}

/// `hard_start_gap` by default: two body widths, the distance the late collisions were
/// misjudged from (7–15 units from the centre the step before: README, "Where it stands").
pub const HARD_START_GAP: f64 = 20.0;

fn is_default_hard_start_gap(v: &f64) -> bool {
    *v == HARD_START_GAP
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            agent_length: 20.0,
            agent_width: 10.0,
            speed: 50.0,
            dt: 0.1,
            max_turn_deg: 6.0,
            beams: 20,
            fov_deg: 180.0,
            max_range: 150.0,
            reach_radius: 20.0,
            max_steps: 500,
            min_start_target_distance: 100.0,
            target_redraw_every: 30,
            grid_cell: 5.0,
            max_draw_tries: 20_000,
            hard_starts: 0.0,
            hard_start_gap: HARD_START_GAP,
            observation: Observation::Paper,
            range_inputs: RangeInputs::Linear,
            reward: RewardConfig::default(),
        }
    }
}

impl Default for RewardConfig {
    fn default() -> Self {
        RewardConfig {
            r_reach: 1.0,
            r_collision: -1.0,
            r_penalty: -0.2,
            n_need: 200,
            lambda_grow: -0.1,
            lambda_shrink: -0.11,
            r_proximity: 0.0,
            proximity_range: PROXIMITY_RANGE,
            distance: ProgressDistance::Euclidean,
            geodesic_margin: 0.0,
        }
    }
}

impl SimConfig {
    pub fn step_length(&self) -> f64 {
        self.speed * self.dt
    }

    /// Radius that clears the agent rectangle in any heading.
    pub fn clearance(&self) -> f64 {
        (self.agent_length * self.agent_length + self.agent_width * self.agent_width).sqrt() / 2.0
    }

    /// Observation length: the ranges, (dx, dy), heading.
    pub fn obs_len(&self) -> usize {
        self.beams + 3
    }

    /// Checks what serde cannot: positive sizes, at least two beams, and so on.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("agent_length", self.agent_length),
            ("agent_width", self.agent_width),
            ("speed", self.speed),
            ("dt", self.dt),
            ("max_turn_deg", self.max_turn_deg),
            ("fov_deg", self.fov_deg),
            ("max_range", self.max_range),
            ("reach_radius", self.reach_radius),
            ("grid_cell", self.grid_cell),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!(
                    "sim.{name} must be finite and positive, got {}",
                    num(v)
                ));
            }
        }
        // A turn past half a circle wraps the other way; a body past the largest map is no
        // agent. Both also bound the turn sweep's bisection (`agent::sweep_touches`).
        if self.max_turn_deg > 180.0 {
            return Err(format!(
                "sim.max_turn_deg must be at most 180, got {}",
                num(self.max_turn_deg)
            ));
        }
        for (name, v) in [
            ("agent_length", self.agent_length),
            ("agent_width", self.agent_width),
        ] {
            if v > crate::map::MAX_SIDE {
                return Err(format!(
                    "sim.{name} must be at most {} units (a map's largest side), got {}",
                    crate::map::MAX_SIDE,
                    num(v)
                ));
            }
        }
        // NaN or a negative distance would make every draw fail (or none), silently.
        let d = self.min_start_target_distance;
        if !(d.is_finite() && d >= 0.0) {
            return Err(format!(
                "sim.min_start_target_distance must be finite and >= 0, got {}",
                num(d)
            ));
        }
        if !(0.0..=1.0).contains(&self.hard_starts) {
            return Err(format!(
                "sim.hard_starts is a share of the training episodes: between 0 and 1, got {}",
                num(self.hard_starts)
            ));
        }
        let gap = self.hard_start_gap;
        if !(gap.is_finite() && gap > 0.0 && gap <= crate::map::MAX_SIDE) {
            return Err(format!(
                "sim.hard_start_gap must be positive and at most {} units, got {}",
                crate::map::MAX_SIDE,
                num(gap)
            ));
        }
        // A gap without a share would change nothing but the file (and so the config studies
        // compare).
        if self.hard_starts == 0.0 && gap != HARD_START_GAP {
            return Err(format!(
                "sim.hard_start_gap = {} does nothing without sim.hard_starts (a share above 0)",
                num(gap)
            ));
        }
        let r = &self.reward;
        for (name, v) in [
            ("r_reach", r.r_reach),
            ("r_collision", r.r_collision),
            ("r_penalty", r.r_penalty),
            ("lambda_grow", r.lambda_grow),
            ("lambda_shrink", r.lambda_shrink),
            ("r_proximity", r.r_proximity),
        ] {
            // Rewards are summed into returns and targets: one inf or NaN poisons a run.
            if !(v.is_finite() && v.abs() <= 1e6) {
                return Err(format!(
                    "sim.reward.{name} must be finite and within ±1e6, got {}",
                    num(v)
                ));
            }
        }
        if r.r_proximity > 0.0 {
            return Err(format!(
                "sim.reward.r_proximity is a cost: at most 0 (e.g. -0.1), got {}",
                num(r.r_proximity)
            ));
        }
        // The laser sees at most max_range from the centre, the body reaching length / 2 of
        // it: a longer range would charge the cost in open space. Unused at the paper's 0.
        let (range, seen) = (r.proximity_range, self.max_range - self.agent_length / 2.0);
        if r.r_proximity != 0.0 && !(range.is_finite() && range > 0.0 && range <= seen) {
            return Err(format!(
                "sim.reward.proximity_range must be positive and at most sim.max_range less half \
                 the agent's length ({}), got {}",
                num(seen),
                num(range)
            ));
        }
        let m = r.geodesic_margin;
        if !(m.is_finite() && (0.0..=MAX_GEODESIC_MARGIN).contains(&m)) {
            return Err(format!(
                "sim.reward.geodesic_margin must be in [0, {MAX_GEODESIC_MARGIN}] (units), got {}",
                num(m)
            ));
        }
        if m > 0.0 && r.distance.is_euclidean() {
            return Err(format!(
                "sim.reward.geodesic_margin = {} needs sim.reward.distance = \"geodesic\" (the \
                 straight line has no way round to keep off the walls)",
                num(m)
            ));
        }
        if !(2..=MAX_BEAMS).contains(&self.beams) {
            return Err(format!(
                "sim.beams must be between 2 and {MAX_BEAMS}, got {}",
                self.beams
            ));
        }
        // A field of view past a full turn would lay beams over each other.
        if self.fov_deg > 360.0 {
            return Err(format!(
                "sim.fov_deg must be at most 360, got {}",
                num(self.fov_deg)
            ));
        }
        // The log scale runs from the body's edge to the laser's reach along every beam (the
        // edges themselves, not the half diagonal: a beam at a corner may round above it).
        if !self.range_inputs.is_linear() {
            let widest = Lidar::new(self)
                .body_edges()
                .iter()
                .fold(0.0, |a: f64, &e| a.max(e));
            if self.max_range <= widest {
                return Err(format!(
                    "sim.range_inputs = \"{}\" needs sim.max_range above the body's reach \
                     along its beams ({}), got {}",
                    self.range_inputs.name(),
                    num(widest),
                    num(self.max_range)
                ));
            }
        }
        // An episode's steps are what an evaluation's time is counted in: 500 episodes of
        // 4 billion steps each would not end in the user's lifetime.
        if self.max_steps > MAX_STEPS {
            return Err(format!(
                "sim.max_steps must be at most {MAX_STEPS}, got {}",
                self.max_steps
            ));
        }
        // Each try is a path search on the grid: past a million, an impossible map would
        // take hours to be called impossible.
        if self.max_draw_tries > 1_000_000 {
            return Err(format!(
                "sim.max_draw_tries must be at most 1000000, got {}",
                self.max_draw_tries
            ));
        }
        for (key, v) in [
            ("max_steps", u64::from(self.max_steps)),
            ("target_redraw_every", self.target_redraw_every),
            ("max_draw_tries", u64::from(self.max_draw_tries)),
        ] {
            if v == 0 {
                return Err(format!("sim.{key} must be positive, got 0"));
            }
        }
        Ok(())
    }
}
