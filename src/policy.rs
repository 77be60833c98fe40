//! Policy files (filled in by the learning core).

use crate::controller::Controller;
use crate::sim::SimConfig;

pub fn load_controller(name: &str, _sim: &SimConfig) -> anyhow::Result<Box<dyn Controller>> {
    anyhow::bail!("policy `{name}`: loading policies is not available yet")
}
