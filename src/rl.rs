//! Learning: the replay memory, exploration noise, the DDPG update, and the training loop with
//! its schedules, logs and checkpoints.

pub mod checkpoint;
pub mod config;
pub mod ddpg;
pub mod fork;
pub mod noise;
pub mod nstep;
pub mod priority;
pub mod replay;
pub mod run;
pub mod shadow;
pub mod train;
