//! The hardware hand `gripper.backend` names (`franka`: the Franka Hand at its address or
//! the robot's; `qb_softhand`: the qb SoftHand on its serial port; feature `hardware`). The
//! sim hand is built with the pipeline's other parts ([`super::parts`]): it shares its
//! state with the simulated world.

use super::AssemblyError;
use crate::config::Config;
use crate::gripper::Gripper;

/// Connects the configured hardware hand; `None` for the sim hand.
#[cfg(feature = "hardware")]
pub fn hardware_gripper(config: &Config) -> Result<Option<Box<dyn Gripper>>, AssemblyError> {
    use crate::gripper::GripperBackend;
    let failed = |what: &'static str| move |source| AssemblyError::Gripper { what, source };
    Ok(match config.gripper.backend {
        GripperBackend::Sim => None,
        GripperBackend::Franka => Some(Box::new(
            crate::gripper::franka_hand::FrankaHand::connect(
                &config.gripper,
                &config.robot.franka.address,
            )
            .map_err(failed(
                "connecting to the Franka Hand (gripper.backend = \"franka\")",
            ))?,
        )),
        GripperBackend::QbSoftHand => Some(Box::new(
            crate::gripper::qb_softhand::QbSoftHand::open_port(&config.gripper).map_err(failed(
                "opening the qb SoftHand (gripper.backend = \"qb_softhand\")",
            ))?,
        )),
    })
}

/// Without the `hardware` feature there is only the sim hand ([`super::parts`] says what
/// to do about a hardware one).
#[cfg(not(feature = "hardware"))]
pub fn hardware_gripper(_config: &Config) -> Result<Option<Box<dyn Gripper>>, AssemblyError> {
    Ok(None)
}
