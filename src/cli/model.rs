//! `graspd model --q Q1,...,Q7 [--qd QD1,...,QD7] [--frame flange|hand|tcp] [--urdf FILE]`:
//! one JSON object with the model's terms, for debugging a rig.
//!
//! Output (SI units, base frame `panda_link0`, gravity −9.81 m/s² along z):
//! `{"frame", "position": [x,y,z], "quaternion": [x,y,z,w] (w ≥ 0), "jacobian": 6 rows
//! of 7 (linear rows first), "mass_matrix": 7 rows of 7, "coriolis": C(q,q̇)q̇ (7),
//! "gravity": G(q) (7)}`.
//!
//! Joint positions outside the URDF's limits and velocities beyond its velocity
//! limits are errors naming the joint and the limit (a real Panda cannot be there,
//! so such numbers are a typo or a unit mistake); so are a wrong count, a
//! non-number and a non-finite value. Errors exit with status 1.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use graspd::model::{DOF, Frame, JointVector, PandaModel};
use serde::Serialize;

/// Arguments of `graspd model`.
#[derive(clap::Args)]
pub struct ModelArgs {
    /// Joint positions Q1,...,Q7 (rad).
    #[arg(long, allow_hyphen_values = true)]
    pub q: String,
    /// Joint velocities QD1,...,QD7 (rad/s); zeros when left out.
    #[arg(long, allow_hyphen_values = true)]
    pub qd: Option<String>,
    /// Frame whose pose and Jacobian are printed: flange, hand or tcp.
    #[arg(long, default_value = "tcp")]
    pub frame: String,
    /// Evaluate this URDF instead of the embedded models/panda.urdf.
    #[arg(long)]
    pub urdf: Option<PathBuf>,
}

/// The JSON object printed by `graspd model` (field names are a contract).
#[derive(Serialize)]
struct ModelReport {
    frame: &'static str,
    position: [f64; 3],
    quaternion: [f64; 4],
    jacobian: Vec<[f64; DOF]>,
    mass_matrix: Vec<[f64; DOF]>,
    coriolis: [f64; DOF],
    gravity: [f64; DOF],
}

fn parse_frame(text: &str) -> Result<Frame> {
    match text {
        "flange" => Ok(Frame::Flange),
        "hand" => Ok(Frame::Hand),
        "tcp" => Ok(Frame::Tcp),
        other => bail!("--frame {other:?} is not a frame; use flange, hand or tcp"),
    }
}

/// Parses `N1,...,N7` given to `flag`, in `unit`.
fn parse_joints(flag: &str, text: &str, unit: &str) -> Result<JointVector> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != DOF {
        bail!(
            "{flag} expects {DOF} comma-separated values (joint 1 to 7, in {unit}), got {} in {text:?}",
            parts.len()
        );
    }
    let mut out = JointVector::zeros();
    for (i, part) in parts.iter().enumerate() {
        let value: f64 = part
            .parse()
            .map_err(|_| anyhow::anyhow!("{flag}: value {} ({part:?}) is not a number", i + 1))?;
        if !value.is_finite() {
            bail!("{flag}: value {} ({part:?}) is not finite", i + 1);
        }
        out[i] = value;
    }
    Ok(out)
}

fn check_limits(model: &PandaModel, q: &JointVector, qd: &JointVector) -> Result<()> {
    let limits = model.limits();
    for i in 0..DOF {
        let name = &model.joint_names()[i];
        if q[i] < limits.q_min[i] || q[i] > limits.q_max[i] {
            bail!(
                "--q: joint {} ({name}) = {} rad is outside its limits [{}, {}] rad",
                i + 1,
                q[i],
                limits.q_min[i],
                limits.q_max[i]
            );
        }
        if qd[i].abs() > limits.qd_max[i] {
            bail!(
                "--qd: joint {} ({name}) = {} rad/s exceeds its velocity limit {} rad/s",
                i + 1,
                qd[i],
                limits.qd_max[i]
            );
        }
    }
    Ok(())
}

fn rows<const R: usize>(m: &nalgebra::SMatrix<f64, R, DOF>) -> Vec<[f64; DOF]> {
    (0..R).map(|r| std::array::from_fn(|c| m[(r, c)])).collect()
}

/// Prints the model terms as JSON.
pub fn run(args: &ModelArgs) -> Result<()> {
    let frame = parse_frame(&args.frame)?;
    let q = parse_joints("--q", &args.q, "rad")?;
    let qd = match &args.qd {
        Some(text) => parse_joints("--qd", text, "rad/s")?,
        None => JointVector::zeros(),
    };
    let model = match &args.urdf {
        Some(path) => PandaModel::from_urdf_file(path)?,
        None => PandaModel::embedded().context("the embedded models/panda.urdf")?,
    };
    check_limits(&model, &q, &qd)?;

    let terms = model.terms(&q, &qd, frame);
    let quat = terms.pose.rotation.into_inner();
    // q and −q are the same rotation: print the one with w ≥ 0.
    let sign = if quat.w < 0.0 { -1.0 } else { 1.0 };
    let report = ModelReport {
        frame: frame.as_str(),
        position: terms.pose.translation.vector.into(),
        quaternion: [quat.i * sign, quat.j * sign, quat.k * sign, quat.w * sign],
        jacobian: rows(&terms.jacobian),
        mass_matrix: rows(&terms.mass),
        coriolis: terms.coriolis.into(),
        gravity: terms.gravity.into(),
    };
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_lists_parse_with_spaces_and_signs() {
        let v = parse_joints("--q", "0, -1.5,2e-1,0,0,1,-0", "rad").expect("valid");
        assert_eq!(v, JointVector::from([0.0, -1.5, 0.2, 0.0, 0.0, 1.0, 0.0]));
    }

    #[test]
    fn wrong_count_non_number_and_nan_are_named() {
        let err = parse_joints("--q", "1,2,3", "rad").unwrap_err().to_string();
        assert!(err.contains("expects 7") && err.contains("got 3"), "{err}");
        let err = parse_joints("--qd", "0,0,x,0,0,0,0", "rad/s")
            .unwrap_err()
            .to_string();
        assert!(err.contains("--qd") && err.contains("value 3"), "{err}");
        let err = parse_joints("--q", "0,0,0,NaN,0,0,0", "rad")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("value 4") && err.contains("not finite"),
            "{err}"
        );
    }

    #[test]
    fn frames_parse_by_name_only() {
        assert_eq!(parse_frame("hand").expect("valid"), Frame::Hand);
        assert!(parse_frame("TCP").is_err());
    }
}
