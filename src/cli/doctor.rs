//! `graspd doctor [--config FILE] [--ping-count N]`: the pre-flight check a lab runs before
//! the first motion. One line per check, `PASS`, `WARN` or `FAIL`, with the fix under each
//! problem; the exit status is non-zero when any check fails.
//!
//! Checked, in this order: the host ([`graspd::service::preflight`]: PREEMPT_RT kernel,
//! CPU governor, isolated cores vs the configured placement, rtprio/memlock limits); with
//! `robot.backend = "franka"` the network to the robot (Franka's ping test, the FCI port),
//! the robot's system version against franka-rs, a robot state over UDP and the model
//! check; every camera (opens, format, controls, controls still set after the stream
//! started, exposure vs mains flicker); the hand (answers, limits); the detector (ONNX
//! Runtime loads the model). Nothing moves: the robot is only connected to and read, the
//! hand only initialised. Checks that need a device driver say "built without feature
//! hardware" in a build without it (a failure when the config uses that device).

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use anyhow::{Result, bail};
use graspd::config::{Config, RobotBackend};
use graspd::gripper::GripperBackend;
use graspd::service::preflight::{self, Check, HostFacts, Verdict};
use graspd::vision::config::CaptureBackend;

use super::common::load_config;

/// Arguments of `graspd doctor`.
#[derive(clap::Args)]
pub struct DoctorArgs {
    /// Config file to check against (default: the embedded config/sim.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Packets of Franka's ping test (`ping -i 0.001 -D -c N -s 1200`); 0 skips it.
    #[arg(long, default_value_t = 10_000)]
    pub ping_count: u32,
}

/// Runs every check, prints the report, fails when any check failed.
pub fn run(args: &DoctorArgs) -> Result<()> {
    let config = load_config(args.config.as_deref())?;
    let mut checks = preflight::host_checks(
        &HostFacts::read(config.control.realtime.core),
        &config.host_needs(),
    );
    if config.robot.backend == RobotBackend::Franka {
        checks.extend(robot_checks(&config, args.ping_count));
    }
    checks.extend(camera_checks(&config));
    checks.push(hand_check(&config));
    checks.push(detector_check(&config));
    for c in &checks {
        println!("{c}");
    }
    let failed: Vec<&str> = checks
        .iter()
        .filter(|c| c.verdict == Verdict::Fail)
        .map(|c| c.name.as_str())
        .collect();
    let warned = checks.iter().filter(|c| c.verdict == Verdict::Warn).count();
    println!(
        "{} checks: {} passed, {warned} warnings, {} failed",
        checks.len(),
        checks.len() - warned - failed.len(),
        failed.len()
    );
    if !failed.is_empty() {
        bail!(
            "{} pre-flight checks failed ({}); fix them before the first motion",
            failed.len(),
            failed.join(", ")
        );
    }
    Ok(())
}

/// The robot's host part of `robot.franka.address` (without a `:port`).
fn robot_host(address: &str) -> &str {
    match address.rsplit_once(':') {
        Some((host, port)) if port.parse::<u16>().is_ok() => host,
        _ => address,
    }
}

/// Franka's ping test, run with the system's `ping`.
fn ping_check(address: &str, count: u32) -> Check {
    let host = robot_host(address);
    let out = std::process::Command::new("ping")
        .args(["-i", "0.001", "-D", "-q", "-s", "1200", "-c"])
        .arg(count.to_string())
        .arg(host)
        .output();
    match out {
        Err(e) => Check::problem(
            "network_ping",
            Verdict::Warn,
            format!("cannot run Franka's ping test: `ping`: {e}"),
            format!("install iputils-ping and run `sudo ping -i 0.001 -D -c 10000 -s 1200 {host}`"),
        ),
        Ok(o) => {
            let text = String::from_utf8_lossy(&o.stdout);
            match preflight::parse_ping_summary(&text) {
                Some(s) => preflight::ping_check(host, &s),
                None => Check::problem(
                    "network_ping",
                    Verdict::Warn,
                    format!(
                        "ping gave no summary: {}",
                        String::from_utf8_lossy(&o.stderr).trim()
                    ),
                    format!(
                        "a 1 ms interval needs root: run `sudo ping -i 0.001 -D -c 10000 -s \
                         1200 {host}` (docs/lab-setup.md, \"Network test\")"
                    ),
                ),
            }
        }
    }
}

/// The FCI command port accepts a TCP connection.
fn fci_port_check(address: &str) -> Check {
    use std::net::ToSocketAddrs;
    let with_port = if robot_host(address) == address {
        format!("{address}:1337")
    } else {
        address.to_string()
    };
    let addr = match with_port.to_socket_addrs().map(|mut a| a.next()) {
        Ok(Some(a)) => a,
        Ok(None) | Err(_) => {
            return Check::problem(
                "fci_port",
                Verdict::Fail,
                format!("{with_port} does not resolve"),
                "set robot.franka.address to the control box's IP address",
            );
        }
    };
    match std::net::TcpStream::connect_timeout(&addr, std::time::Duration::from_secs(1)) {
        Ok(_) => Check::pass("fci_port", format!("{with_port} accepts a connection")),
        Err(e) => Check::problem(
            "fci_port",
            Verdict::Fail,
            format!("{with_port}: {e}"),
            "connect the PC to the control box's LAN port (not the arm's), give its NIC a \
             static address in the robot's subnet, unlock the joints and activate FCI in Desk \
             (Settings → FCI; the FCI feature must be installed)",
        ),
    }
}

#[cfg(feature = "hardware")]
fn robot_checks(config: &Config, ping_count: u32) -> Vec<Check> {
    use graspd::robot::RobotDriver as _;
    use graspd::robot::franka::{FrankaConnectError, FrankaDriver};
    let f = &config.robot.franka;
    let mut checks = Vec::new();
    if ping_count > 0 {
        checks.push(ping_check(&f.address, ping_count));
    }
    let port = fci_port_check(&f.address);
    let reachable = port.verdict == Verdict::Pass;
    checks.push(port);
    if !reachable {
        return checks;
    }
    let model = match super::common::load_model(config) {
        Ok(m) => m,
        Err(e) => {
            checks.push(Check::problem(
                "model_check",
                Verdict::Fail,
                format!("{e:#}"),
                "fix robot.urdf",
            ));
            return checks;
        }
    };
    // The doctor only reads the robot, so the kernel check is the preempt_rt line's job.
    let read_only = graspd::robot::FrankaConfig {
        realtime: graspd::robot::FrankaRealtime::Ignore,
        model_check: true,
        ..f.clone()
    };
    let mut driver = match FrankaDriver::connect_for(
        &read_only,
        &model,
        config.robot.frame,
        graspd::robot::RobotUse::Task,
    ) {
        Ok(d) => d,
        Err(e @ FrankaConnectError::IncompatibleVersion { .. }) => {
            checks.push(Check::problem(
                "robot_version",
                Verdict::Fail,
                e.to_string(),
                "match robot.franka.version and the robot's system image (see the advice)",
            ));
            return checks;
        }
        Err(e) => {
            checks.push(Check::problem(
                "robot_version",
                Verdict::Fail,
                e.to_string(),
                "see the message; clear errors in Desk and unlock the joints",
            ));
            return checks;
        }
    };
    checks.push(Check::pass(
        "robot_version",
        format!(
            "{}: {}",
            driver.name(),
            graspd::robot::franka::version_advice(match driver.fci_version() {
                franka::FciVersion::V5 => 5,
                franka::FciVersion::V10 => 10,
            })
            .split(';')
            .next()
            .unwrap_or_default()
        ),
    ));
    checks.push(match driver.read_state() {
        Ok(s) => Check::pass(
            "robot_state",
            format!(
                "a state arrived over UDP (the firewall lets FCI's UDP through); q = {:.3?}",
                s.q.as_slice()
            ),
        ),
        Err(e) => Check::problem(
            "robot_state",
            Verdict::Fail,
            e.to_string(),
            "allow UDP from the robot through the firewall (e.g. `ufw allow from ROBOT_IP`)",
        ),
    });
    let disagreements = driver.model_disagreements();
    if disagreements.is_empty() {
        checks.push(Check::pass(
            "model_check",
            "mass matrix, Coriolis at the test velocity, gravity, Jacobian and end-effector \
             frame agree with the robot's model within the tolerances",
        ));
    }
    for d in disagreements {
        checks.push(Check::problem(
            "model_check",
            Verdict::Fail,
            d.to_string(),
            "check robot.urdf (its TCP and the tool's mass) against the end effector \
             configured in Desk (mass, centre of mass, F_T_EE)",
        ));
    }
    checks
}

#[cfg(not(feature = "hardware"))]
fn robot_checks(config: &Config, ping_count: u32) -> Vec<Check> {
    let f = &config.robot.franka;
    let mut checks = Vec::new();
    if ping_count > 0 {
        checks.push(ping_check(&f.address, ping_count));
    }
    checks.push(fci_port_check(&f.address));
    checks.push(without_hardware("robot_version", "the Franka driver"));
    checks
}

/// A check that needs a device driver this build does not have.
#[cfg(not(feature = "hardware"))]
fn without_hardware(name: &str, what: &str) -> Check {
    Check::problem(
        name,
        Verdict::Fail,
        format!("built without feature hardware: {what} is not in this binary"),
        "build with `cargo build --release --features hardware`",
    )
}

/// Whether a manual exposure avoids the flicker of the configured mains frequency.
fn flicker_check(name: &str, entry: &graspd::vision::v4l2::V4l2CameraConfig) -> Option<Check> {
    use graspd::vision::v4l2::settings::exposure_avoids_flicker;
    let exposure = entry.exposure_absolute?;
    let Some(mains) = entry.power_line_frequency else {
        return Some(Check::problem(
            format!("camera {name} flicker"),
            Verdict::Warn,
            format!(
                "exposure_absolute = {exposure} ({:.1} ms) without power_line_frequency",
                exposure as f64 / 10.0
            ),
            "set power_line_frequency (\"50hz\" or \"60hz\") and an exposure of whole \
             flicker periods (10 ms = 100 under 50 Hz, 8.33 ms = 83 under 60 Hz)",
        ));
    };
    Some(match exposure_avoids_flicker(exposure, mains) {
        Some(false) => Check::problem(
            format!("camera {name} flicker"),
            Verdict::Warn,
            format!(
                "exposure {:.1} ms is not a whole number of flicker periods under {mains:?} \
                 light: the brightness beats from frame to frame",
                exposure as f64 / 10.0
            ),
            "use a multiple of 10 ms (exposure_absolute = 100, 200, 300) under 50 Hz mains, \
             of 8.33 ms (83, 167, 250) under 60 Hz",
        ),
        _ => Check::pass(
            format!("camera {name} flicker"),
            format!(
                "exposure {:.1} ms fits {mains:?} light",
                exposure as f64 / 10.0
            ),
        ),
    })
}

fn camera_checks(config: &Config) -> Vec<Check> {
    let mut checks = Vec::new();
    for (i, cam) in config.cameras.iter().enumerate() {
        let name = format!("camera {}", cam.name);
        if config.capture.backend == CaptureBackend::V4l2 {
            let Some(entry) = config.capture.v4l2_camera(i) else {
                checks.push(Check::problem(
                    name,
                    Verdict::Fail,
                    "no [[capture.v4l2]] entry",
                    "add one [[capture.v4l2]] per [[cameras]] entry",
                ));
                continue;
            };
            checks.extend(v4l2_camera_checks(config, i, &entry));
            checks.extend(flicker_check(&cam.name, &entry));
            continue;
        }
        let world = Arc::new(Mutex::new(graspd::sim::world::World::demo()));
        let opened = graspd::assembly::cameras::open_named_camera(
            &config.cameras,
            &config.capture,
            &cam.name,
            world,
            config.sim.seed,
        );
        checks.push(match opened.and_then(|mut c| c.grab()) {
            Ok(frame) => Check::pass(
                name,
                format!(
                    "{:?} backend: a {}×{} frame",
                    config.capture.backend, frame.width, frame.height
                ),
            ),
            Err(e) => Check::problem(
                name,
                Verdict::Fail,
                e.to_string(),
                "see the message ([capture] and [[cameras]])",
            ),
        });
    }
    checks
}

#[cfg(feature = "hardware")]
fn v4l2_camera_checks(
    config: &Config,
    i: usize,
    entry: &graspd::vision::v4l2::V4l2CameraConfig,
) -> Vec<Check> {
    use graspd::vision::capture::OpenCamera as _;
    let cam = &config.cameras[i];
    let name = format!("camera {}", cam.name);
    let mut opener = graspd::vision::v4l2::V4l2Opener::new(
        &cam.name,
        entry.clone(),
        cam.width,
        cam.height,
        config.capture.fps,
    );
    let camera = match opener.open() {
        Ok(c) => c,
        Err(e) => {
            return vec![Check::problem(
                name,
                Verdict::Fail,
                e.to_string(),
                "see the message; `v4l2-ctl --list-devices` and `v4l2-ctl -d DEVICE \
                 --list-ctrls-menus` show what the camera has",
            )];
        }
    };
    let f = camera.format();
    let mut checks = vec![Check::pass(
        name.clone(),
        format!(
            "{} streams {:?} {}×{}",
            entry.device.display(),
            f.format,
            f.width,
            f.height
        ),
    )];
    for o in camera.control_outcomes().iter().filter(|o| o.is_warning()) {
        checks.push(Check::problem(
            format!("{name} controls"),
            Verdict::Warn,
            o.to_string(),
            "adjust [[capture.v4l2]] to what the camera offers (v4l2-ctl --list-ctrls-menus)",
        ));
    }
    let reapplied = camera.reapplied_controls();
    checks.push(if reapplied.is_empty() {
        Check::pass(
            format!("{name} controls after stream start"),
            "every control kept its value when the stream started",
        )
    } else {
        let lost: Vec<String> = reapplied.iter().map(ToString::to_string).collect();
        Check::problem(
            format!("{name} controls after stream start"),
            Verdict::Warn,
            lost.join("; "),
            "this firmware forgets controls at stream start; graspd sets them again after \
             the first frame, keep an eye on the image after reconnections",
        )
    });
    checks
}

#[cfg(not(feature = "hardware"))]
fn v4l2_camera_checks(
    config: &Config,
    i: usize,
    _entry: &graspd::vision::v4l2::V4l2CameraConfig,
) -> Vec<Check> {
    vec![without_hardware(
        &format!("camera {}", config.cameras[i].name),
        "the V4L2 backend",
    )]
}

#[cfg(feature = "hardware")]
fn hand_check(config: &Config) -> Check {
    use graspd::gripper::Gripper as _;
    match config.gripper.backend {
        GripperBackend::Sim => Check::pass("hand", "the sim hand (nothing to check)"),
        GripperBackend::QbSoftHand => {
            match graspd::gripper::qb_softhand::QbSoftHand::open_port(&config.gripper) {
                Ok(mut hand) => {
                    let l = hand.limits();
                    let rest = hand
                        .currents()
                        .map(|c| format!("{} mA", c[0]))
                        .unwrap_or_else(|e| format!("unreadable ({e})"));
                    Check::pass(
                        "hand",
                        format!(
                            "{} answers; position limits {}..{} ticks, current limit {} mA, \
                             current at rest {rest} (holding_current_ma = {} must lie between \
                             the current of a free close and the limit)",
                            hand.name(),
                            l.position.0,
                            l.position.1,
                            l.current_ma,
                            config.gripper.qb_softhand.holding_current_ma
                        ),
                    )
                }
                Err(e) => Check::problem(
                    "hand",
                    Verdict::Fail,
                    e.to_string(),
                    "see the message ([gripper.qb_softhand]; qbadmin shows the hand's id, \
                     baud rate and limits)",
                ),
            }
        }
        GripperBackend::Franka => match graspd::gripper::franka_hand::FrankaHand::connect(
            &config.gripper,
            &config.robot.franka.address,
        ) {
            Ok(mut hand) => match hand.state() {
                Ok(s) => Check::pass(
                    "hand",
                    format!("{} answers; opening {:.2}", hand.name(), s.opening),
                ),
                Err(e) => Check::problem(
                    "hand",
                    Verdict::Fail,
                    e.to_string(),
                    "home the hand in Desk",
                ),
            },
            Err(e) => Check::problem(
                "hand",
                Verdict::Fail,
                e.to_string(),
                "see the message ([gripper.franka])",
            ),
        },
    }
}

#[cfg(not(feature = "hardware"))]
fn hand_check(config: &Config) -> Check {
    match config.gripper.backend {
        GripperBackend::Sim => Check::pass("hand", "the sim hand (nothing to check)"),
        GripperBackend::QbSoftHand => without_hardware("hand", "the qb SoftHand driver"),
        GripperBackend::Franka => without_hardware("hand", "the Franka Hand driver"),
    }
}

fn detector_check(config: &Config) -> Check {
    match graspd::vision::detect::from_config(&config.detector) {
        Ok(_) => Check::pass(
            "detector",
            format!("{:?} detector loads", config.detector.backend),
        ),
        Err(e) => Check::problem(
            "detector",
            Verdict::Fail,
            e.to_string(),
            "see the message: the ONNX model file (detector.yolo.model) and ONNX Runtime \
             (ORT_DYLIB_PATH or libonnxruntime.so on the library path), see README \
             \"Detectors\"",
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_robot_host_drops_a_port_only() {
        assert_eq!(robot_host("172.16.0.2"), "172.16.0.2");
        assert_eq!(robot_host("127.0.0.1:4567"), "127.0.0.1");
        assert_eq!(robot_host("panda.lab"), "panda.lab");
    }
}
