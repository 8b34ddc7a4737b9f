//! The `[service]` section: logging, the period of the statistics line, what a fault does
//! (`on_fault`) and where the control socket of `graspd ctl` lives.

use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::bounds::Bounds;

/// `[service]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServiceConfig {
    /// Log filter (`error`, `warn`, `info`, `debug`, `trace`, or a tracing filter); `RUST_LOG` overrides.
    pub log_level: String,
    /// Period of the loop statistics log line (s).
    pub stats_interval_s: f64,
    /// What `graspd run` does after a safety stop or a robot fault: `hold` (default) stays
    /// up holding the arm and waits for `graspd ctl recover`; `exit` brings the arm to rest
    /// and exits with the fault's code (3, 4 or 5).
    pub on_fault: OnFault,
    /// The control socket of `graspd ctl`; absent = `control.sock` under
    /// `$RUNTIME_DIRECTORY`, `/run/graspd`, `$XDG_RUNTIME_DIR/graspd` or the temp dir
    /// (the first that is writable).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub control_socket: Option<std::path::PathBuf>,
}

impl ServiceConfig {
    /// `service.stats_interval_s`: a status line at least once a day, at most ten a second.
    pub const STATS_INTERVAL_S: Bounds = Bounds::new(0.1, 86_400.0, "s");

    /// The period of the status line (the default's when out of bounds; validation refuses that).
    pub fn stats_interval(&self) -> Duration {
        Self::STATS_INTERVAL_S
            .seconds(self.stats_interval_s)
            .unwrap_or(Duration::from_secs(5))
    }
}

impl Default for ServiceConfig {
    fn default() -> Self {
        ServiceConfig {
            log_level: "info".into(),
            stats_interval_s: 5.0,
            on_fault: OnFault::Hold,
            control_socket: None,
        }
    }
}

/// `service.on_fault`: what `graspd run` does after a safety stop or a robot fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum OnFault {
    /// Stay up, hold the arm, report the reason, wait for `graspd ctl recover`.
    #[default]
    Hold,
    /// Bring the arm to rest and exit with the fault's code.
    Exit,
}
