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

use super::config::SimConfig;
use super::lidar::Lidar;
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

    /// The input for a beam's `range`, whose body edge is `edge` (< `max_range`), its
    /// divisor computed afresh: the reference [`RangeScale`] is tested against (the
    /// simulator and the controllers use the scale).
    #[cfg(test)]
    fn input(self, range: f64, edge: f64, max_range: f64) -> f32 {
        self.input_on(range, edge, max_range, log_span(edge, max_range))
    }

    /// The range an input stands for: the inverse of [`RangeInputs::input`], except that a
    /// range inside the body (a collision) reads as the body's edge.
    #[cfg(test)]
    fn range(self, input: f32, edge: f64, max_range: f64) -> f64 {
        self.range_on(input, edge, max_range, log_span(edge, max_range))
    }

    /// `input` with the beam's `log_span` (`ln(1 + (max_range − edge) / LOG_SCALE)`) given.
    fn input_on(self, range: f64, edge: f64, max_range: f64, log_span: f64) -> f32 {
        match self {
            RangeInputs::Linear => (range / max_range) as f32,
            RangeInputs::LogClearance => {
                let gap = (range - edge).clamp(0.0, max_range - edge);
                ((gap / LOG_SCALE).ln_1p() / log_span) as f32
            }
        }
    }

    fn range_on(self, input: f32, edge: f64, max_range: f64, log_span: f64) -> f64 {
        let x = f64::from(input);
        match self {
            RangeInputs::Linear => x * max_range,
            RangeInputs::LogClearance => edge + LOG_SCALE * (x * log_span).exp_m1(),
        }
    }
}

/// The log scale's divisor for a beam: the logarithm of the gap at the laser's reach.
fn log_span(edge: f64, max_range: f64) -> f64 {
    ((max_range - edge) / LOG_SCALE).ln_1p()
}

/// One simulator's range inputs, ready to use: the layout with each beam's body edge and its
/// log scale's divisor, computed once (the simulator, `apf` and a policy's conversion would
/// otherwise each carry the layout, the edges and the reach, and take two logarithms a beam
/// each step).
#[derive(Debug, Clone, PartialEq)]
pub struct RangeScale {
    pub layout: RangeInputs,
    max_range: f64,
    edges: Vec<f64>,
    log_spans: Vec<f64>,
}

impl RangeScale {
    /// The scale of the simulator `cfg` describes (its lidar's beams, its body).
    pub fn of(cfg: &SimConfig) -> RangeScale {
        RangeScale::of_lidar(cfg, &Lidar::new(cfg))
    }

    /// The same, with the simulator's lidar already built (its beams' body edges).
    pub fn of_lidar(cfg: &SimConfig, lidar: &Lidar) -> RangeScale {
        let edges = lidar.body_edges().to_vec();
        let log_spans = edges.iter().map(|&e| log_span(e, cfg.max_range)).collect();
        RangeScale {
            layout: cfg.range_inputs,
            max_range: cfg.max_range,
            edges,
            log_spans,
        }
    }

    /// Beam `i`'s input for `range`.
    pub fn input(&self, i: usize, range: f64) -> f32 {
        let layout = self.layout;
        layout.input_on(range, self.edges[i], self.max_range, self.log_spans[i])
    }

    /// The range beam `i`'s `input` stands for.
    pub fn range(&self, i: usize, input: f32) -> f64 {
        let layout = self.layout;
        layout.range_on(input, self.edges[i], self.max_range, self.log_spans[i])
    }

    /// The nearest gap the scan `inputs` (one per beam, on this scale) shows, on the log
    /// scale: min over beams of `ln(1 + c / 10) / ln(1 + (max_range − edge) / 10)`, `c` the
    /// gap between the body and what the beam hit. 0 at contact, 1 when no beam sees
    /// anything; what `train.ddpg.aux_clearance`'s head predicts.
    pub fn min_log_gap(&self, inputs: &[f32]) -> f32 {
        let log = RangeInputs::LogClearance;
        (0..self.edges.len()).fold(1.0, |m, i| {
            let gap = match self.layout {
                RangeInputs::LogClearance => inputs[i],
                RangeInputs::Linear => log.input_on(
                    self.range(i, inputs[i]),
                    self.edges[i],
                    self.max_range,
                    self.log_spans[i],
                ),
            };
            m.min(gap)
        })
    }

    /// Writes the inputs for `ranges` into `out`, one per beam.
    pub fn write(&self, ranges: &[f64], out: &mut [f32]) {
        for (i, (o, &r)) in out.iter_mut().zip(ranges).enumerate() {
            *o = self.input(i, r);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LOG: RangeInputs = RangeInputs::LogClearance;

    #[test]
    fn min_log_gap_is_the_nearest_gap_whatever_the_scale() {
        let cfg = SimConfig::default();
        for layout in [RangeInputs::Linear, LOG] {
            let scale = RangeScale::of(&SimConfig {
                range_inputs: layout,
                ..cfg.clone()
            });
            let n = cfg.beams;
            let mut ranges = vec![cfg.max_range; n];
            let mut inputs = vec![0.0; n];
            scale.write(&ranges, &mut inputs);
            assert_eq!(scale.min_log_gap(&inputs), 1.0, "{layout:?}: nothing seen");
            // Beam 0 (at −90°, edge 5) 10 units off the body; the front beam 9 (edge ~10)
            // 20 off: the side's gap is the nearer.
            ranges[0] = 15.0;
            ranges[9] = 30.0;
            scale.write(&ranges, &mut inputs);
            let want = 2f64.ln() / 15.5f64.ln();
            let got = f64::from(scale.min_log_gap(&inputs));
            assert!(
                (got - want).abs() < 1e-5,
                "{layout:?}: {got} against {want}"
            );
            // A beam inside the body (a collision) is contact.
            ranges[9] = 2.0;
            scale.write(&ranges, &mut inputs);
            assert_eq!(scale.min_log_gap(&inputs), 0.0, "{layout:?}: contact");
        }
    }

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
        // One layout's inputs rewritten in the other through the ranges they stand for, on
        // a simulator's beams (edges 5 to 10.9).
        let cfg = |layout| SimConfig {
            range_inputs: layout,
            ..SimConfig::default()
        };
        let (lin_scale, log_scale) = (
            RangeScale::of(&cfg(RangeInputs::Linear)),
            RangeScale::of(&cfg(LOG)),
        );
        let ranges: Vec<f64> = (0..20).map(|i| 5.0 + 7.3 * f64::from(i)).collect();
        let (mut lin, mut log) = ([0.0; 20], [0.0; 20]);
        lin_scale.write(&ranges, &mut lin);
        log_scale.write(&ranges, &mut log);
        let edges = Lidar::new(&cfg(LOG)).body_edges().to_vec();
        for i in 0..20 {
            // The scale's inputs are the layout's, bit for bit.
            assert_eq!(log[i], LOG.input(ranges[i], edges[i], 150.0));
            assert_eq!(
                lin[i],
                RangeInputs::Linear.input(ranges[i], edges[i], 150.0)
            );
            let to_log = log_scale.input(i, lin_scale.range(i, lin[i]));
            assert!(
                (to_log - log[i]).abs() < 1e-5,
                "{i}: {to_log} vs {}",
                log[i]
            );
            let to_lin = lin_scale.input(i, log_scale.range(i, log[i]));
            // A range inside the body reads back as its edge.
            let want = RangeInputs::Linear.input(ranges[i].max(edges[i]), 0.0, 150.0);
            assert!((to_lin - want).abs() < 1e-5, "{i}: {to_lin} vs {want}");
        }
    }
}
