//! How the laser's ranges become the observation's first `beams` inputs, each in [0, 1]:
//!
//! - `linear` (the paper's, the default): the range / `max_range`. A gap of 5 units to a wall,
//!   one step from contact, is 0.03 of the input's span.
//! - `log_clearance`: the gap between the body and what the beam hit, `c = range − edge`
//!   (`edge` the distance from the centre to the body's edge along that beam), on a log scale:
//!   `ln(1 + c / 10) / ln(1 + (max_range − edge) / 10)`. Contact reads 0 on every beam and
//!   nothing seen 1; the first 10 units of gap take a quarter of the span (against 0.07 in
//!   `linear`), and the input moves ~5.5× as far per unit at contact as `linear`, as far at a gap of 45.
//!
//! The layout of the target inputs (`sim.observation`) is separate; both are recorded in a
//! policy's config, and a policy reads a simulator of the other range layout through the
//! ranges its inputs stand for ([`RangeInputs::range`]).

use serde::{Deserialize, Serialize};

/// The gap (units) at which the log scale's slope has halved from contact's: two steps.
pub const LOG_SCALE: f64 = 10.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RangeInputs {
    #[default]
    Linear,
    LogClearance,
}

impl RangeInputs {
    /// The config value that names it.
    pub fn name(self) -> &'static str {
        match self {
            RangeInputs::Linear => "linear",
            RangeInputs::LogClearance => "log_clearance",
        }
    }

    pub fn is_linear(&self) -> bool {
        *self == RangeInputs::Linear
    }

    /// The input for a beam's `range`, whose body edge is `edge` (< `max_range`).
    pub fn input(self, range: f64, edge: f64, max_range: f64) -> f32 {
        match self {
            RangeInputs::Linear => (range / max_range) as f32,
            RangeInputs::LogClearance => {
                let span = max_range - edge;
                let gap = (range - edge).clamp(0.0, span);
                ((gap / LOG_SCALE).ln_1p() / (span / LOG_SCALE).ln_1p()) as f32
            }
        }
    }

    /// The range an input stands for: the inverse of [`RangeInputs::input`], except that a
    /// range inside the body (a collision) reads as the body's edge.
    pub fn range(self, input: f32, edge: f64, max_range: f64) -> f64 {
        let x = f64::from(input);
        match self {
            RangeInputs::Linear => x * max_range,
            RangeInputs::LogClearance => {
                let span = max_range - edge;
                edge + LOG_SCALE * (x * (span / LOG_SCALE).ln_1p()).exp_m1()
            }
        }
    }

    /// Writes the inputs for `ranges` into `out`, one per beam.
    pub fn write(self, ranges: &[f64], edges: &[f64], max_range: f64, out: &mut [f32]) {
        for ((o, &r), &e) in out.iter_mut().zip(ranges).zip(edges) {
            *o = self.input(r, e, max_range);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LOG: RangeInputs = RangeInputs::LogClearance;

    #[test]
    fn log_clearance_hand_computed_cases() {
        // A front beam (edge 10) of a 150-unit laser: contact 0, nothing seen 1.
        assert_eq!(LOG.input(10.0, 10.0, 150.0), 0.0);
        assert_eq!(LOG.input(150.0, 10.0, 150.0), 1.0);
        // Inside the body (a collision) is contact too.
        assert_eq!(LOG.input(3.0, 10.0, 150.0), 0.0);
        // A 10-unit gap: ln 2 / ln 15.
        let want = 2f64.ln() / 15f64.ln();
        assert!((f64::from(LOG.input(20.0, 10.0, 150.0)) - want).abs() < 1e-7);
        // A side beam (edge 5) at the same gap reads the same, though its range is shorter,
        // up to the spans' ratio: ln 15 against ln 15.5.
        let side = f64::from(LOG.input(15.0, 5.0, 150.0));
        assert!((side - 2f64.ln() / 15.5f64.ln()).abs() < 1e-7);
        // The paper's: the range over the reach, whatever the edge.
        assert_eq!(RangeInputs::Linear.input(75.0, 10.0, 150.0), 0.5);
    }

    #[test]
    fn log_clearance_is_monotone_and_steepest_at_contact() {
        let mut last = -1.0;
        for i in 0..=1400 {
            let r = 10.0 + f64::from(i) * 0.1;
            let x = LOG.input(r, 10.0, 150.0);
            assert!(x > last, "at {r}");
            last = x;
        }
        let slope = |r: f64| f64::from(LOG.input(r + 1.0, 10.0, 150.0) - LOG.input(r, 10.0, 150.0));
        let linear = 1.0 / 150.0;
        assert!(slope(10.0) > 4.5 * linear, "{}", slope(10.0) / linear);
        assert!(slope(100.0) < linear);
    }

    #[test]
    fn range_reads_back_and_converts_both_ways() {
        for layout in [RangeInputs::Linear, LOG] {
            for r in [10.0, 10.5, 17.0, 63.0, 149.0, 150.0] {
                let back = layout.range(layout.input(r, 10.0, 150.0), 10.0, 150.0);
                assert!((back - r).abs() < 1e-4, "{layout:?} {r} -> {back}");
            }
        }
        // One layout's inputs rewritten in the other through the ranges they stand for.
        let edges = [5.0, 7.0, 10.0];
        let ranges = [40.0, 7.5, 150.0];
        let (mut lin, mut log) = ([0.0; 3], [0.0; 3]);
        RangeInputs::Linear.write(&ranges, &edges, 150.0, &mut lin);
        LOG.write(&ranges, &edges, 150.0, &mut log);
        for i in 0..3 {
            let to_log = LOG.input(
                RangeInputs::Linear.range(lin[i], edges[i], 150.0),
                edges[i],
                150.0,
            );
            assert!(
                (to_log - log[i]).abs() < 1e-5,
                "{i}: {to_log} vs {}",
                log[i]
            );
            let to_lin =
                RangeInputs::Linear.input(LOG.range(log[i], edges[i], 150.0), edges[i], 150.0);
            assert!(
                (to_lin - lin[i]).abs() < 1e-5,
                "{i}: {to_lin} vs {}",
                lin[i]
            );
        }
    }
}
