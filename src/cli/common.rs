//! Shared CLI plumbing: loading the config and the model.

use std::path::Path;

use anyhow::{Context, Result};
use graspd::config::Config;
use graspd::model::PandaModel;

/// The config at `path`, or the embedded `config/sim.toml`.
pub fn load_config(path: Option<&Path>) -> Result<Config> {
    Ok(match path {
        Some(p) => Config::load(p)?,
        None => Config::embedded_sim()?,
    })
}

/// The robot model the config names (its URDF or the embedded one).
pub fn load_model(config: &Config) -> Result<PandaModel> {
    match &config.robot.urdf {
        Some(path) => PandaModel::from_urdf_file(path).with_context(|| {
            format!(
                "robot.urdf = {} (remove the key to use the embedded Panda)",
                path.display()
            )
        }),
        None => Ok(PandaModel::embedded()?),
    }
}
