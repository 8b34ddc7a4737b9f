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
