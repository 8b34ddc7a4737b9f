//! `graspd ctl [--socket PATH] status|pause|resume|stop|recover|set KEY VALUE|get KEY`:
//! talks to a running `graspd run` over its control socket
//! ([`graspd::service::control_socket`]) and prints the answer, one JSON object, on
//! stdout. A refused request exits 1 with the reason.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Result, bail};
use graspd::service::control_socket::{self, ControlRequest};

/// Arguments of `graspd ctl`.
#[derive(clap::Args)]
pub struct CtlArgs {
    /// The daemon's socket (default: `service.control_socket` of `--config`, else the
    /// first `control.sock` under $RUNTIME_DIRECTORY, /run/graspd, $XDG_RUNTIME_DIR/graspd
    /// or the temp dir).
    #[arg(long)]
    pub socket: Option<PathBuf>,
    /// The daemon's config file (for `service.control_socket`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// How long to wait for the answer (s).
    #[arg(long, default_value_t = 30.0)]
    pub timeout: f64,
    /// What to ask.
    #[command(subcommand)]
    pub command: CtlCommand,
}

/// The requests.
#[derive(clap::Subcommand)]
pub enum CtlCommand {
    /// Loop mode and statistics, TCP pose, joints, hand, task and step, objects, last stop.
    Status,
    /// Finish the current motion segment, then hold.
    Pause,
    /// Go on after a pause.
    Resume,
    /// Bring the arm to rest and stop the daemon (exit 0).
    Stop,
    /// After a safety stop or robot fault: clear it (the robot's error recovery) and go on,
    /// when its cause is gone.
    Recover,
    /// Change a live setting, e.g. `control.impedance.translational_stiffness 400`.
    Set {
        /// Dotted config key.
        key: String,
        /// New value (a number, true/false, or text).
        value: String,
    },
    /// Read a live setting.
    Get {
        /// Dotted config key.
        key: String,
    },
}

/// Sends the request and prints the answer.
pub fn run(args: &CtlArgs) -> Result<()> {
    if !(args.timeout.is_finite() && args.timeout > 0.0) {
        bail!(
            "--timeout is {}; must be a number of seconds > 0",
            args.timeout
        );
    }
    let configured = match (&args.socket, &args.config) {
        (Some(s), _) => Some(s.clone()),
        (None, Some(c)) => graspd::config::Config::load(c)?.service.control_socket,
        (None, None) => None,
    };
    let path = control_socket::client_path(configured.as_deref())?;
    let request = match &args.command {
        CtlCommand::Status => ControlRequest::Status,
        CtlCommand::Pause => ControlRequest::Pause,
        CtlCommand::Resume => ControlRequest::Resume,
        CtlCommand::Stop => ControlRequest::Stop,
        CtlCommand::Recover => ControlRequest::Recover,
        CtlCommand::Set { key, value } => ControlRequest::Set {
            key: key.clone(),
            // A number or boolean as such; anything else as text.
            value: serde_json::from_str(value)
                .unwrap_or_else(|_| serde_json::Value::String(value.clone())),
        },
        CtlCommand::Get { key } => ControlRequest::Get { key: key.clone() },
    };
    let answer = control_socket::request(&path, &request, Duration::from_secs_f64(args.timeout))?;
    println!("{answer}");
    if answer["ok"] != serde_json::Value::Bool(true) {
        bail!(
            "{}",
            answer["error"]
                .as_str()
                .unwrap_or("the daemon refused the request")
        );
    }
    Ok(())
}
