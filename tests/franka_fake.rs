//! The Franka driver against a loopback fake of the FCI parts it uses: TCP `Connect`
//! (answering the v10 probe with "incompatible, I am version 5", so the client negotiates
//! down to v5 as with a real Panda), `SetCollisionBehavior`, `Move`, `StopMove`, and the
//! 1 kHz UDP state/command exchange of FCI v5, encoded with franka-rs's own packed wire
//! structs. The fake integrates a damped double integrator per joint from the torques it
//! receives and streams the state back.
//!
//! The real [`FrankaDriver`] runs inside the real [`ControlLoop`] with its safety layer for
//! 2.5 s of torque control; a reflex and a dropped connection must each end the loop with a
//! typed error, in the rest/stopped state, with no further commands reaching the robot.
#![cfg(feature = "hardware")]

use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use franka::wire::robot::v5;
use franka::wire::{HeaderLayout, f64s_to_f64, f64s_to_wire};
use graspd::config::{Config, RobotBackend};
use graspd::control::{
    CartesianTarget, ControlCommand, ControlLoop, LoopEnd, LoopMode, RestReason,
};
use graspd::model::{Frame, JointVector, PANDA_READY_Q, PandaModel};
use graspd::robot::franka::{FrankaConnectError, FrankaDriver};
use graspd::robot::{CollisionThresholds, DriverError, FrankaRealtime, RobotUse};
use zerocopy::little_endian::U64;
use zerocopy::{FromBytes, IntoBytes};

const CMD_CONNECT: u32 = 0;
const CMD_MOVE: u32 = 1;
const CMD_STOP_MOVE: u32 = 2;
const CMD_SET_COLLISION: u32 = 4;
const CMD_AUTOMATIC_ERROR_RECOVERY: u32 = 12;
// FCI v5 AutomaticErrorRecovery::Status values.
const RECOVERY_SUCCESS: u8 = 0;
const RECOVERY_MANUAL_REQUIRED: u8 = 2;
// FCI v5 Move::Status values.
const MOVE_MOTION_STARTED: u8 = 1;
const MOVE_PREEMPTED: u8 = 2;
const MOVE_REFLEX_ABORTED: u8 = 6;
// v5 wire modes.
const MG_IDLE: u8 = 0;
const MG_JOINT_VELOCITY: u8 = 2;
const CTRL_EXTERNAL: u8 = 2;
const CTRL_OTHER: u8 = 3;
const MODE_IDLE: u8 = 1;
const MODE_MOVE: u8 = 2;
const MODE_REFLEX: u8 = 4;
/// Index of `joint_velocity_violation` in the robot's error list.
const JOINT_VELOCITY_VIOLATION: usize = 3;

/// What the fake does during a motion.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Event {
    None,
    /// After this many ms of motion: reflex `joint_velocity_violation`.
    ReflexAfter(u64),
    /// After this many ms of motion: close TCP and stop streaming.
    DropAfter(u64),
    /// After this many ms of motion the robot reports that it received only half of the
    /// last 100 commands (`control_command_success_rate` 0.5).
    LoseCommandsAfter(u64),
}

#[derive(Default)]
struct Record {
    /// Versions announced in `Connect` requests, in order.
    connect_versions: Vec<u16>,
    /// Torques of the robot commands received during the motion, in order.
    torques: Vec<[f64; 7]>,
    /// Commands received after the event fired (before any recovery).
    after_event: u64,
    /// Torques received after a granted error recovery.
    after_recovery: Vec<[f64; 7]>,
    /// Every `SetCollisionBehavior` payload: the eight threshold arrays (52 values) in
    /// libfranka's order (torque lower/upper while accelerating, then at nominal speed,
    /// then the same for the Cartesian force).
    collision_payloads: Vec<Vec<f64>>,
}

/// Desk's default end-effector frame for the Franka Hand (column-major `F_T_EE`): −45°
/// about z, 0.1034 m along z, as libfranka's robot state reports it.
const FRANKA_HAND_F_T_EE: [f64; 16] = {
    // Desk prints cos 45° = sin 45° = 0.7071.
    const C: f64 = std::f64::consts::FRAC_1_SQRT_2;
    [
        C, -C, 0.0, 0.0, C, C, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.1034, 1.0,
    ]
};

struct Shared {
    server_version: u16,
    /// The end-effector frame the fake robot reports (Desk's setting).
    f_t_ee: [f64; 16],
    event: Event,
    stop: AtomicBool,
    moves: AtomicU32,
    stop_moves: AtomicU32,
    collision_sets: AtomicU32,
    event_fired: AtomicBool,
    states_sent: AtomicU64,
    record: Mutex<Record>,
    /// Error recoveries refused (manual recovery required) before one is granted.
    refuse_recoveries: AtomicU32,
    recovery_requests: AtomicU32,
    recovered: AtomicBool,
}

struct FakeFci {
    addr: String,
    shared: Arc<Shared>,
}

impl FakeFci {
    fn start(server_version: u16, event: Event) -> FakeFci {
        Self::start_with_ee(server_version, event, FRANKA_HAND_F_T_EE)
    }

    fn start_with_ee(server_version: u16, event: Event, f_t_ee: [f64; 16]) -> FakeFci {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind tcp");
        let addr = listener.local_addr().expect("addr").to_string();
        let shared = Arc::new(Shared {
            server_version,
            f_t_ee,
            event,
            stop: AtomicBool::new(false),
            moves: AtomicU32::new(0),
            stop_moves: AtomicU32::new(0),
            collision_sets: AtomicU32::new(0),
            event_fired: AtomicBool::new(false),
            states_sent: AtomicU64::new(0),
            record: Mutex::new(Record::default()),
            refuse_recoveries: AtomicU32::new(0),
            recovery_requests: AtomicU32::new(0),
            recovered: AtomicBool::new(false),
        });
        let s = Arc::clone(&shared);
        std::thread::spawn(move || {
            for stream in listener.incoming() {
                if s.stop.load(Ordering::Relaxed) {
                    return;
                }
                if let Ok(stream) = stream {
                    serve_connection(&s, stream);
                }
            }
        });
        FakeFci { addr, shared }
    }

    fn record(&self) -> std::sync::MutexGuard<'_, Record> {
        self.shared.record.lock().expect("record")
    }
}

impl Drop for FakeFci {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        // Wake the accept loop so it sees the flag.
        let _ = TcpStream::connect(&self.addr);
    }
}

/// One client session: TCP requests, 1 kHz states, robot commands, the plant.
struct Session {
    tcp: TcpStream,
    inbox: Vec<u8>,
    udp: UdpSocket,
    client: Option<SocketAddr>,
    move_id: Option<u32>,
    motion_ms: u64,
    message_id: u64,
    q: [f64; 7],
    dq: [f64; 7],
    tau_d: [f64; 7],
    modes: (u8, u8, u8),
    reflex: bool,
}

fn respond(tcp: &mut TcpStream, command: u32, command_id: u32, payload: &[u8]) {
    let mut msg = HeaderLayout::Robot.encode_header(command, command_id, payload.len());
    msg.extend_from_slice(payload);
    let _ = tcp.write_all(&msg);
}

fn serve_connection(shared: &Shared, tcp: TcpStream) {
    if tcp.set_nonblocking(true).is_err() {
        return;
    }
    let Ok(udp) = UdpSocket::bind("127.0.0.1:0") else {
        return;
    };
    if udp.set_nonblocking(true).is_err() {
        return;
    }
    let mut s = Session {
        tcp,
        inbox: Vec::new(),
        udp,
        client: None,
        move_id: None,
        motion_ms: 0,
        message_id: 1,
        q: PANDA_READY_Q,
        dq: [0.0; 7],
        tau_d: [0.0; 7],
        modes: (MG_IDLE, CTRL_OTHER, MODE_IDLE),
        reflex: false,
    };
    let period = Duration::from_millis(1);
    let mut next = Instant::now();
    while !shared.stop.load(Ordering::Relaxed) {
        if !read_requests(shared, &mut s) {
            return;
        }
        receive_commands(shared, &mut s);
        if s.client.is_some() {
            if !motion_event(shared, &mut s) {
                return;
            }
            step_and_send(shared, &mut s);
        }
        next += period;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            next = now;
        }
    }
}

/// Handles every complete TCP request; false when the client closed the connection.
fn read_requests(shared: &Shared, s: &mut Session) -> bool {
    let mut buf = [0u8; 4096];
    loop {
        match s.tcp.read(&mut buf) {
            Ok(0) => return false,
            Ok(n) => s.inbox.extend_from_slice(&buf[..n]),
            Err(e) if e.kind() == ErrorKind::WouldBlock => break,
            Err(_) => return false,
        }
    }
    while let Some((command, command_id, size)) = HeaderLayout::Robot.decode_header(&s.inbox) {
        let size = size as usize;
        if s.inbox.len() < size {
            break;
        }
        let payload: Vec<u8> = s.inbox[12..size].to_vec();
        s.inbox.drain(..size);
        match command {
            CMD_CONNECT => {
                let version = u16::from_le_bytes([payload[0], payload[1]]);
                let udp_port = u16::from_le_bytes([payload[2], payload[3]]);
                shared
                    .record
                    .lock()
                    .expect("record")
                    .connect_versions
                    .push(version);
                let ours = shared.server_version;
                let status = u8::from(version != ours);
                let mut answer = vec![status];
                answer.extend_from_slice(&ours.to_le_bytes());
                respond(&mut s.tcp, command, command_id, &answer);
                if status == 0 {
                    s.client = Some(SocketAddr::from(([127, 0, 0, 1], udp_port)));
                }
            }
            CMD_AUTOMATIC_ERROR_RECOVERY => {
                shared.recovery_requests.fetch_add(1, Ordering::Relaxed);
                let refuse = shared
                    .refuse_recoveries
                    .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |n| n.checked_sub(1))
                    .is_ok();
                if refuse {
                    respond(&mut s.tcp, command, command_id, &[RECOVERY_MANUAL_REQUIRED]);
                } else {
                    s.reflex = false;
                    s.dq = [0.0; 7];
                    s.tau_d = [0.0; 7];
                    s.modes = (MG_IDLE, CTRL_OTHER, MODE_IDLE);
                    shared.recovered.store(true, Ordering::Relaxed);
                    respond(&mut s.tcp, command, command_id, &[RECOVERY_SUCCESS]);
                }
            }
            CMD_SET_COLLISION => {
                shared.collision_sets.fetch_add(1, Ordering::Relaxed);
                let values = payload
                    .chunks_exact(8)
                    .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
                    .collect();
                shared
                    .record
                    .lock()
                    .expect("record")
                    .collision_payloads
                    .push(values);
                respond(&mut s.tcp, command, command_id, &[0]);
            }
            CMD_MOVE => {
                shared.moves.fetch_add(1, Ordering::Relaxed);
                respond(&mut s.tcp, command, command_id, &[MOVE_MOTION_STARTED]);
                s.move_id = Some(command_id);
                s.motion_ms = 0;
                s.modes = (MG_JOINT_VELOCITY, CTRL_EXTERNAL, MODE_MOVE);
            }
            CMD_STOP_MOVE => {
                shared.stop_moves.fetch_add(1, Ordering::Relaxed);
                respond(&mut s.tcp, command, command_id, &[0]);
                if let Some(id) = s.move_id.take() {
                    respond(&mut s.tcp, CMD_MOVE, id, &[MOVE_PREEMPTED]);
                }
                s.modes = (MG_IDLE, CTRL_OTHER, MODE_IDLE);
            }
            _ => respond(&mut s.tcp, command, command_id, &[0]),
        }
    }
    true
}

/// Drains the robot commands the client sent and applies the newest torque.
fn receive_commands(shared: &Shared, s: &mut Session) {
    let mut buf = [0u8; 1024];
    while let Ok((n, _)) = s.udp.recv_from(&mut buf) {
        let Ok(cmd) = v5::RobotCommand::read_from_bytes(&buf[..n]) else {
            continue;
        };
        let tau = f64s_to_f64(&cmd.control.tau_J_d);
        let mut r = shared.record.lock().expect("record");
        if shared.recovered.load(Ordering::Relaxed) {
            if s.modes.1 == CTRL_EXTERNAL {
                r.after_recovery.push(tau);
                s.tau_d = tau;
            }
        } else if shared.event_fired.load(Ordering::Relaxed) {
            r.after_event += 1;
        } else if s.modes.1 == CTRL_EXTERNAL {
            r.torques.push(tau);
            s.tau_d = tau;
        }
    }
}

/// Fires the scheduled event; false when the connection is to be dropped.
fn motion_event(shared: &Shared, s: &mut Session) -> bool {
    let Some(id) = s.move_id else { return true };
    s.motion_ms += 1;
    if shared.event_fired.load(Ordering::Relaxed) {
        return true; // each event fires once
    }
    match shared.event {
        Event::LoseCommandsAfter(ms) if s.motion_ms == ms => {
            shared.event_fired.store(true, Ordering::Relaxed);
        }
        Event::ReflexAfter(ms) if s.motion_ms == ms => {
            shared.event_fired.store(true, Ordering::Relaxed);
            s.reflex = true;
            s.modes = (MG_IDLE, CTRL_OTHER, MODE_REFLEX);
            s.move_id = None;
            respond(&mut s.tcp, CMD_MOVE, id, &[MOVE_REFLEX_ABORTED]);
        }
        Event::DropAfter(ms) if s.motion_ms == ms => {
            shared.event_fired.store(true, Ordering::Relaxed);
            let _ = s.tcp.shutdown(std::net::Shutdown::Both);
            // Keep counting stray commands for a while, sending nothing.
            let until = Instant::now() + Duration::from_millis(300);
            while Instant::now() < until {
                receive_commands(shared, s);
                std::thread::sleep(Duration::from_millis(1));
            }
            return false;
        }
        _ => {}
    }
    true
}

/// One millisecond of a damped double integrator per joint, then the state datagram.
fn step_and_send(shared: &Shared, s: &mut Session) {
    const DT: f64 = 0.001;
    for i in 0..7 {
        let ddq = (s.tau_d[i] - 4.0 * s.dq[i]) / 0.5;
        s.dq[i] += ddq * DT;
        s.q[i] += s.dq[i] * DT;
    }
    let mut state = v5::RobotState {
        message_id: U64::new(s.message_id),
        q: f64s_to_wire(&s.q),
        q_d: f64s_to_wire(&s.q),
        dq: f64s_to_wire(&s.dq),
        tau_J: f64s_to_wire(&s.tau_d),
        tau_J_d: f64s_to_wire(&s.tau_d),
        F_T_EE: f64s_to_wire(&shared.f_t_ee),
        // Desk's default Franka Hand load: 0.73 kg at (−0.01, 0, 0.03) m in the flange frame.
        m_ee: zerocopy::little_endian::F64::new(0.73),
        F_x_Cee: f64s_to_wire(&[-0.01, 0.0, 0.03]),
        I_ee: f64s_to_wire(&[0.001, 0.0, 0.0, 0.0, 0.0025, 0.0, 0.0, 0.0, 0.0017]),
        motion_generator_mode: s.modes.0,
        controller_mode: s.modes.1,
        robot_mode: s.modes.2,
        ..v5::RobotState::default()
    };
    s.message_id += 1;
    // The share of the last 100 commands received: all of them while a motion runs (the
    // loopback loses none), half once commands are "lost"; 0 without a motion (libfranka).
    let rate = match (s.modes.1 == CTRL_EXTERNAL, shared.event) {
        (false, _) => 0.0,
        (true, Event::LoseCommandsAfter(_)) if shared.event_fired.load(Ordering::Relaxed) => 0.5,
        (true, _) => 1.0,
    };
    state.control_command_success_rate = zerocopy::little_endian::F64::new(rate);
    if s.reflex {
        state.reflex_reason[JOINT_VELOCITY_VIOLATION] = 1;
        state.errors[JOINT_VELOCITY_VIOLATION] = 1;
    }
    if let Some(client) = s.client
        && s.udp.send_to(state.as_bytes(), client).is_ok()
    {
        shared.states_sent.fetch_add(1, Ordering::Relaxed);
    }
}

/// The fakes stream at 1 kHz and the timing assertions (commands before a reflex, a 2.5 s
/// run) need the CPU: on a small shared machine the tests of this file run one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|p| p.into_inner())
}

fn config(addr: &str) -> Config {
    let mut c = Config::default();
    c.robot.backend = RobotBackend::Franka;
    c.robot.franka.address = addr.to_string();
    c.robot.franka.realtime = FrankaRealtime::Ignore;
    // A protocol test on a shared CI machine: timing is not under test here.
    c.control.realtime.miss_threshold_us = 100_000;
    c.control.safety.max_consecutive_misses = 1_000_000;
    c
}

fn model() -> PandaModel {
    PandaModel::embedded().expect("embedded model")
}

#[test]
fn negotiates_v5_and_runs_torque_control_through_the_safety_layer() {
    let _s = serial();
    let fake = FakeFci::start(5, Event::None);
    let cfg = config(&fake.addr);
    let driver = FrankaDriver::connect(&cfg.robot.franka, &model()).expect("connects");
    assert_eq!(driver.fci_version(), franka::FciVersion::V5);
    assert_eq!(
        fake.record().connect_versions,
        [10, 5],
        "v10 probe, then v5"
    );
    assert_eq!(fake.shared.collision_sets.load(Ordering::Relaxed), 1);
    assert_eq!(
        fake.shared.moves.load(Ordering::Relaxed),
        0,
        "connect moves nothing"
    );

    let (mut control, mut link) =
        ControlLoop::new(&cfg.control, &cfg.robot, model(), driver).expect("loop");
    // A target 3 cm above the start: the impedance law commands real torques.
    let start = model().pose(&JointVector::from(PANDA_READY_Q), Frame::Tcp);
    link.send(ControlCommand::Track(CartesianTarget {
        position: start.translation.vector + nalgebra::Vector3::new(0.0, 0.0, 0.03),
        orientation: start.rotation,
        gains: None,
    }));
    let stop = AtomicBool::new(false);
    let t = Instant::now();
    let end = control.run(&stop, Some(2500));
    let wall = t.elapsed();
    assert_eq!(end, LoopEnd::TickLimit);
    let stats = link.stats();
    assert_eq!(stats.ticks, 2500);
    assert_eq!(stats.driver_errors, 0);
    assert_eq!(stats.mode, LoopMode::Tracking);
    // Robot-paced: 2500 packets take about 2.5 s.
    assert!(wall >= Duration::from_millis(2000), "{wall:?}");
    assert_eq!(fake.shared.moves.load(Ordering::Relaxed), 1);
    drop(control);
    assert_eq!(
        fake.shared.stop_moves.load(Ordering::Relaxed),
        1,
        "dropping the driver stops the motion"
    );

    let r = fake.record();
    // One command per tick; the last tick's command was still queued when the loop ended.
    assert!(
        (2490..=2500).contains(&r.torques.len()),
        "{} commands",
        r.torques.len()
    );
    let max_tau = r
        .torques
        .iter()
        .flat_map(|t| t.iter())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(max_tau > 0.05, "the controller commanded torque: {max_tau}");
    assert!(max_tau <= 87.0);
    // Rate limit: 1000 Nm/s = 1 Nm per 1 ms packet, on every joint.
    for w in r.torques.windows(2) {
        for (i, (a, b)) in w[0].iter().zip(&w[1]).enumerate() {
            assert!((b - a).abs() <= 1.0 + 1e-9, "joint {i}: {a} -> {b}");
        }
    }
}

/// The 52 values `setCollisionBehavior` sends for `t` (both phases alike).
fn expected_payload(t: &CollisionThresholds) -> Vec<f64> {
    let mut v = Vec::new();
    for _phase in 0..2 {
        v.extend_from_slice(&t.lower_torque_nm);
        v.extend_from_slice(&t.upper_torque_nm);
    }
    for _phase in 0..2 {
        v.extend_from_slice(&t.lower_force);
        v.extend_from_slice(&t.upper_force);
    }
    v
}

#[test]
fn each_use_sends_its_own_collision_thresholds() {
    let _s = serial();
    let fake = FakeFci::start(5, Event::None);
    let mut cfg = config(&fake.addr);
    // A distinct task set, so that a mix-up between uses shows.
    cfg.robot.franka.collision.task.upper_torque_nm = [30.0, 30.0, 28.0, 28.0, 26.0, 24.0, 22.0];
    for u in [RobotUse::Task, RobotUse::Teach, RobotUse::CalibrateRecord] {
        let driver = FrankaDriver::connect_for(&cfg.robot.franka, &model(), Frame::Tcp, u)
            .expect("connects");
        drop(driver);
    }
    let c = &cfg.robot.franka.collision;
    let r = fake.record();
    assert_eq!(
        r.collision_payloads,
        [
            expected_payload(&c.task),
            expected_payload(&c.teach),
            expected_payload(&c.calibrate_record)
        ]
    );
    // Hand-guiding raises the reflex above the task's on every joint and axis.
    let (task, teach) = (&r.collision_payloads[0], &r.collision_payloads[1]);
    // Upper torque thresholds are values 7..14, upper force thresholds 34..40.
    for (j, (a, b)) in teach[7..14].iter().zip(&task[7..14]).enumerate() {
        assert!(a > b, "joint {j}: {a} vs {b}");
    }
    for (k, (a, b)) in teach[34..40].iter().zip(&task[34..40]).enumerate() {
        assert!(a > b, "axis {k}: {a} vs {b}");
    }
    // Every band is a real band: lower < upper.
    for p in r.collision_payloads.iter() {
        for (lo, hi) in p[0..7].iter().zip(&p[7..14]) {
            assert!(lo < hi, "{p:?}");
        }
        for (lo, hi) in p[28..34].iter().zip(&p[34..40]) {
            assert!(lo < hi, "{p:?}");
        }
    }
}

#[test]
fn the_model_check_compares_the_tcp_with_desks_end_effector_frame() {
    let _s = serial();
    let terms = |fake: &FakeFci| -> Vec<&'static str> {
        let cfg = config(&fake.addr);
        let driver = FrankaDriver::connect(&cfg.robot.franka, &model()).expect("connects");
        driver
            .model_disagreements()
            .iter()
            .map(|d| d.term)
            .collect()
    };
    // Desk has the Franka Hand's frame, our URDF's TCP is the same: the frames agree.
    let fake = FakeFci::start(5, Event::None);
    let agree = terms(&fake);
    assert!(!agree.contains(&"jacobian"), "{agree:?}");
    assert!(!agree.contains(&"end_effector_frame"), "{agree:?}");
    // Desk set to the bare flange (another tool configured there): reported.
    let mut flange = [0.0; 16];
    for i in 0..4 {
        flange[i * 5] = 1.0;
    }
    let fake = FakeFci::start_with_ee(5, Event::None, flange);
    let differ = terms(&fake);
    assert!(differ.contains(&"end_effector_frame"), "{differ:?}");
    assert!(differ.contains(&"jacobian"), "{differ:?}");
}

#[test]
fn a_reflex_ends_the_loop_with_the_robots_reflex_name_and_nothing_more_is_sent() {
    let _s = serial();
    let fake = FakeFci::start(5, Event::ReflexAfter(400));
    let cfg = config(&fake.addr);
    let driver = FrankaDriver::connect(&cfg.robot.franka, &model()).expect("connects");
    let (mut control, mut link) =
        ControlLoop::new(&cfg.control, &cfg.robot, model(), driver).expect("loop");
    let stop = AtomicBool::new(false);
    let end = control.run(&stop, Some(5000));
    assert_eq!(
        end,
        LoopEnd::DriverFailed(DriverError::Reflex {
            reflex: "joint_velocity_violation".into()
        })
    );
    let stats = link.stats();
    assert_eq!(stats.mode, LoopMode::Stopped);
    assert_eq!(stats.rest_reason, Some(RestReason::Driver("reflex")));
    assert!(
        stats.ticks < 1000,
        "ended right after the reflex: {}",
        stats.ticks
    );
    drop(control);
    // Let any stray datagram arrive before counting.
    std::thread::sleep(Duration::from_millis(50));
    let r = fake.record();
    assert!(
        r.torques.len() >= 350,
        "{} commands before",
        r.torques.len()
    );
    assert!(
        r.after_event <= 1,
        "{} commands after the reflex",
        r.after_event
    );
    assert_eq!(
        fake.shared.stop_moves.load(Ordering::Relaxed),
        0,
        "the robot already ended the motion"
    );
}

#[test]
fn a_dropped_connection_ends_the_loop_with_connection_lost() {
    let _s = serial();
    let fake = FakeFci::start(5, Event::DropAfter(400));
    let cfg = config(&fake.addr);
    let driver = FrankaDriver::connect(&cfg.robot.franka, &model()).expect("connects");
    let (mut control, mut link) =
        ControlLoop::new(&cfg.control, &cfg.robot, model(), driver).expect("loop");
    let stop = AtomicBool::new(false);
    // At most 10 000 ticks: a driver that never noticed the drop would end on the tick
    // limit (LoopEnd::TickLimit), not on ConnectionLost. (No wall-clock bound: the
    // machine may be loaded.)
    let end = control.run(&stop, Some(10_000));
    assert!(
        matches!(&end, LoopEnd::DriverFailed(DriverError::ConnectionLost(_))),
        "{end:?}"
    );
    let stats = link.stats();
    assert_eq!(stats.mode, LoopMode::Stopped);
    assert_eq!(
        stats.rest_reason,
        Some(RestReason::Driver("connection_lost"))
    );
    drop(control);
    std::thread::sleep(Duration::from_millis(350));
    let r = fake.record();
    assert!(
        r.after_event <= 1,
        "{} commands after the drop",
        r.after_event
    );
}

#[test]
fn an_unsupported_robot_version_names_the_robot_system() {
    let _s = serial();
    let fake = FakeFci::start(7, Event::None);
    let cfg = config(&fake.addr);
    let e = FrankaDriver::connect(&cfg.robot.franka, &model()).expect_err("version 7");
    match &e {
        FrankaConnectError::IncompatibleVersion { server_version, .. } => {
            assert_eq!(*server_version, 7)
        }
        other => panic!("expected a version error, got {other:?}"),
    }
    let text = e.to_string();
    assert!(text.contains("Franka Research 3"), "{text}");
    assert!(text.contains("update"), "{text}");
}

#[test]
fn graspd_run_dry_run_connects_reads_and_moves_nothing() {
    let _s = serial();
    let fake = FakeFci::start(5, Event::None);
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("franka.toml");
    std::fs::write(
        &file,
        format!(
            "[robot]\nbackend = \"franka\"\n[robot.franka]\naddress = \"{}\"\nrealtime = \"ignore\"\n",
            fake.addr
        ),
    )
    .expect("write config");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_graspd"))
        .args(["run", "--dry-run", "--config"])
        .arg(&file)
        .output()
        .expect("run graspd");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let driver = v["driver"].as_str().expect("driver name");
    assert!(driver.contains("FCI v5"), "{driver}");
    let q: Vec<f64> = v["q"]
        .as_array()
        .expect("q")
        .iter()
        .filter_map(serde_json::Value::as_f64)
        .collect();
    assert_eq!(q.len(), 7);
    for (a, b) in q.iter().zip(PANDA_READY_Q) {
        assert!((a - b).abs() < 1e-9, "{q:?}");
    }
    assert!(v["model_disagreements"].is_array());
    // The config has no [robot.franka.collision]: the task defaults are sent anyway.
    assert_eq!(
        fake.record().collision_payloads,
        [expected_payload(&CollisionThresholds::task_default())]
    );
    assert_eq!(
        fake.shared.moves.load(Ordering::Relaxed),
        0,
        "dry run moved"
    );
    assert!(fake.record().torques.is_empty());
}

#[test]
fn graspd_doctor_against_the_fake_robot_passes_the_robot_checks() {
    let _s = serial();
    let fake = FakeFci::start(5, Event::None);
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("franka.toml");
    // The fake robot with the sim cameras and hand, and the colour detector (no ONNX Runtime
    // needed); the host checks are not under test here.
    let sim = include_str!("../config/sim.toml");
    assert!(
        sim.contains("[robot]\nbackend = \"sim\""),
        "config/sim.toml's [robot] changed"
    );
    let text = format!(
        "{}\n[robot.franka]\naddress = \"{}\"\nrealtime = \"ignore\"\n",
        sim.replace(
            "[robot]\nbackend = \"sim\"",
            "[robot]\nbackend = \"franka\""
        )
        .replace("backend = \"yolo\"", "backend = \"hsv\""),
        fake.addr
    );
    std::fs::write(&file, &text).expect("write config");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_graspd"))
        .args(["doctor", "--ping-count", "0", "--config"])
        .arg(&file)
        .output()
        .expect("run graspd doctor");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = |name: &str| {
        stdout
            .lines()
            .find(|l| {
                l.split_once(' ')
                    .is_some_and(|(_, r)| r.starts_with(&format!("{name}:")))
            })
            .unwrap_or_else(|| {
                panic!(
                    "no {name} line in:\n{stdout}\n{}",
                    String::from_utf8_lossy(&out.stderr)
                )
            })
            .to_string()
    };
    assert!(line("fci_port").starts_with("PASS"), "{stdout}");
    let version = line("robot_version");
    assert!(
        version.starts_with("PASS") && version.contains("FCI v5"),
        "{version}"
    );
    assert!(line("robot_state").starts_with("PASS"), "{stdout}");
    // Franka's FER model with Desk's hand load against our URDF: they agree.
    assert!(line("model_check").starts_with("PASS"), "{stdout}");
    assert_eq!(
        fake.shared.moves.load(Ordering::Relaxed),
        0,
        "the doctor moved the robot"
    );
}

#[test]
fn graspd_run_with_no_robot_says_what_to_check() {
    let _s = serial();
    let port = TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port");
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("franka.toml");
    std::fs::write(
        &file,
        format!(
            "[robot]\nbackend = \"franka\"\n[robot.franka]\naddress = \"127.0.0.1:{port}\"\nrealtime = \"ignore\"\n"
        ),
    )
    .expect("write config");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_graspd"))
        .args(["run", "--config"])
        .arg(&file)
        .output()
        .expect("run graspd");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("cannot reach the robot at 127.0.0.1:"),
        "{stderr}"
    );
    assert!(stderr.contains("FCI is activated in Desk"), "{stderr}");
}

/// Issue 18 point 1: after a reflex the loop holds (no command, no new motion), a
/// recovery the robot refuses changes nothing, and only a granted recovery on request
/// starts a new motion.
#[test]
fn a_reflex_holds_until_a_recovery_is_requested_then_motion_resumes() {
    let _s = serial();
    // The driver's warnings (a refused recovery says why) appear with a failure.
    let _ = tracing_subscriber::fmt().with_test_writer().try_init();
    let fake = FakeFci::start(5, Event::ReflexAfter(400));
    fake.shared.refuse_recoveries.store(1, Ordering::Relaxed);
    let cfg = config(&fake.addr);
    let driver = FrankaDriver::connect(&cfg.robot.franka, &model()).expect("connects");
    let (mut control, mut link) =
        ControlLoop::new(&cfg.control, &cfg.robot, model(), driver).expect("loop");
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    let thread = std::thread::spawn(move || control.run_supervised(&flag));
    let wait = |link: &mut graspd::control::LoopLink,
                what: &str,
                cond: &dyn Fn(&graspd::control::LoopStats) -> bool| {
        let started = Instant::now();
        loop {
            let s = link.stats();
            if cond(&s) {
                return s;
            }
            assert!(
                started.elapsed() < Duration::from_secs(120),
                "{what}: {s:?}"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    };
    let faulted = wait(&mut link, "the reflex", &|s| s.mode == LoopMode::Faulted);
    assert_eq!(faulted.rest_reason, Some(RestReason::Driver("reflex")));
    // Held: nothing is sent, no new motion starts, the loop does not tick.
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(link.stats().ticks, faulted.ticks);
    assert_eq!(fake.shared.moves.load(Ordering::Relaxed), 1);
    assert!(fake.record().after_event <= 1);
    assert_eq!(
        fake.shared.recovery_requests.load(Ordering::Relaxed),
        0,
        "not without a request"
    );

    // The robot refuses the first recovery: still faulted, still no motion.
    let n = link.request_recovery();
    let refused = wait(&mut link, "the refusal", &|s| s.recover_attempts >= n);
    assert!(
        refused
            .recover_refused
            .is_some_and(|r| r.contains("fault persists")),
        "{refused:?}"
    );
    assert_eq!(refused.mode, LoopMode::Faulted);
    assert_eq!(fake.shared.moves.load(Ordering::Relaxed), 1);

    // Granted: a new motion, torques flow again.
    let n = link.request_recovery();
    let recovered = wait(&mut link, "the recovery", &|s| s.recover_attempts >= n);
    assert_eq!(recovered.recover_refused, None, "{recovered:?}");
    assert_eq!(recovered.recoveries, 1);
    assert_eq!(fake.shared.recovery_requests.load(Ordering::Relaxed), 2);
    wait(&mut link, "ticks after the recovery", &|s| {
        s.ticks > faulted.ticks + 500
    });
    let after = link.stats();
    assert_eq!(after.mode, LoopMode::Tracking);
    assert_eq!(after.rest_reason, None);
    assert_eq!(after.last_fault, Some(RestReason::Driver("reflex")));
    assert_eq!(
        fake.shared.moves.load(Ordering::Relaxed),
        2,
        "one new motion"
    );
    assert!(fake.record().after_recovery.len() > 400);
    stop.store(true, Ordering::Relaxed);
    assert_eq!(
        thread.join().expect("control thread"),
        LoopEnd::StoppedAtRest
    );
}

/// Issue 18 point 3: the robot's `control_command_success_rate` is read; falling below
/// `control.safety.min_command_success_rate` brings the arm to rest.
#[test]
fn lost_commands_bring_the_arm_to_rest() {
    let _s = serial();
    let fake = FakeFci::start(5, Event::LoseCommandsAfter(600));
    let cfg = config(&fake.addr);
    let driver = FrankaDriver::connect(&cfg.robot.franka, &model()).expect("connects");
    let (mut control, mut link) =
        ControlLoop::new(&cfg.control, &cfg.robot, model(), driver).expect("loop");
    let stop = AtomicBool::new(false);
    control.run(&stop, Some(500));
    let before = link.stats();
    assert_eq!(before.command_success_rate, Some(1.0));
    assert_eq!(before.mode, LoopMode::Tracking);
    control.run(&stop, Some(800));
    let s = link.stats();
    assert_eq!(s.command_success_rate, Some(0.5));
    assert_eq!(s.command_success_min, Some(0.5));
    assert!(s.command_success_low_ticks > 0);
    assert!(
        matches!(
            s.rest_reason,
            Some(RestReason::Safety(
                graspd::control::safety::SafetyViolation::CommandsLost { .. }
            ))
        ),
        "{s:?}"
    );
}
