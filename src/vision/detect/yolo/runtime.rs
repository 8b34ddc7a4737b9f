//! Finding and loading the ONNX Runtime shared library at run time (`ort` with
//! `load-dynamic`), and the process's single ONNX Runtime environment.
//!
//! Search order: the configured `detector.yolo.runtime_library`, `ORT_DYLIB_PATH`, then
//! the `onnxruntime/capi/libonnxruntime.so.*` of an installed Python `onnxruntime`
//! (found through the site-packages folders Python reports). `ort` 2.0.0-rc.15 with
//! `api-31` needs ONNX Runtime ≥ 1.31. The execution provider of
//! `detector.yolo.execution_provider` must be in the loaded library
//! ([`execution_providers`]); the PyPI `onnxruntime` wheel has the CPU only.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Mutex, OnceLock};

use ort::ep::{self, ExecutionProvider as _};

use crate::vision::config::ExecutionProvider;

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

/// Why the configured execution provider cannot run the session (never a fall-back to
/// the CPU, nor to another detector).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ProviderError {
    /// `detector.yolo.execution_provider` names a provider the loaded library was not
    /// built with.
    #[error(
        "detector.yolo.execution_provider = \"{provider}\": the ONNX Runtime library loaded \
         from {path} has no {ep_name} (of cpu, cuda, tensorrt, openvino it has: {available}). \
         {install}, or set execution_provider = \"cpu\""
    )]
    Missing {
        /// The configured value (`cuda`, …).
        provider: &'static str,
        /// ONNX Runtime's name of the provider (`CUDAExecutionProvider`, …).
        ep_name: &'static str,
        /// The library that was loaded.
        path: String,
        /// The configured values the library does provide.
        available: String,
        /// What to install instead.
        install: String,
    },
    /// The library has the provider but it failed to start (its own libraries, such as
    /// CUDA or cuDNN, missing, or no device).
    #[error(
        "detector.yolo.execution_provider = \"{provider}\": {ep_name} of the ONNX Runtime \
         library {path} failed to start: {why}. {install}, or set execution_provider = \"cpu\""
    )]
    Failed {
        /// The configured value.
        provider: &'static str,
        /// ONNX Runtime's name of the provider that failed.
        ep_name: &'static str,
        /// The library that was loaded.
        path: String,
        /// What ONNX Runtime said.
        why: String,
        /// What to install.
        install: String,
    },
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
static LIBRARY: OnceLock<PathBuf> = OnceLock::new();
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
    let _ = LIBRARY.set(path);
    let _ = ENVIRONMENT.set(env.clone());
    Ok(env)
}

/// The ONNX Runtime library this process loaded, once [`environment`] succeeded.
pub fn loaded_library() -> Option<&'static Path> {
    LIBRARY.get().map(PathBuf::as_path)
}

fn library_name() -> String {
    loaded_library().map_or_else(|| "(not loaded)".into(), |p| p.display().to_string())
}

/// ONNX Runtime's name of `provider`'s execution provider.
pub fn ep_name(provider: ExecutionProvider) -> &'static str {
    match provider {
        ExecutionProvider::Cpu => ep::CPU::NAME,
        ExecutionProvider::Cuda => ep::CUDA::NAME,
        ExecutionProvider::Tensorrt => ep::TensorRT::NAME,
        ExecutionProvider::Openvino => ep::OpenVINO::NAME,
    }
}

/// What to install for `provider`.
fn install_hint(provider: ExecutionProvider) -> String {
    let exact = format!("=={ORT_VERSION}");
    let (build, package, version, extra) = match provider {
        ExecutionProvider::Cpu => ("CPU", "onnxruntime", exact.as_str(), ""),
        ExecutionProvider::Cuda => (
            "GPU",
            "onnxruntime-gpu",
            exact.as_str(),
            ", and the CUDA and cuDNN its release notes name",
        ),
        ExecutionProvider::Tensorrt => (
            "GPU",
            "onnxruntime-gpu",
            exact.as_str(),
            ", and the CUDA, cuDNN and TensorRT its release notes name",
        ),
        // Intel's OpenVINO builds do not follow every ONNX Runtime patch release.
        ExecutionProvider::Openvino => ("OpenVINO", "onnxruntime-openvino", ">=1.31", ""),
    };
    format!(
        "Install ONNX Runtime's {build} build (`pip uninstall onnxruntime; pip install \
         '{package}{version}'`{extra}) or point detector.yolo.runtime_library (or \
         ORT_DYLIB_PATH) at its libonnxruntime.so"
    )
}

/// Whether the loaded library was built with `provider` (load it first with
/// [`environment`]); `false` when it cannot tell.
pub fn provider_available(provider: ExecutionProvider) -> bool {
    let available = match provider {
        ExecutionProvider::Cpu => ep::CPU::is_available(),
        ExecutionProvider::Cuda => ep::CUDA::is_available(),
        ExecutionProvider::Tensorrt => ep::TensorRT::is_available(),
        ExecutionProvider::Openvino => ep::OpenVINO::is_available(),
    };
    available.unwrap_or(false)
}

/// The execution providers to register for `provider`, after checking that the loaded
/// library has them: none for `cpu` (ONNX Runtime's default); TensorRT is followed by
/// CUDA for the nodes TensorRT does not take. Each fails session creation when it cannot
/// be registered, so a session never falls back to the CPU silently.
pub fn execution_providers(
    provider: ExecutionProvider,
) -> Result<Vec<ep::ExecutionProviderDispatch>, ProviderError> {
    let needed: &[ExecutionProvider] = match provider {
        ExecutionProvider::Cpu => return Ok(Vec::new()),
        ExecutionProvider::Tensorrt => &[ExecutionProvider::Tensorrt, ExecutionProvider::Cuda],
        ExecutionProvider::Cuda | ExecutionProvider::Openvino => std::slice::from_ref(&provider),
    };
    if let Some(&missing) = needed.iter().find(|&&p| !provider_available(p)) {
        let available: Vec<&str> = ExecutionProvider::ALL
            .into_iter()
            .filter(|&p| provider_available(p))
            .map(ExecutionProvider::as_str)
            .collect();
        return Err(ProviderError::Missing {
            provider: provider.as_str(),
            ep_name: ep_name(missing),
            path: library_name(),
            available: if available.is_empty() {
                "none".into()
            } else {
                available.join(", ")
            },
            install: install_hint(provider),
        });
    }
    Ok(needed
        .iter()
        .map(|p| {
            match p {
                ExecutionProvider::Cuda => ep::CUDA::default().build(),
                ExecutionProvider::Tensorrt => ep::TensorRT::default().build(),
                ExecutionProvider::Openvino => ep::OpenVINO::default().build(),
                ExecutionProvider::Cpu => ep::CPU::default().build(),
            }
            .error_on_failure()
        })
        .collect())
}

/// The error for a provider that is in the library but failed to register (for
/// `tensorrt`, ONNX Runtime's message says whether TensorRT or CUDA failed).
pub fn provider_failed(provider: ExecutionProvider, why: String) -> ProviderError {
    ProviderError::Failed {
        provider: provider.as_str(),
        ep_name: ep_name(provider),
        path: library_name(),
        why,
        install: install_hint(provider),
    }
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
    fn a_missing_provider_names_key_library_and_what_to_install() {
        for (provider, ep, install) in [
            (
                ExecutionProvider::Cuda,
                "CUDAExecutionProvider",
                "'onnxruntime-gpu==1.31.1'",
            ),
            (
                ExecutionProvider::Tensorrt,
                "TensorrtExecutionProvider",
                "'onnxruntime-gpu==1.31.1'",
            ),
            (
                ExecutionProvider::Openvino,
                "OpenVINOExecutionProvider",
                "'onnxruntime-openvino>=1.31'",
            ),
        ] {
            let e = ProviderError::Missing {
                provider: provider.as_str(),
                ep_name: ep_name(provider),
                path: "/x/libonnxruntime.so.1.31.1".into(),
                available: "cpu".into(),
                install: install_hint(provider),
            };
            let msg = e.to_string();
            let key = format!(
                "detector.yolo.execution_provider = \"{}\"",
                provider.as_str()
            );
            for part in [
                key.as_str(),
                ep,
                "/x/libonnxruntime.so.1.31.1",
                install,
                "it has: cpu",
            ] {
                assert!(msg.contains(part), "{part} not in: {msg}");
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
