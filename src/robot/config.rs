//! The `[robot]` section (which robot, its start posture, the controlled frame) and the
//! `[sim]` section of the simulated robot ([`super::SimRobot`]).

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::model::Frame;

/// Robot backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum RobotBackend {
    /// The built-in rigid-body simulation.
    #[default]
    Sim,
    /// A real Panda through the Franka Control Interface (feature `hardware`).
    Franka,
}

impl RobotBackend {
    /// The name in the config file.
    pub fn name(self) -> &'static str {
        match self {
            RobotBackend::Sim => "sim",
            RobotBackend::Franka => "franka",
        }
    }
}

/// `[robot]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// `sim` or `franka`.
    pub backend: RobotBackend,
    /// URDF of the arm; absent = the embedded `models/panda.urdf`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub urdf: Option<PathBuf>,
    /// Controlled end-effector frame: `flange`, `hand` or `tcp`.
    pub frame: Frame,
    /// Start / home posture (rad), also the null-space posture of the controller.
    pub home_q: [f64; 7],
    /// The real robot's connection and client-side options (`backend = "franka"`).
    #[serde(default)]
    pub franka: super::FrankaConfig,
}

impl Default for RobotConfig {
    fn default() -> Self {
        RobotConfig {
            backend: RobotBackend::Sim,
            urdf: None,
            frame: Frame::Tcp,
            // Franka's usual "ready" posture.
            home_q: crate::model::PANDA_READY_Q,
            franka: super::FrankaConfig::default(),
        }
    }
}

/// How the simulated robot's clock runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SimPacing {
    /// Virtual clock: as fast as the CPU allows (batch simulation).
    #[default]
    Virtual,
    /// Paced by the wall clock at 1 kHz, like the real robot.
    Realtime,
}

/// `[sim]`: the simulated robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Seed of every random source of the simulation.
    pub seed: u64,
    /// `virtual` (faster than real time) or `realtime`.
    pub pacing: SimPacing,
    /// Viscous joint friction (Nms/rad) the sim applies; the real robot's is compensated.
    pub viscous_friction: [f64; 7],
    /// Standard deviation of the joint position measurement noise (rad).
    pub joint_noise_std: f64,
    /// Standard deviation of the measured-torque noise (Nm).
    pub torque_noise_std: f64,
    /// Scripted faults of the simulated robot (`graspd run` only; off by default).
    pub faults: super::SimFaultsConfig,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            seed: 1,
            pacing: SimPacing::Virtual,
            viscous_friction: [0.0; 7],
            joint_noise_std: 0.0,
            torque_noise_std: 0.0,
            faults: super::SimFaultsConfig::default(),
        }
    }
}
