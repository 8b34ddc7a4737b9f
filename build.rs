//! Build script: MuJoCo for the simulator's contact physics (`src/sim/physics`).
//!
//! MuJoCo 3.17.0 comes from its PyPI wheel (the only registry that ships the library):
//! fetched once with `python3 -m pip download` into a cache shared by all profiles
//! (`<target dir>/mujoco-3.17.0/`), or taken from `GRASPD_MUJOCO_DIR` (a folder holding
//! `libmujoco.so.3.17.0` and `include/mujoco/*.h`, e.g. an unpacked wheel's `mujoco/`).
//! A small C shim (`src/sim/physics/shim.c`) is compiled against the wheel's headers; it
//! opens the library with `dlopen` at run time, so the graspd binary starts (and the
//! real-robot daemon runs) without libmujoco.
//!
//! Without network and without the cache the build does not fail (the real-robot daemon
//! needs no MuJoCo): it warns and compiles `shim_missing.c` instead, whose `gmj_open`
//! answers "not built", so the simulator's physics reports at run time exactly how to get
//! MuJoCo (`PhysicsError::NotBuilt`).

use std::path::{Path, PathBuf};
use std::process::Command;

const VERSION: &str = "3.17.0";

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=src/sim/physics/shim.c");
    println!("cargo:rerun-if-changed=src/sim/physics/shim_missing.c");
    println!("cargo:rerun-if-env-changed=GRASPD_MUJOCO_DIR");
    match mujoco_dir() {
        Ok(dir) => {
            let lib = dir.join(format!("libmujoco.so.{VERSION}"));
            println!("cargo:rerun-if-changed={}", lib.display());
            cc::Build::new()
                .file("src/sim/physics/shim.c")
                .include(dir.join("include"))
                .flag_if_supported("-std=c11")
                .warnings(true)
                .compile("graspd_mujoco_shim");
            println!("cargo:rustc-link-lib=dylib=dl");
            println!("cargo:rustc-env=GRASPD_MUJOCO_LIB_BUILT={}", lib.display());
        }
        Err(why) => {
            println!(
                "cargo:warning=MuJoCo {VERSION} is not available ({why}); graspd builds, but \
                 `graspd sim` and the physics tests will fail until it is: connect to PyPI and \
                 rebuild, or set GRASPD_MUJOCO_DIR to an unpacked mujoco=={VERSION} wheel's \
                 `mujoco/` folder"
            );
            cc::Build::new()
                .file("src/sim/physics/shim_missing.c")
                .compile("graspd_mujoco_shim");
        }
    }
}

/// The folder with the library and `include/`, fetched into the cache if needed.
fn mujoco_dir() -> Result<PathBuf, String> {
    if let Ok(dir) = std::env::var("GRASPD_MUJOCO_DIR") {
        let dir = PathBuf::from(dir);
        return check(&dir).map(|()| dir);
    }
    let out = PathBuf::from(std::env::var("OUT_DIR").map_err(|e| e.to_string())?);
    // OUT_DIR = <target>/<profile>/build/<pkg>-<hash>/out: the cache sits beside the
    // profiles so that debug, release and test builds share one download.
    let target = out
        .ancestors()
        .nth(4)
        .ok_or("OUT_DIR has an unexpected shape")?;
    let cache = target.join(format!("mujoco-{VERSION}"));
    let dir = cache.join("mujoco");
    if check(&dir).is_ok() {
        return Ok(dir);
    }
    fetch(&cache)?;
    check(&dir).map(|()| dir)
}

fn check(dir: &Path) -> Result<(), String> {
    let lib = dir.join(format!("libmujoco.so.{VERSION}"));
    let header = dir.join("include/mujoco/mujoco.h");
    if lib.is_file() && header.is_file() {
        Ok(())
    } else {
        Err(format!(
            "{} must hold libmujoco.so.{VERSION} and include/mujoco/mujoco.h",
            dir.display()
        ))
    }
}

/// Downloads the wheel with pip and unpacks the library and the headers into `cache`.
fn fetch(cache: &Path) -> Result<(), String> {
    let wheels = cache.join("wheel");
    std::fs::create_dir_all(&wheels).map_err(|e| format!("{}: {e}", wheels.display()))?;
    let status = Command::new("python3")
        .args([
            "-m",
            "pip",
            "download",
            "--quiet",
            "--disable-pip-version-check",
            "--retries",
            "1",
            "--timeout",
            "20",
            "--no-deps",
            "--only-binary=:all:",
            "--python-version",
            "3.11",
            "--platform",
            "manylinux_2_28_x86_64",
        ])
        .arg(format!("mujoco=={VERSION}"))
        .arg("-d")
        .arg(&wheels)
        .status()
        .map_err(|e| format!("cannot run python3 -m pip: {e}"))?;
    if !status.success() {
        return Err(format!("pip download mujoco=={VERSION} failed ({status})"));
    }
    // Unpack into a fresh folder, then rename, so a half-unpacked cache is never used.
    let staging = cache.join("staging");
    let _ = std::fs::remove_dir_all(&staging);
    let script = "import sys, zipfile, glob\n\
        whl = glob.glob(sys.argv[1] + '/mujoco-*.whl')[0]\n\
        z = zipfile.ZipFile(whl)\n\
        names = [n for n in z.namelist() if n.startswith('mujoco/include/mujoco/') or n.startswith('mujoco/libmujoco.so')]\n\
        z.extractall(sys.argv[2], members=names)\n";
    let status = Command::new("python3")
        .args(["-c", script])
        .arg(&wheels)
        .arg(&staging)
        .status()
        .map_err(|e| format!("cannot run python3: {e}"))?;
    if !status.success() {
        return Err(format!("unpacking the mujoco wheel failed ({status})"));
    }
    let dir = cache.join("mujoco");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::rename(staging.join("mujoco"), &dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let _ = std::fs::remove_dir_all(&staging);
    let _ = std::fs::remove_dir_all(&wheels);
    Ok(())
}
