//! Named random streams derived from one `--seed`.
//!
//! Every consumer of randomness gets its own ChaCha8 stream keyed by (seed, stream, index), so
//! changing how much one consumer draws never shifts another (CleanRL's habit, made exact), and
//! an episode's draw is a pure function of its coordinates: that is what makes the fixed
//! evaluation sets fixed and resumed training identical to uninterrupted training.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The consumers of randomness. The discriminants are part of the determinism contract:
/// never renumber them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// Evaluation episode k of a map (start, target, random obstacles).
    EvalEpisode = 1,
    /// Training start pose (and random obstacles) of episode k.
    TrainStart = 2,
    /// Training target of target epoch j (one every `target_redraw_every` episodes).
    TrainTarget = 3,
    /// Exploration noise of training episode k.
    Noise = 4,
    /// Replay sampling during training episode k.
    Replay = 5,
    /// Network initialisation.
    Init = 6,
    /// Procedural map generation (its kind and attempt).
    MapGen = 7,
    /// The seed of evaluation episode k's generated map.
    EvalMap = 8,
    /// The seed of a training stage's j-th generated map.
    TrainMap = 9,
    /// Whether training episode k starts hard (`sim.hard_starts`): its own stream, so that
    /// the episodes that start as usual draw what they would without the option.
    TrainHardStart = 10,
    /// Whether the planner drives training episode k (`train.demos`): its own stream, so the
    /// actor's episodes draw what they would without the option.
    TrainDemo = 11,
}

fn splitmix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// FNV-1a, used to key streams by a map's name (stable across platforms and versions, unlike
/// `std::hash`).
pub fn hash_str(s: &str) -> u64 {
    hash_bytes(s.as_bytes())
}

/// FNV-1a over bytes.
pub fn hash_bytes(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    h
}

/// The RNG for `(seed, stream, key, index)`.
pub fn rng(seed: u64, stream: Stream, key: u64, index: u64) -> ChaCha8Rng {
    let mut x = splitmix64(seed);
    x = splitmix64(x ^ stream as u64);
    x = splitmix64(x ^ key);
    x = splitmix64(x ^ index);
    ChaCha8Rng::seed_from_u64(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_are_independent_and_repeatable() {
        let a = rng(0, Stream::EvalEpisode, 1, 2).next_u64();
        assert_eq!(a, rng(0, Stream::EvalEpisode, 1, 2).next_u64());
        assert_ne!(a, rng(0, Stream::EvalEpisode, 1, 3).next_u64());
        assert_ne!(a, rng(0, Stream::TrainStart, 1, 2).next_u64());
        assert_ne!(a, rng(1, Stream::EvalEpisode, 1, 2).next_u64());
    }
}
