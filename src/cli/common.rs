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

/// Starts `graspd run --record FILE` / `--viewer ADDR`'s recorder on `pipeline`'s taps,
/// beside the planner's core.
pub fn start_recorder(
    path: Option<&Path>,
    viewer: Option<&str>,
    config: &Config,
    pipeline: &graspd::pipeline::Pipeline,
    taps: graspd::pipeline::tap::TapReceivers,
) -> Result<graspd::pipeline::recorder::Recorder> {
    use graspd::pipeline::recorder::{Recorder, RecorderInputs};
    let inputs = RecorderInputs {
        cameras: config.cameras.clone(),
        model: load_model(config)?,
        placement: config.threads.planner,
    };
    let recorder = Recorder::start(path, viewer, inputs, pipeline.shared(), taps)?;
    if let Some(p) = path {
        tracing::info!("recording to {}", p.display());
    }
    Ok(recorder)
}

/// Closes the recording; a failed recording is logged (the run itself went on).
pub fn finish_recorder(recorder: graspd::pipeline::recorder::Recorder) {
    match recorder.finish() {
        Ok(end) => match end.path {
            Some(p) => tracing::info!(
                "recorded {} messages to {} (graspd replay {} summarizes it)",
                end.messages,
                p.display(),
                p.display()
            ),
            None => tracing::info!("live view closed after {} messages", end.messages),
        },
        Err(e) => tracing::error!("{e}"),
    }
}
