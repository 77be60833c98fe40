//! navtui: a terminal simulator and policy playground for deep-RL navigation, reproducing
//! *Autonomous Navigation with Improved Hierarchical Neural Network Based on Deep
//! Reinforcement Learning*.
//!
//! The rooms, in the direction data flows (nothing lower imports anything higher):
//! - [`map`]: map files (TOML schema, validation, the bundled maps).
//! - [`sim`]: the world: geometry, agent kinematics, lidar, reward, episode draws, `Env`.
//! - [`mapgen`]: procedural maps (rooms, clutter, corridors), checked solvable; `gen:KIND`.
//! - [`seed`]: named random streams from one `--seed`.
//! - [`csv`]: the logs' CSV rows (a map's name quoted when it holds a comma).
//! - [`controller`]: the observation → action interface, and the classical controllers.
//! - [`planner`]: the privileged planner (sees the whole map), the ceiling of an episode set.
//! - [`eval`]: the parallel runner over fixed episode sets, its reports and traces.
//! - [`config`]: the run's whole configuration (`[sim]`, `[train]`).
//! - [`nn`]: dense layers over one f32 product (matrixmultiply's bits), the actors and the
//!   critic, Adam, tensor files.
//! - [`rl`]: replay, noise, the DDPG update, the training loop, checkpoints.
//! - [`policy`]: policy files and the policy controller.
//! - [`worker`]: the thread that owns env + agent: commands in, reports and snapshots out.
//! - [`ui`]: the interactive session (app state, keymap, views), drawn from snapshots only.
//! - [`report`]: Table 2 over seeds, training curves, and the pictures (plotters).
//! - [`cli`]: clap types; [`headless`]: the `--no-ui` commands; [`signals`]: stopping on
//!   SIGINT, SIGTERM and SIGHUP.

/// `eprintln!` that a closed stderr does not panic: after SIGHUP (the terminal gone), or with
/// the reader of `2>&1 | tee` dead, a command still has a checkpoint to save, a trace to
/// remove and a status to exit with.
#[macro_export]
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

pub mod cli;
pub mod config;
pub mod controller;
pub mod csv;
pub mod eval;
pub mod fsio;
pub mod headless;
pub mod map;
pub mod mapgen;
pub mod memory;
pub mod nn;
pub mod planner;
pub mod policy;
pub mod report;
pub mod rl;
pub mod seed;
pub mod signals;
pub mod sim;
pub mod ui;
pub mod worker;
