//! `graspd run`'s side of the control socket: answers `graspd ctl` requests from the
//! pipeline's shared state, the planner thread's operator channel and the running
//! configuration (the live settings are checked by its own rules).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{Context, Result};
use graspd::config::Config;
use graspd::control::LoopSettings;
use graspd::pipeline::Pipeline;
use graspd::pipeline::operator::{Operator, OperatorCommand, OperatorReply};
use graspd::pipeline::status::Shared;
use graspd::pipeline::status_json::status_json;
use graspd::service::control_socket::{self, ControlRequest, ControlServer};
use serde_json::{Value, json};

/// How long a request waits for the planner thread (a recovery waits for the loop too).
const REQUEST_TIMEOUT: Duration = Duration::from_secs(20);

struct DaemonControl {
    operator: Operator,
    shared: Arc<Shared>,
    config: Mutex<Config>,
    stop: Arc<AtomicBool>,
}

fn refused(why: impl std::fmt::Display) -> Value {
    json!({"ok": false, "error": why.to_string()})
}

fn answer(reply: OperatorReply) -> Value {
    match reply {
        Ok(message) => json!({"ok": true, "message": message}),
        Err(why) => refused(why),
    }
}

/// A JSON value as the TOML value a config file would hold.
fn toml_value(v: &Value) -> Option<toml::Value> {
    match v {
        Value::Bool(b) => Some(toml::Value::Boolean(*b)),
        Value::Number(n) => n
            .as_i64()
            .map(toml::Value::Integer)
            .or_else(|| n.as_f64().map(toml::Value::Float)),
        Value::String(s) => Some(toml::Value::String(s.clone())),
        _ => None,
    }
}

impl DaemonControl {
    fn handle(&self, request: ControlRequest) -> Value {
        let operator = |c| answer(self.operator.request(c, REQUEST_TIMEOUT));
        match request {
            ControlRequest::Status => {
                let mut v = status_json(&self.shared.snapshot());
                v["ok"] = json!(true);
                v
            }
            ControlRequest::Pause => operator(OperatorCommand::Pause),
            ControlRequest::Resume => operator(OperatorCommand::Resume),
            ControlRequest::Recover => operator(OperatorCommand::Recover),
            ControlRequest::Stop => {
                self.stop.store(true, Ordering::Relaxed);
                json!({"ok": true, "message": "stopping: the arm is brought to rest, then graspd exits"})
            }
            ControlRequest::Set { key, value } => self.set(&key, &value),
            ControlRequest::Get { key } => {
                let config = self.config.lock().unwrap_or_else(|p| p.into_inner());
                match config.live_value(&key) {
                    Ok(v) => {
                        let mut out = json!({"ok": true, "key": key, "value": v});
                        if let Some(gain) = key.strip_prefix("control.impedance.") {
                            let loop_gains = status_json(&self.shared.snapshot());
                            out["in_use"] = loop_gains["loop"]["gains"][gain].clone();
                        }
                        out
                    }
                    Err(e) => refused(e),
                }
            }
        }
    }

    fn set(&self, key: &str, value: &Value) -> Value {
        let Some(v) = toml_value(value) else {
            return refused(format!(
                "{key}: the value must be a number, a boolean or a string"
            ));
        };
        let mut config = self.config.lock().unwrap_or_else(|p| p.into_inner());
        let changed = match config.with_live_value(key, v) {
            Ok(c) => c,
            Err(e) => return refused(e),
        };
        let settings = LoopSettings::from_config(&changed.control);
        match self
            .operator
            .request(OperatorCommand::Settings(settings), REQUEST_TIMEOUT)
        {
            Ok(message) => {
                let now = changed.live_value(key).ok();
                *config = changed;
                json!({"ok": true, "key": key, "value": now, "message": message})
            }
            Err(why) => refused(why),
        }
    }
}

/// Starts the control socket of a running pipeline; `stop` is set by `graspd ctl stop`.
pub(super) fn start(
    config: &Config,
    pipeline: &Pipeline,
    stop: Arc<AtomicBool>,
) -> Result<ControlServer> {
    let path = control_socket::server_path(config.service.control_socket.as_deref())?;
    let control = Arc::new(DaemonControl {
        operator: pipeline.operator(),
        shared: pipeline.shared(),
        config: Mutex::new(config.clone()),
        stop,
    });
    let server = ControlServer::start(&path, Arc::new(move |r| control.handle(r)))
        .context("starting the control socket (service.control_socket)")?;
    tracing::info!(
        socket = %server.path().display(),
        "control socket ready: graspd ctl --socket {} status|pause|resume|stop|recover|set|get",
        server.path().display()
    );
    Ok(server)
}
