//! Exploration noise. The paper gives none, so both classical choices are here:
//! - `gaussian` (default): independent N(0, σ²) per step. TD3 (Fujimoto et al., 2018) found it
//!   as good as correlated noise for DDPG-style learners, and it needs no state, so a
//!   checkpoint between episodes holds nothing of it.
//! - `ou`: Ornstein–Uhlenbeck, x ← x + θ(0 − x) + σ·N(0, 1), reset every episode (the original
//!   DDPG paper's choice), for temporally correlated turning.
//!
//! σ decays linearly from `sigma_start` to `sigma_end` over the first `decay_fraction` of
//! the run's episodes, then stays.

use rand::RngExt;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NoiseKind {
    Gaussian,
    Ou,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NoiseConfig {
    pub kind: NoiseKind,
    pub sigma_start: f64,
    pub sigma_end: f64,
    pub decay_fraction: f64,
    /// OU mean reversion per step.
    pub ou_theta: f64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        NoiseConfig {
            kind: NoiseKind::Gaussian,
            sigma_start: 0.3,
            sigma_end: 0.05,
            decay_fraction: 0.5,
            ou_theta: 0.15,
        }
    }
}

impl NoiseConfig {
    /// σ for episode `episode` of a run of `total` episodes.
    pub fn sigma(&self, episode: u64, total: u64) -> f64 {
        let span = (self.decay_fraction * total as f64).max(1.0);
        let f = (episode as f64 / span).min(1.0);
        self.sigma_start + (self.sigma_end - self.sigma_start) * f
    }

    pub fn validate(&self) -> Result<(), String> {
        for (key, v) in [
            ("sigma_start", self.sigma_start),
            ("sigma_end", self.sigma_end),
            ("decay_fraction", self.decay_fraction),
            ("ou_theta", self.ou_theta),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!(
                    "train.noise.{key} must be finite and >= 0, got {}",
                    crate::sim::config::num(v)
                ));
            }
        }
        Ok(())
    }
}

/// A standard normal draw (Box–Muller; one of the pair, so each draw uses two uniforms and
/// the stream position never depends on history).
pub fn standard_normal(rng: &mut impl rand::Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[derive(Debug, Clone, Default)]
pub struct Noise {
    ou: f64,
}

impl Noise {
    pub fn reset(&mut self) {
        self.ou = 0.0;
    }

    pub fn sample(&mut self, cfg: &NoiseConfig, sigma: f64, rng: &mut impl rand::Rng) -> f64 {
        let z = standard_normal(rng);
        match cfg.kind {
            NoiseKind::Gaussian => sigma * z,
            NoiseKind::Ou => {
                self.ou += -cfg.ou_theta * self.ou + sigma * z;
                self.ou
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn sigma_decays_then_holds() {
        let c = NoiseConfig::default();
        assert_eq!(c.sigma(0, 100), 0.3);
        assert!((c.sigma(25, 100) - 0.175).abs() < 1e-12);
        assert!((c.sigma(50, 100) - 0.05).abs() < 1e-12);
        assert!((c.sigma(99, 100) - 0.05).abs() < 1e-12);
    }

    #[test]
    fn normal_draws_have_unit_variance() {
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let xs: Vec<f64> = (0..20_000).map(|_| standard_normal(&mut r)).collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
    }

    #[test]
    fn ou_is_correlated_and_resets() {
        let cfg = NoiseConfig {
            kind: NoiseKind::Ou,
            ..NoiseConfig::default()
        };
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut n = Noise::default();
        let xs: Vec<f64> = (0..5000).map(|_| n.sample(&cfg, 0.2, &mut r)).collect();
        let lag1: f64 =
            xs.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / xs.iter().map(|x| x * x).sum::<f64>();
        assert!((lag1 - 0.85).abs() < 0.05, "{lag1}");
        n.reset();
        assert_eq!(n.ou, 0.0);
    }
}
