//! systemd integration and process plumbing of the daemon: logging through
//! `tracing` (journald when its socket exists, else stderr), `sd_notify` READY /
//! WATCHDOG / STOPPING, and SIGTERM/SIGINT turned into a flag the loops watch.
//! [`hangup`]: SIGHUP logged and ignored; [`instance_lock`]: one graspd per robot;
//! [`exit_code`]: what `graspd run`'s exit status means; [`stop_signal`]: which signal
//! stopped it; [`control_socket`]: `graspd ctl`'s Unix-domain socket; [`preflight`]: the
//! host checks of `graspd doctor`.

pub mod control_socket;
pub mod exit_code;
pub mod hangup;
pub mod instance_lock;
pub mod preflight;
pub mod stop_signal;

pub mod config;

pub use config::ServiceConfig;

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use tracing_subscriber::EnvFilter;
use tracing_subscriber::prelude::*;

/// Installs the global `tracing` subscriber. `RUST_LOG` overrides `level`.
/// Uses journald when running under systemd with a journal socket, else stderr.
/// Calling it twice is harmless (the second call does nothing).
pub fn init_logging(level: &str) {
    let filter = EnvFilter::try_from_default_env()
        .or_else(|_| EnvFilter::try_new(level))
        .unwrap_or_else(|_| EnvFilter::new("info"));
    let under_systemd =
        std::env::var_os("JOURNAL_STREAM").is_some() || std::env::var_os("INVOCATION_ID").is_some();
    let journald = if under_systemd {
        tracing_journald::layer().ok()
    } else {
        None
    };
    let result = match journald {
        Some(layer) => tracing_subscriber::registry()
            .with(filter)
            .with(layer)
            .try_init(),
        None => tracing_subscriber::registry()
            .with(filter)
            .with(
                tracing_subscriber::fmt::layer()
                    .with_writer(std::io::stderr)
                    // Colour codes only on a terminal.
                    .with_ansi(
                        std::io::IsTerminal::is_terminal(&std::io::stderr())
                            && std::env::var_os("NO_COLOR").is_none(),
                    ),
            )
            .try_init(),
    };
    let _ = result; // already initialised (tests, or a second call)
}

/// A flag set by SIGTERM or SIGINT.
pub fn stop_flag() -> std::io::Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(libc::SIGTERM, Arc::clone(&flag))?;
    signal_hook::flag::register(libc::SIGINT, Arc::clone(&flag))?;
    Ok(flag)
}

/// Tells systemd the service is ready (no-op outside systemd).
pub fn notify_ready(status: &str) {
    if let Err(e) = sd_notify::notify(&[
        sd_notify::NotifyState::Ready,
        sd_notify::NotifyState::Status(status),
    ]) {
        tracing::warn!("sd_notify READY failed: {e}");
    }
}

/// Tells systemd the service is stopping.
pub fn notify_stopping() {
    let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
}

/// Pets the systemd watchdog.
pub fn notify_watchdog() {
    let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
}

/// Sends a free-text status line to systemd.
pub fn notify_status(status: &str) {
    let _ = sd_notify::notify(&[sd_notify::NotifyState::Status(status)]);
}

/// How often to pet the watchdog: half of `WatchdogSec`, if enabled.
pub fn watchdog_period() -> Option<Duration> {
    sd_notify::watchdog_enabled().map(|d| d / 2)
}
