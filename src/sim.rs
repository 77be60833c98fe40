//! The simulated world of the paper (§2.4, §3.1, §3.2). No I/O, no RNG of its own (draws take
//! their stream from [`crate::seed`]), no knowledge of networks or threads.

pub mod agent;
pub mod config;
pub mod env;
pub mod episode;
pub mod geodesic;
pub mod geometry;
pub mod grid;
pub mod lidar;
pub mod observation;
pub mod range_inputs;
pub mod reward;
pub mod world;

pub use agent::Pose;
pub use config::{ProgressDistance, RewardConfig, SimConfig};
pub use env::{Env, Event, Step};
pub use episode::{DrawError, Drawer, EpisodeSpec};
pub use geometry::Vec2;
pub use observation::Observation;
pub use range_inputs::{RangeInputs, RangeScale};
