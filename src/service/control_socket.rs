//! `graspd ctl`'s Unix-domain socket: one JSON object per line in each direction.
//!
//! Requests (`cmd` names the command):
//! `{"cmd":"status"}`, `{"cmd":"pause"}`, `{"cmd":"resume"}`, `{"cmd":"stop"}`,
//! `{"cmd":"recover"}`, `{"cmd":"set","key":"control.impedance.translational_stiffness","value":400}`,
//! `{"cmd":"get","key":"…"}`. Every answer has `"ok": true|false`; a refusal carries
//! `"error"` with the reason.
//!
//! The socket is `service.control_socket`, or by default `control.sock` in the first of
//! `$RUNTIME_DIRECTORY` (systemd's `RuntimeDirectory=graspd`), `/run/graspd`,
//! `$XDG_RUNTIME_DIR/graspd` and `<temp dir>/graspd-<uid>` that exists or can be created
//! and is writable. It is made mode 0660 (owner and group: put the lab's users in the
//! service's group). The server is a plain (non-real-time) thread accepting connections,
//! one short-lived thread per connection; it never touches the 1 kHz thread.

use std::io::{BufRead, BufReader, ErrorKind, Write};
use std::os::unix::fs::{DirBuilderExt, PermissionsExt};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

/// File name of the socket in its directory.
pub const SOCKET_NAME: &str = "control.sock";
/// A connection idle this long is closed.
const IDLE_TIMEOUT: Duration = Duration::from_secs(60);
/// How often the accept loop looks at its stop flag.
const ACCEPT_POLL: Duration = Duration::from_millis(50);

/// One request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "cmd", rename_all = "lowercase", deny_unknown_fields)]
pub enum ControlRequest {
    /// Loop, arm, hand, task, objects, last stop.
    Status,
    /// Hold after the current motion segment.
    Pause,
    /// Go on after a pause.
    Resume,
    /// Stop the daemon (arm brought to rest, exit 0).
    Stop,
    /// Leave the rest state of a fault when its cause is gone.
    Recover,
    /// Change a live setting.
    Set {
        /// Dotted config key.
        key: String,
        /// Its new value.
        value: Value,
    },
    /// Read a live setting.
    Get {
        /// Dotted config key.
        key: String,
    },
}

/// What can go wrong with the socket.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ControlSocketError {
    /// No directory for the socket could be used.
    #[error(
        "no writable directory for the control socket (tried {tried}); set service.control_socket"
    )]
    NoDirectory {
        /// The directories tried.
        tried: String,
    },
    /// Another process answers on the socket.
    #[error("another graspd answers on the control socket {0}")]
    InUse(PathBuf),
    /// Binding, connecting, reading or writing failed.
    #[error("control socket {path}: {source}")]
    Io {
        /// The socket.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The answer was not one JSON object.
    #[error("control socket {path}: bad answer {answer:?}")]
    BadAnswer {
        /// The socket.
        path: PathBuf,
        /// What came back.
        answer: String,
    },
    /// No socket was found where a daemon would put one.
    #[error(
        "no graspd control socket found (looked for {looked}); is `graspd run` running? \
         (--socket PATH names it)"
    )]
    NotFound {
        /// Where it looked.
        looked: String,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ControlSocketError + '_ {
    move |source| ControlSocketError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The directories the default socket may live in, in order.
pub fn default_directories() -> Vec<PathBuf> {
    let mut dirs = Vec::new();
    if let Some(d) = std::env::var_os("RUNTIME_DIRECTORY") {
        // systemd passes a colon-separated list when several are configured.
        if let Some(first) = d
            .to_string_lossy()
            .split(':')
            .next()
            .filter(|s| !s.is_empty())
        {
            dirs.push(PathBuf::from(first));
        }
    }
    dirs.push(PathBuf::from("/run/graspd"));
    if let Some(d) = std::env::var_os("XDG_RUNTIME_DIR") {
        dirs.push(PathBuf::from(d).join("graspd"));
    }
    // SAFETY: getuid has no preconditions and cannot fail.
    let uid = unsafe { libc::getuid() };
    dirs.push(std::env::temp_dir().join(format!("graspd-{uid}")));
    dirs
}

fn writable_dir(dir: &Path) -> bool {
    if !dir.is_dir()
        && std::fs::DirBuilder::new()
            .recursive(true)
            .mode(0o770)
            .create(dir)
            .is_err()
    {
        return false;
    }
    let probe = dir.join(format!(".graspd-probe-{}", std::process::id()));
    let ok = std::fs::File::create(&probe).is_ok();
    let _ = std::fs::remove_file(&probe);
    ok
}

/// Where the daemon puts its socket: `configured`, or `control.sock` in the first usable
/// default directory.
pub fn server_path(configured: Option<&Path>) -> Result<PathBuf, ControlSocketError> {
    if let Some(p) = configured {
        return Ok(p.to_path_buf());
    }
    let dirs = default_directories();
    dirs.iter()
        .find(|d| writable_dir(d))
        .map(|d| d.join(SOCKET_NAME))
        .ok_or_else(|| ControlSocketError::NoDirectory {
            tried: dirs
                .iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
        })
}

/// Where `graspd ctl` looks: `configured`, or the first default location with a socket.
pub fn client_path(configured: Option<&Path>) -> Result<PathBuf, ControlSocketError> {
    if let Some(p) = configured {
        return Ok(p.to_path_buf());
    }
    let candidates: Vec<PathBuf> = default_directories()
        .into_iter()
        .map(|d| d.join(SOCKET_NAME))
        .collect();
    candidates
        .iter()
        .find(|p| p.exists())
        .cloned()
        .ok_or_else(|| ControlSocketError::NotFound {
            looked: candidates
                .iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
        })
}

/// Answers one request (the daemon's side).
pub type ControlHandler = Arc<dyn Fn(ControlRequest) -> Value + Send + Sync>;

/// The running server; dropping it stops accepting and removes the socket file.
pub struct ControlServer {
    path: PathBuf,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl ControlServer {
    /// Binds `path` (mode 0660; a stale socket file nobody answers on is replaced) and
    /// serves `handler` on a thread.
    pub fn start(path: &Path, handler: ControlHandler) -> Result<Self, ControlSocketError> {
        if path.exists() {
            if UnixStream::connect(path).is_ok() {
                return Err(ControlSocketError::InUse(path.to_path_buf()));
            }
            std::fs::remove_file(path).map_err(io(path))?;
        }
        let listener = UnixListener::bind(path).map_err(io(path))?;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o660)).map_err(io(path))?;
        listener.set_nonblocking(true).map_err(io(path))?;
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name("graspd-ctl".into())
            .spawn(move || accept_loop(&listener, &handler, &flag))
            .map_err(io(path))?;
        Ok(ControlServer {
            path: path.to_path_buf(),
            stop,
            thread: Some(thread),
        })
    }

    /// The socket's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for ControlServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        let _ = std::fs::remove_file(&self.path);
    }
}

fn accept_loop(listener: &UnixListener, handler: &ControlHandler, stop: &AtomicBool) {
    while !stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                let h = Arc::clone(handler);
                let spawned = std::thread::Builder::new()
                    .name("graspd-ctl-conn".into())
                    .spawn(move || serve(stream, &h));
                if let Err(e) = spawned {
                    tracing::warn!("control socket: cannot start a connection thread: {e}");
                }
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => std::thread::sleep(ACCEPT_POLL),
            Err(e) => {
                tracing::warn!("control socket: accept failed: {e}");
                std::thread::sleep(ACCEPT_POLL);
            }
        }
    }
}

/// Answers the lines of one connection until it closes or idles.
fn serve(stream: UnixStream, handler: &ControlHandler) {
    if stream.set_nonblocking(false).is_err()
        || stream.set_read_timeout(Some(IDLE_TIMEOUT)).is_err()
    {
        return;
    }
    let Ok(mut out) = stream.try_clone() else {
        return;
    };
    for line in BufReader::new(stream).lines() {
        let Ok(line) = line else { return };
        if line.trim().is_empty() {
            continue;
        }
        let answer = match serde_json::from_str::<ControlRequest>(&line) {
            Ok(request) => handler(request),
            Err(e) => json!({"ok": false, "error": format!("bad request: {e}")}),
        };
        let mut text = answer.to_string();
        text.push('\n');
        if out.write_all(text.as_bytes()).is_err() {
            return;
        }
    }
}

/// Sends one request to the socket at `path` and returns the answer.
pub fn request(
    path: &Path,
    request: &ControlRequest,
    timeout: Duration,
) -> Result<Value, ControlSocketError> {
    let mut stream = UnixStream::connect(path).map_err(io(path))?;
    stream.set_read_timeout(Some(timeout)).map_err(io(path))?;
    let mut text = serde_json::to_string(request).map_err(|e| ControlSocketError::BadAnswer {
        path: path.to_path_buf(),
        answer: e.to_string(),
    })?;
    text.push('\n');
    stream.write_all(text.as_bytes()).map_err(io(path))?;
    let mut answer = String::new();
    BufReader::new(stream)
        .read_line(&mut answer)
        .map_err(io(path))?;
    serde_json::from_str::<Value>(&answer)
        .ok()
        .filter(Value::is_object)
        .ok_or_else(|| ControlSocketError::BadAnswer {
            path: path.to_path_buf(),
            answer,
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_are_one_json_object_a_line() {
        let set: ControlRequest = serde_json::from_str(
            r#"{"cmd":"set","key":"control.impedance.translational_stiffness","value":400}"#,
        )
        .expect("set");
        assert_eq!(
            set,
            ControlRequest::Set {
                key: "control.impedance.translational_stiffness".into(),
                value: json!(400)
            }
        );
        assert_eq!(
            serde_json::to_string(&ControlRequest::Status).expect("json"),
            r#"{"cmd":"status"}"#
        );
        assert!(serde_json::from_str::<ControlRequest>(r#"{"cmd":"dance"}"#).is_err());
    }

    #[test]
    fn serves_answers_and_refuses_a_second_server() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("ctl.sock");
        let handler: ControlHandler = Arc::new(|r| json!({"ok": true, "echo": format!("{r:?}")}));
        let server = ControlServer::start(&path, Arc::clone(&handler)).expect("binds");
        let mode = std::fs::metadata(&path)
            .expect("socket")
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o660);
        let answer =
            request(&path, &ControlRequest::Pause, Duration::from_secs(10)).expect("answer");
        assert_eq!(answer["echo"], "Pause");
        // A malformed line gets a refusal, not a dropped connection.
        let mut s = UnixStream::connect(&path).expect("connect");
        s.write_all(b"not json\n{\"cmd\":\"stop\"}\n")
            .expect("write");
        let mut lines = BufReader::new(s).lines();
        let first: Value =
            serde_json::from_str(&lines.next().expect("line").expect("read")).expect("json");
        assert_eq!(first["ok"], false);
        let second: Value =
            serde_json::from_str(&lines.next().expect("line").expect("read")).expect("json");
        assert_eq!(second["echo"], "Stop");
        assert!(matches!(
            ControlServer::start(&path, handler),
            Err(ControlSocketError::InUse(_))
        ));
        drop(server);
        assert!(!path.exists(), "the socket file is removed");
    }
}
