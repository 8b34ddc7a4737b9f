//! Finding and loading the ONNX Runtime shared library at run time (`ort` with
//! `load-dynamic`), and the process's single ONNX Runtime environment.
//!
//! Search order: the configured `detector.yolo.runtime_library`, `ORT_DYLIB_PATH`, then
//! the `onnxruntime/capi/libonnxruntime.so.*` of an installed Python `onnxruntime`
//! (found through the site-packages folders Python reports). `ort` 2.0.0-rc.15 with
//! `api-31` needs ONNX Runtime ≥ 1.31.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Mutex, OnceLock};

/// The ONNX Runtime release this project is tested with.
pub const ORT_VERSION: &str = "1.31.1";

/// Why ONNX Runtime is not available.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RuntimeError {
    /// No library file was found.
    #[error(
        "ONNX Runtime library not found (looked at: {tried}). Install it with \
         `pip install onnxruntime=={ORT_VERSION}`, or point ORT_DYLIB_PATH or \
         detector.yolo.runtime_library at libonnxruntime.so.{ORT_VERSION}"
    )]
    NotFound {
        /// Where it looked.
        tried: String,
    },
    /// A library was found but could not be loaded (wrong file, too old a version).
    #[error(
        "cannot load ONNX Runtime from {path}: {why}. This build needs ONNX Runtime >= 1.31 \
         (`pip install onnxruntime=={ORT_VERSION}`)"
    )]
    Load {
        /// The file.
        path: String,
        /// What the loader said.
        why: String,
    },
    /// The environment could not be created.
    #[error("cannot create the ONNX Runtime environment: {0}")]
    Environment(String),
}

/// `libonnxruntime.so*` files in `dir/onnxruntime/capi/`, newest name first.
fn wheel_libraries(site: &Path) -> Vec<PathBuf> {
    let capi = site.join("onnxruntime").join("capi");
    let Ok(entries) = std::fs::read_dir(&capi) else {
        return Vec::new();
    };
    let mut libs: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("libonnxruntime.so"))
        })
        .collect();
    libs.sort();
    libs.reverse();
    libs
}

/// Folders where Python keeps packages, as reported by `python3` / `python`.
fn python_site_dirs() -> Vec<PathBuf> {
    let script = "import site, sys\n\
                  paths = list(sys.path)\n\
                  try:\n    paths += site.getsitepackages()\nexcept Exception:\n    pass\n\
                  try:\n    paths.append(site.getusersitepackages())\nexcept Exception:\n    pass\n\
                  print('\\n'.join(p for p in paths if p))";
    for python in ["python3", "python"] {
        if let Ok(out) = Command::new(python).args(["-c", script]).output()
            && out.status.success()
        {
            return String::from_utf8_lossy(&out.stdout)
                .lines()
                .map(PathBuf::from)
                .collect();
        }
    }
    Vec::new()
}

/// The library to load: `configured`, else `ORT_DYLIB_PATH`, else a Python wheel's.
pub fn find_library(configured: Option<&Path>) -> Result<PathBuf, RuntimeError> {
    let mut tried = Vec::new();
    if let Some(p) = configured {
        if p.is_file() {
            return Ok(p.to_path_buf());
        }
        tried.push(format!(
            "detector.yolo.runtime_library = {} (missing)",
            p.display()
        ));
    }
    match std::env::var_os("ORT_DYLIB_PATH") {
        Some(v) if !v.is_empty() => {
            let p = PathBuf::from(v);
            if p.is_file() {
                return Ok(p);
            }
            tried.push(format!("ORT_DYLIB_PATH = {} (missing)", p.display()));
        }
        _ => tried.push("ORT_DYLIB_PATH (unset)".into()),
    }
    let sites = python_site_dirs();
    for site in &sites {
        if let Some(lib) = wheel_libraries(site).into_iter().next() {
            return Ok(lib);
        }
    }
    tried.push(if sites.is_empty() {
        "Python onnxruntime (no python3 found)".into()
    } else {
        format!("onnxruntime/capi in {} Python package folders", sites.len())
    });
    Err(RuntimeError::NotFound {
        tried: tried.join("; "),
    })
}

static ENVIRONMENT: OnceLock<ort::environment::Environment> = OnceLock::new();
static INIT: Mutex<()> = Mutex::new(());

/// The process's ONNX Runtime environment, loading the library on first use.
///
/// `ort` allows one environment per process and one library; later calls return the
/// first environment whatever `configured` says.
pub fn environment(
    configured: Option<&Path>,
) -> Result<ort::environment::Environment, RuntimeError> {
    if let Some(env) = ENVIRONMENT.get() {
        return Ok(env.clone());
    }
    let _guard = INIT
        .lock()
        .map_err(|_| RuntimeError::Environment("a previous attempt panicked".into()))?;
    if let Some(env) = ENVIRONMENT.get() {
        return Ok(env.clone());
    }
    let path = find_library(configured)?;
    let builder = ort::init_from(&path).map_err(|e| RuntimeError::Load {
        path: path.display().to_string(),
        why: e.to_string(),
    })?;
    let env = builder
        .with_name("graspd")
        .with_telemetry(false)
        .build()
        .map_err(|e| RuntimeError::Environment(e.to_string()))?;
    let _ = ENVIRONMENT.set(env.clone());
    Ok(env)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_configured_library_is_reported_with_the_install_command() {
        let dir = tempfile::tempdir().expect("tempdir");
        let missing = dir.path().join("libonnxruntime.so.1.31.1");
        match find_library(Some(&missing)) {
            // An installed Python onnxruntime or ORT_DYLIB_PATH may still provide one.
            Ok(p) => assert!(p.is_file()),
            Err(e) => {
                let msg = e.to_string();
                assert!(msg.contains("pip install onnxruntime==1.31.1"), "{msg}");
                assert!(msg.contains("missing"), "{msg}");
            }
        }
    }

    #[test]
    fn wheel_layout_is_found() {
        let dir = tempfile::tempdir().expect("tempdir");
        let capi = dir.path().join("onnxruntime").join("capi");
        std::fs::create_dir_all(&capi).expect("mkdir");
        std::fs::write(capi.join("libonnxruntime.so.1.31.1"), b"").expect("write");
        std::fs::write(capi.join("onnxruntime_pybind11_state.so"), b"").expect("write");
        let libs = wheel_libraries(dir.path());
        assert_eq!(libs, vec![capi.join("libonnxruntime.so.1.31.1")]);
        assert!(wheel_libraries(&dir.path().join("nothing")).is_empty());
    }
}
