//! The daemon's configuration: one TOML schema, `deny_unknown_fields` everywhere,
//! defaults equal to the papers' values, validated at load.
//!
//! Errors name the file, the line and the dotted key, and say what is allowed
//! (see [`ConfigError`]). `config/sim.toml` is embedded as the default
//! ([`EMBEDDED_SIM_CONFIG`]).

mod live;
mod locate;
mod schema;
mod validate;

#[cfg(test)]
mod tests;

pub use live::LIVE_KEYS;
pub use schema::*;

use std::path::Path;

/// `config/sim.toml`, the default configuration of `graspd sim`.
pub const EMBEDDED_SIM_CONFIG: &str = include_str!("../../config/sim.toml");

/// Why a configuration was refused.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The TOML is malformed, a key is unknown or a value has the wrong type.
    #[error("{file}:{line}:{column}: {key_text}{message}")]
    Parse {
        /// The file (or `<embedded …>`).
        file: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// Dotted key the error is at, when known.
        key: Option<String>,
        /// What the parser said.
        message: String,
        /// `"key `a.b`: "` or empty, for the message.
        key_text: String,
    },
    /// A value parsed but is not allowed.
    #[error("{file}:{line}: key `{key}`: {message}")]
    Invalid {
        /// The file (or `<embedded …>`).
        file: String,
        /// 1-based line of the key, or 0 when the key was not written (a default).
        line: usize,
        /// Dotted key.
        key: String,
        /// What is wrong and what is allowed.
        message: String,
    },
}

impl Config {
    /// Parses and validates configuration text; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, ConfigError> {
        let config: Config =
            toml::from_str(text).map_err(|e| locate::parse_error(text, file, &e))?;
        if let Err(problem) = validate::validate(&config) {
            let line = locate::line_of_key(text, &problem.key).unwrap_or(0);
            return Err(ConfigError::Invalid {
                file: file.to_string(),
                line,
                key: problem.key,
                message: problem.message,
            });
        }
        Ok(config)
    }

    /// Reads, parses and validates a configuration file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            file: file.clone(),
            source,
        })?;
        Self::from_toml_str(&text, &file)
    }

    /// The embedded `config/sim.toml`.
    pub fn embedded_sim() -> Result<Self, ConfigError> {
        Self::from_toml_str(EMBEDDED_SIM_CONFIG, "<embedded config/sim.toml>")
    }

    /// The sections teach mode reads (`[teach]`, `[control]`, `[robot]`).
    pub fn teach_setup(&self) -> crate::motion::teach::TeachSetup<'_> {
        crate::motion::teach::TeachSetup {
            teach: &self.teach,
            control: &self.control,
            robot: &self.robot,
        }
    }

    /// The sections `crate::pipeline::Pipeline::start` reads.
    pub fn pipeline_settings(&self) -> crate::pipeline::PipelineSettings<'_> {
        crate::pipeline::PipelineSettings {
            pipeline: &self.pipeline,
            threads: &self.threads,
            control: &self.control,
            robot: &self.robot,
        }
    }

    /// What `graspd doctor`'s host checks need of the file (`[control.realtime]`, the
    /// `[threads]` cores, whether the backend needs real time).
    pub fn host_needs(&self) -> crate::service::preflight::HostNeeds {
        let t = &self.threads;
        crate::service::preflight::HostNeeds {
            realtime_required: self.robot.backend == RobotBackend::Franka
                || self.control.realtime.require_realtime,
            realtime: self.control.realtime.clone(),
            stage_cores: vec![
                ("capture", t.capture.core),
                ("inference", t.inference.core),
                ("estimation", t.estimation.core),
                ("planner", t.planner.core),
                ("world", t.world.core),
            ],
        }
    }

    /// The effective configuration as TOML (every default written out).
    pub fn to_toml_string(&self) -> String {
        // Serializing plain structs of numbers, strings and arrays cannot fail;
        // fall back to the debug form rather than panic should it ever.
        toml::to_string(self).unwrap_or_else(|e| format!("# cannot render config: {e}\n# {self:?}"))
    }
}
