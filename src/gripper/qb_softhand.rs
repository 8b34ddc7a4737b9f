//! The qb SoftHand (qbrobotics) as a [`Gripper`], over its USB–RS-485 serial link with the
//! `serialport` crate, speaking the packet format of [`super::qb_protocol`].
//!
//! The hand is one motor pulling the tendons of all fingers. `close()`/`open()` send the
//! motor position reference (`CMD_SET_INPUTS`, ticks) of the closed/open hand and return at
//! once; `state()` asks for the motor position and current and reports
//! `opening = (p_close − p) / (p_close − p_open)` clamped to [0, 1], `moving` when the
//! position changed by more than `moving_threshold` ticks since the last `state()`, and
//! `holding` when the last command was a close, the motor draws at least
//! `holding_current_ma` and the hand stopped short of the closed position (an object is in
//! the way). At start the driver pings the hand, writes the configured current limit with
//! the motors off (the device refuses parameter changes otherwise) and turns the motors on.
//!
//! A reply that does not arrive within `reply_timeout_ms` is [`GripperError::Timeout`], a
//! malformed one (bad header, length or checksum, another device or command) is
//! [`GripperError::Protocol`]; the input buffer is flushed before every request so one
//! garbled reply does not desynchronise the next.

use std::io::{Read, Write};
use std::time::Duration;

use serialport::{ClearBuffer, SerialPort};

use super::config::{GripperConfig, QbSoftHandConfig};
use super::driver::{Gripper, GripperError, GripperState};
use super::qb_protocol::{self as qb, Packet, QbProtocolError};

/// What the hand was last told to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Target {
    None,
    Open,
    Closed,
}

/// A qb SoftHand on a serial port.
pub struct QbSoftHand {
    name: String,
    port: Box<dyn SerialPort>,
    cfg: QbSoftHandConfig,
    closing_time: Duration,
    opening_time: Duration,
    last_position: Option<i16>,
    target: Target,
}

impl std::fmt::Debug for QbSoftHand {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QbSoftHand")
            .field("name", &self.name)
            .field("target", &self.target)
            .finish_non_exhaustive()
    }
}

impl QbSoftHand {
    /// Opens `gripper.qb_softhand.port` and initialises the hand (see the module docs).
    pub fn open_port(cfg: &GripperConfig) -> Result<Self, GripperError> {
        let q = &cfg.qb_softhand;
        let name = format!("qb_softhand {} id {}", q.port, q.device_id);
        let port = serialport::new(&q.port, q.baud_rate)
            .timeout(Duration::from_millis(q.reply_timeout_ms))
            .open()
            .map_err(|e| GripperError::Unreachable {
                name: name.clone(),
                message: format!("cannot open serial port {}: {e}", q.port),
            })?;
        Self::from_port(port, cfg)
    }

    /// Initialises the hand on an already opened port.
    pub fn from_port(port: Box<dyn SerialPort>, cfg: &GripperConfig) -> Result<Self, GripperError> {
        let q = cfg.qb_softhand.clone();
        let mut hand = QbSoftHand {
            name: format!("qb_softhand {} id {}", q.port, q.device_id),
            port,
            closing_time: Duration::from_secs_f64(cfg.closing_time_s),
            opening_time: Duration::from_secs_f64(cfg.opening_time_s),
            cfg: q,
            last_position: None,
            target: Target::None,
        };
        let id = hand.cfg.device_id;
        hand.transact(&qb::ping(id), qb::CMD_PING)
            .map_err(|e| match e {
                GripperError::Timeout { name, .. } => GripperError::Unreachable {
                    name,
                    message: format!(
                        "no answer to a ping for device id {id}; check the hand's power, \
                         gripper.qb_softhand.device_id and baud_rate"
                    ),
                },
                other => other,
            })?;
        if let Some(limit) = hand.cfg.current_limit_ma {
            hand.send(&qb::activate(id, false))?;
            let ack = hand.transact(&qb::set_current_limit(id, limit), qb::CMD_GET_PARAM_LIST)?;
            qb::parse_ack(&ack.payload).map_err(|e| hand.protocol(e))?;
        }
        hand.send(&qb::activate(id, true))?;
        Ok(hand)
    }

    fn protocol(&self, e: QbProtocolError) -> GripperError {
        GripperError::Protocol {
            name: self.name.clone(),
            message: e.to_string(),
        }
    }

    fn io(&self, what: &str, e: std::io::Error) -> GripperError {
        if matches!(
            e.kind(),
            std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock
        ) {
            GripperError::Timeout {
                name: self.name.clone(),
                seconds: self.cfg.reply_timeout_ms as f64 / 1000.0,
            }
        } else {
            GripperError::Unreachable {
                name: self.name.clone(),
                message: format!("{what}: {e}"),
            }
        }
    }

    /// Writes a request that has no answer.
    fn send(&mut self, request: &[u8]) -> Result<(), GripperError> {
        self.port
            .write_all(request)
            .and_then(|()| self.port.flush())
            .map_err(|e| self.io("writing to the serial port", e))
    }

    /// Writes a request and reads the answer to `command`.
    fn transact(&mut self, request: &[u8], command: u8) -> Result<Packet, GripperError> {
        // Stale bytes (a late or garbled earlier reply) must not be taken for this answer.
        let _ = self.port.clear(ClearBuffer::Input);
        self.send(request)?;
        let mut head = [0u8; 4];
        self.port
            .read_exact(&mut head)
            .map_err(|e| self.io("reading the reply header", e))?;
        let n = qb::body_len(&head).map_err(|e| self.protocol(e))?;
        let mut frame = vec![0u8; 4 + n];
        frame[..4].copy_from_slice(&head);
        self.port
            .read_exact(&mut frame[4..])
            .map_err(|e| self.io("reading the reply", e))?;
        let p = qb::decode(&frame).map_err(|e| self.protocol(e))?;
        qb::expect_answer(&p, self.cfg.device_id, command).map_err(|e| self.protocol(e))?;
        Ok(p)
    }

    /// Motor position (ticks), the first encoder.
    pub fn position(&mut self) -> Result<i16, GripperError> {
        let p = self.transact(
            &qb::get_measurements(self.cfg.device_id),
            qb::CMD_GET_MEASUREMENTS,
        )?;
        let values = qb::parse_measurements(&p.payload).map_err(|e| self.protocol(e))?;
        // parse_measurements guarantees at least one value.
        values.first().copied().ok_or_else(|| {
            self.protocol(QbProtocolError::BadPayload {
                command: qb::CMD_GET_MEASUREMENTS,
                expected: "2 to 8",
                found: 0,
            })
        })
    }

    /// Motor currents (mA).
    pub fn currents(&mut self) -> Result<[i16; 2], GripperError> {
        let p = self.transact(&qb::get_currents(self.cfg.device_id), qb::CMD_GET_CURRENTS)?;
        qb::parse_currents(&p.payload).map_err(|e| self.protocol(e))
    }

    /// Whether the motors are on.
    pub fn motors_on(&mut self) -> Result<bool, GripperError> {
        let p = self.transact(&qb::get_activate(self.cfg.device_id), qb::CMD_GET_ACTIVATE)?;
        qb::parse_activate(&p.payload).map_err(|e| self.protocol(e))
    }

    /// Sends a motor position reference (ticks).
    pub fn set_reference(&mut self, ticks: i16) -> Result<(), GripperError> {
        self.send(&qb::set_inputs(self.cfg.device_id, ticks, 0))
    }

    /// Turns the motors off: the hand becomes back-drivable and lets go of what it holds.
    pub fn deactivate(&mut self) -> Result<(), GripperError> {
        self.send(&qb::activate(self.cfg.device_id, false))
    }

    fn opening_of(&self, position: i16) -> f64 {
        let open = f64::from(self.cfg.open_position);
        let close = f64::from(self.cfg.close_position);
        ((close - f64::from(position)) / (close - open)).clamp(0.0, 1.0)
    }
}

impl Gripper for QbSoftHand {
    fn name(&self) -> &str {
        &self.name
    }

    fn open(&mut self) -> Result<(), GripperError> {
        self.set_reference(self.cfg.open_position)?;
        self.target = Target::Open;
        Ok(())
    }

    fn close(&mut self) -> Result<(), GripperError> {
        self.set_reference(self.cfg.close_position)?;
        self.target = Target::Closed;
        Ok(())
    }

    fn state(&mut self) -> Result<GripperState, GripperError> {
        let position = self.position()?;
        let currents = self.currents()?;
        let threshold = i32::from(self.cfg.moving_threshold);
        let moving = self
            .last_position
            .is_some_and(|last| (i32::from(position) - i32::from(last)).abs() > threshold);
        self.last_position = Some(position);
        let short_of_closed =
            (i32::from(self.cfg.close_position) - i32::from(position)).abs() > threshold;
        let holding = self.target == Target::Closed
            && i32::from(currents[0]).abs() >= i32::from(self.cfg.holding_current_ma)
            && short_of_closed;
        Ok(GripperState {
            opening: self.opening_of(position),
            moving,
            holding,
        })
    }

    fn closing_time(&self) -> Duration {
        self.closing_time
    }

    fn opening_time(&self) -> Duration {
        self.opening_time
    }
}
