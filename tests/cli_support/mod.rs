//! Running the `graspd` binary from integration tests, as a user runs it (test support,
//! not product code).

#![allow(dead_code)] // each test file uses a different subset

use std::path::Path;
use std::process::Command;

/// The embedded default config, as a file.
pub const SIM: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/config/sim.toml");

/// Runs `graspd ARGS…`: (exit status success, stdout, stderr).
pub fn graspd(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_graspd"))
        .args(args)
        .output()
        .expect("run graspd");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A (temporary) path as a command-line argument.
pub fn path_arg(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// A `graspd run` child process whose stderr is collected line by line.
pub struct Daemon {
    child: std::process::Child,
    lines: std::sync::Arc<std::sync::Mutex<Vec<String>>>,
    reader: Option<std::thread::JoinHandle<()>>,
    /// The folder of its config file (and control socket).
    pub dir: tempfile::TempDir,
}

/// `config/sim.toml` with dotted keys set (tables are created as needed), as TOML text.
pub fn sim_config_with(settings: &[(&str, toml::Value)]) -> String {
    let text = std::fs::read_to_string(SIM).expect("config/sim.toml");
    let mut root: toml::Table = toml::from_str(&text).expect("config/sim.toml parses");
    for (key, value) in settings {
        let mut parts: Vec<&str> = key.split('.').collect();
        let leaf = parts.pop().expect("a key");
        let mut table = &mut root;
        for part in parts {
            table = table
                .entry(part)
                .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                .as_table_mut()
                .expect("a table");
        }
        table.insert(leaf.to_string(), value.clone());
    }
    toml::to_string(&root).expect("serialize")
}

impl Daemon {
    /// Starts `graspd run --config <config_text as a file> EXTRA…` (RUST_LOG=info, no colour,
    /// `RUNTIME_DIRECTORY` = its own temp dir).
    pub fn start(config_text: &str, extra: &[&str]) -> Daemon {
        use std::io::BufRead;
        let dir = tempfile::tempdir().expect("temp dir");
        let config = dir.path().join("graspd.toml");
        std::fs::write(&config, config_text).expect("write config");
        let mut child = Command::new(env!("CARGO_BIN_EXE_graspd"))
            .arg("run")
            .arg("--config")
            .arg(&config)
            .args(extra)
            .env("RUST_LOG", "info")
            .env("NO_COLOR", "1")
            // Its own runtime directory: the robot lock and the default control socket of
            // one test's daemon never meet another's (tests run in parallel).
            .env("RUNTIME_DIRECTORY", dir.path())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("spawn graspd run");
        let stderr = child.stderr.take().expect("stderr");
        let lines = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let sink = std::sync::Arc::clone(&lines);
        let reader = std::thread::spawn(move || {
            for line in std::io::BufReader::new(stderr)
                .lines()
                .map_while(Result::ok)
            {
                sink.lock().expect("log").push(line);
            }
        });
        Daemon {
            child,
            lines,
            reader: Some(reader),
            dir,
        }
    }

    /// Everything it logged so far.
    pub fn log(&self) -> String {
        self.lines.lock().expect("log").join("\n")
    }

    /// Waits (polling) until its log contains `text`; panics with the log after `timeout`.
    pub fn wait_for_log(&mut self, text: &str, timeout: std::time::Duration) {
        let started = std::time::Instant::now();
        while !self.log().contains(text) {
            if let Ok(Some(status)) = self.child.try_wait() {
                panic!("graspd ended ({status}) before `{text}`:\n{}", self.log());
            }
            if started.elapsed() > timeout {
                let _ = self.child.kill();
                panic!("no `{text}` within {timeout:?}:\n{}", self.log());
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
    }

    /// Sends `signal` to it.
    pub fn signal(&self, signal: i32) {
        // SAFETY: sending a signal to our own child process.
        unsafe {
            libc::kill(self.child.id() as i32, signal);
        }
    }

    /// Waits for it to exit (killing it after `timeout`): its exit code and its whole log.
    pub fn wait(mut self, timeout: std::time::Duration) -> (Option<i32>, String) {
        let started = std::time::Instant::now();
        let status = loop {
            if let Some(status) = self.child.try_wait().expect("try_wait") {
                break status;
            }
            if started.elapsed() > timeout {
                let _ = self.child.kill();
                panic!("graspd did not exit within {timeout:?}:\n{}", self.log());
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        };
        if let Some(r) = self.reader.take() {
            let _ = r.join();
        }
        (status.code(), self.log())
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}
