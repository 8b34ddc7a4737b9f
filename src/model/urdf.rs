//! Reading the Panda's serial chain out of a URDF (parsed by `urdf-rs`).
//!
//! The chain is found by name: `panda_link0` is the base, `panda_joint1` …
//! `panda_joint7` must be revolute joints, each one's parent the child of the one
//! before. Everything else reached from `panda_link0` hangs off a chain link
//! through fixed joints (`panda_link8`, `panda_hand`, `panda_hand_tcp`) or
//! prismatic joints (the two fingers), and is lumped rigidly into that chain
//! link's inertia; prismatic joints are taken at q = 0 (fingers closed), the way
//! Franka's own model treats the end-effector as one load on link 7.
//!
//! Internally every link frame is re-oriented so that its joint axis is +z
//! (`A_i` with `A_i e_z = axis_i`); for the Panda every `A_i` is the identity.
//! The tree transform between consecutive internal frames is
//! `A_{i-1}ᵀ · T_origin,i · A_i`, the joint transform `Rz(q_i)`.

use std::collections::{HashMap, HashSet};

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::panda::ModelError;
use super::{DOF, Frame, JointLimits, JointVector};

/// Name of the base link (the base frame of every result).
pub(super) const BASE_LINK: &str = "panda_link0";
/// Names of the seven arm joints, in chain order.
pub(super) const JOINT_NAMES: [&str; DOF] = [
    "panda_joint1",
    "panda_joint2",
    "panda_joint3",
    "panda_joint4",
    "panda_joint5",
    "panda_joint6",
    "panda_joint7",
];
/// The links that carry the evaluable frames, indexed like [`frame_index`].
pub(super) const FRAME_LINKS: [(Frame, &str); 3] = [
    (Frame::Flange, "panda_link8"),
    (Frame::Hand, "panda_hand"),
    (Frame::Tcp, "panda_hand_tcp"),
];

/// Index of a frame in [`FRAME_LINKS`] and [`ChainParams::frames`].
pub(super) fn frame_index(frame: Frame) -> usize {
    match frame {
        Frame::Flange => 0,
        Frame::Hand => 1,
        Frame::Tcp => 2,
    }
}

/// Mass properties of one (lumped) body, in its internal link frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Body {
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass (m).
    pub com: Vector3<f64>,
    /// Rotational inertia about the centre of mass (kg m²).
    pub inertia: Matrix3<f64>,
}

impl Body {
    const ZERO: Body = Body {
        mass: 0.0,
        com: Vector3::new(0.0, 0.0, 0.0),
        inertia: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// Rigidly joins two bodies given in the same frame (parallel-axis theorem).
    fn combine(&self, other: &Body) -> Body {
        let mass = self.mass + other.mass;
        if mass <= 0.0 {
            // Massless bodies only add rotational inertia; no centre to shift to.
            return Body {
                mass: 0.0,
                com: Vector3::zeros(),
                inertia: self.inertia + other.inertia,
            };
        }
        let com = (self.com * self.mass + other.com * other.mass) / mass;
        let shift = |b: &Body| {
            let d = b.com - com;
            b.inertia + (Matrix3::identity() * d.dot(&d) - d * d.transpose()) * b.mass
        };
        Body {
            mass,
            com,
            inertia: shift(self) + shift(other),
        }
    }

    /// The same body seen from a frame in which its frame has pose `t`.
    fn transformed(&self, t: &Isometry3<f64>) -> Body {
        let r = t.rotation.to_rotation_matrix().into_inner();
        Body {
            mass: self.mass,
            com: t.transform_point(&Point3::from(self.com)).coords,
            inertia: r * self.inertia * r.transpose(),
        }
    }
}

/// Everything the dynamics kernels need, read from the URDF.
#[derive(Debug, Clone)]
pub(super) struct ChainParams {
    /// Rotation of internal frame i relative to internal frame i−1 at q_i = 0.
    pub tree_rot: [Matrix3<f64>; DOF],
    /// Origin of internal frame i in internal frame i−1 (m).
    pub tree_pos: [Vector3<f64>; DOF],
    /// Lumped body of each moving link 1..7 (index 0 = link 1).
    pub bodies: [Body; DOF],
    /// For each frame (see [`frame_index`]): the chain link it is fixed to (0 = base, i = link i).
    pub frame_anchor: [usize; 3],
    /// Orientation of each frame in its anchor's internal frame.
    pub frame_rot: [Matrix3<f64>; 3],
    /// Origin of each frame in its anchor's internal frame (m).
    pub frame_pos: [Vector3<f64>; 3],
    /// Joint limits from the `<limit>` tags.
    pub limits: JointLimits,
    /// Names of the chain links, base first.
    pub link_names: [String; DOF + 1],
}

fn pose_of(origin: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = origin.xyz.0;
    let [roll, pitch, yaw] = origin.rpy.0;
    // URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll), which is nalgebra's convention.
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

fn finite3(v: &urdf_rs::Vec3) -> bool {
    v.0.iter().all(|x| x.is_finite())
}

fn body_of(link: &urdf_rs::Link, source_name: &str) -> Result<Body, ModelError> {
    let bad = |message: String| ModelError::BadInertial {
        source_name: source_name.to_owned(),
        link: link.name.clone(),
        message,
    };
    let inertial = &link.inertial;
    if !finite3(&inertial.origin.xyz) || !finite3(&inertial.origin.rpy) {
        return Err(bad("the inertial <origin> is not finite".to_owned()));
    }
    let mass = inertial.mass.value;
    if !mass.is_finite() || mass < 0.0 {
        return Err(bad(format!(
            "mass {mass} kg must be finite and non-negative"
        )));
    }
    let i = &inertial.inertia;
    let values = [
        ("ixx", i.ixx),
        ("ixy", i.ixy),
        ("ixz", i.ixz),
        ("iyy", i.iyy),
        ("iyz", i.iyz),
        ("izz", i.izz),
    ];
    if let Some((name, v)) = values.iter().find(|(_, v)| !v.is_finite()) {
        return Err(bad(format!("inertia {name} = {v} is not finite")));
    }
    let inertia = Matrix3::new(
        i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
    );
    let eig = inertia.symmetric_eigenvalues();
    let scale = inertia.abs().max().max(1.0);
    let min = eig.iter().copied().fold(f64::INFINITY, f64::min);
    if min < -1e-12 * scale {
        return Err(bad(format!(
            "inertia tensor has a negative principal moment ({min:e} kg m^2); it must be positive semi-definite"
        )));
    }
    let body = Body {
        mass,
        com: Vector3::zeros(),
        inertia,
    };
    Ok(body.transformed(&pose_of(&inertial.origin)))
}

fn check_origin(joint: &urdf_rs::Joint, source_name: &str) -> Result<(), ModelError> {
    if finite3(&joint.origin.xyz) && finite3(&joint.origin.rpy) {
        Ok(())
    } else {
        Err(ModelError::BadJoint {
            source_name: source_name.to_owned(),
            joint: joint.name.clone(),
            message: "its <origin> xyz/rpy is not finite".to_owned(),
        })
    }
}

fn type_name(t: &urdf_rs::JointType) -> &'static str {
    match t {
        urdf_rs::JointType::Revolute => "revolute",
        urdf_rs::JointType::Continuous => "continuous",
        urdf_rs::JointType::Prismatic => "prismatic",
        urdf_rs::JointType::Fixed => "fixed",
        urdf_rs::JointType::Floating => "floating",
        urdf_rs::JointType::Planar => "planar",
        urdf_rs::JointType::Spherical => "spherical",
    }
}

/// Rotation taking +z onto the (unit) `axis`.
fn axis_alignment(axis: &Vector3<f64>) -> UnitQuaternion<f64> {
    if *axis == Vector3::z() {
        return UnitQuaternion::identity();
    }
    UnitQuaternion::rotation_between(&Vector3::z(), axis).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    })
}

/// Parses `text` and extracts the chain; `source_name` names the URDF in errors.
/// `<link name="…">` / `<joint name="…">`: how an element is named in messages.
fn element_label(node: roxmltree::Node<'_, '_>) -> String {
    match node.attribute("name") {
        Some(name) => format!("{} `{name}`", node.tag_name().name()),
        None => format!("a <{}> without a name", node.tag_name().name()),
    }
}

/// The innermost `<link>` or `<joint>` whose start tag begins before byte `at` (by
/// scanning the text: it works on XML that does not parse), with its line.
fn enclosing_element_before(text: &str, at: usize) -> Option<(String, usize)> {
    let mut at = at.min(text.len());
    while !text.is_char_boundary(at) {
        at -= 1;
    }
    let head = &text[..at];
    let mut best: Option<(usize, &str)> = None;
    for kind in ["<link", "<joint"] {
        if let Some(i) = head.rfind(kind)
            && best.is_none_or(|(b, _)| i > b)
        {
            best = Some((i, &kind[1..]));
        }
    }
    let (start, kind) = best?;
    let tag = &head[start..];
    let name = tag
        .split("name=")
        .nth(1)
        .and_then(|rest| {
            let quote = rest.chars().next().filter(|q| matches!(q, '"' | '\''))?;
            rest[1..].split(quote).next()
        })
        .filter(|n| !n.is_empty() && !n.contains('<'));
    let line = text[..start].matches('\n').count() + 1;
    Some((
        match name {
            Some(n) => format!("{kind} `{n}`"),
            None => format!("a <{kind}>"),
        },
        line,
    ))
}

/// urdf-rs's message (`Elements not properly nested`, `missing field …`) with the
/// element (the link or joint, by name) and the line it is at, where they can be found:
/// malformed XML by its position (roxmltree), an element urdf-rs refuses by parsing the
/// `<link>`s and `<joint>`s one at a time.
fn locate_parse_error(text: &str, message: &str) -> String {
    let doc = match roxmltree::Document::parse(text) {
        Ok(doc) => doc,
        Err(e) => {
            let pos = e.pos();
            // Row and column count characters: walk to the byte offset of that character.
            let line_start: usize = text
                .split_inclusive('\n')
                .take(pos.row.saturating_sub(1) as usize)
                .map(str::len)
                .sum();
            let offset = text[line_start..]
                .char_indices()
                .nth(pos.col.saturating_sub(1) as usize)
                .map_or(text.len(), |(i, _)| line_start + i);
            let within = enclosing_element_before(text, offset)
                .map(|(label, line)| format!(" inside {label} (from line {line})"))
                .unwrap_or_default();
            return format!(
                "line {}, column {}{within}: malformed XML: {e}",
                pos.row, pos.col
            );
        }
    };
    for node in doc
        .root_element()
        .children()
        .filter(|n| n.is_element() && matches!(n.tag_name().name(), "link" | "joint"))
    {
        let piece = format!("<robot name=\"piece\">{}</robot>", &text[node.range()]);
        if let Err(e) = urdf_rs::read_from_string(&piece) {
            let line = doc.text_pos_at(node.range().start).row;
            return format!("line {line}: {}: {e}", element_label(node));
        }
    }
    message.to_string()
}

/// The URDF's links and joints by name, and each link's child joints.
struct UrdfGraph<'a> {
    links: HashMap<&'a str, &'a urdf_rs::Link>,
    joints: HashMap<&'a str, &'a urdf_rs::Joint>,
    children: HashMap<&'a str, Vec<&'a urdf_rs::Joint>>,
}

/// Indexes `robot`: every name once, every joint's links defined, no link the child of two
/// joints.
fn index_urdf<'a>(
    robot: &'a urdf_rs::Robot,
    source_name: &str,
) -> Result<UrdfGraph<'a>, ModelError> {
    let src = || source_name.to_owned();
    let mut links: HashMap<&str, &urdf_rs::Link> = HashMap::new();
    for link in &robot.links {
        if links.insert(link.name.as_str(), link).is_some() {
            return Err(ModelError::NotSerialChain {
                source_name: src(),
                message: format!("link {} is defined twice", link.name),
            });
        }
    }
    let mut joints: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
    let mut parent_of: HashMap<&str, &str> = HashMap::new();
    let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
    for joint in &robot.joints {
        if joints.insert(joint.name.as_str(), joint).is_some() {
            return Err(ModelError::NotSerialChain {
                source_name: src(),
                message: format!("joint {} is defined twice", joint.name),
            });
        }
        for end in [&joint.parent.link, &joint.child.link] {
            if !links.contains_key(end.as_str()) {
                return Err(ModelError::MissingLink {
                    source_name: src(),
                    link: end.clone(),
                    context: format!("joint {} refers to it", joint.name),
                });
            }
        }
        if let Some(other) = parent_of.insert(joint.child.link.as_str(), joint.name.as_str()) {
            return Err(ModelError::NotSerialChain {
                source_name: src(),
                message: format!(
                    "link {} is the child of two joints ({other} and {})",
                    joint.child.link, joint.name
                ),
            });
        }
        children
            .entry(joint.parent.link.as_str())
            .or_default()
            .push(joint);
    }

    Ok(UrdfGraph {
        links,
        joints,
        children,
    })
}

/// The serial chain panda_link0 → panda_joint1 … panda_joint7: its links, the joints'
/// origins, the axis alignments of the link frames and the joint limits.
struct SerialChain<'a> {
    links: Vec<&'a str>,
    origins: [Isometry3<f64>; DOF],
    alignments: [UnitQuaternion<f64>; DOF + 1],
    limits: JointLimits,
}

/// Follows the chain from [`BASE_LINK`] through [`JOINT_NAMES`], checking each joint.
fn follow_chain<'a>(g: &UrdfGraph<'a>, source_name: &str) -> Result<SerialChain<'a>, ModelError> {
    let src = || source_name.to_owned();
    // The chain panda_link0 → panda_joint1 … panda_joint7.
    let mut chain_links: Vec<&str> = vec![BASE_LINK];
    let mut origins = [Isometry3::identity(); DOF];
    let mut alignments = [UnitQuaternion::identity(); DOF + 1];
    let mut limits = JointLimits::panda();
    for (i, name) in JOINT_NAMES.iter().enumerate() {
        let Some(joint) = g.joints.get(name) else {
            return Err(ModelError::MissingJoint {
                source_name: src(),
                joint: (*name).to_owned(),
            });
        };
        if joint.joint_type != urdf_rs::JointType::Revolute {
            return Err(ModelError::WrongJointType {
                source_name: src(),
                joint: joint.name.clone(),
                found: type_name(&joint.joint_type).to_owned(),
            });
        }
        let expected_parent = chain_links[i];
        if joint.parent.link != expected_parent {
            return Err(ModelError::NotSerialChain {
                source_name: src(),
                message: format!(
                    "the parent of {name} is {}, expected {expected_parent} (the chain must be panda_link0 → panda_joint1 → … → panda_joint7)",
                    joint.parent.link
                ),
            });
        }
        if chain_links.contains(&joint.child.link.as_str()) {
            return Err(ModelError::NotSerialChain {
                source_name: src(),
                message: format!("{name} closes a loop back to {}", joint.child.link),
            });
        }
        check_origin(joint, source_name)?;
        let bad_joint = |message: String| ModelError::BadJoint {
            source_name: src(),
            joint: joint.name.clone(),
            message,
        };
        let axis = Vector3::from(joint.axis.xyz.0);
        let norm = axis.norm();
        if !norm.is_finite() || norm < 1e-9 {
            return Err(bad_joint(format!(
                "its <axis> {:?} must be a finite non-zero vector",
                joint.axis.xyz.0
            )));
        }
        let l = &joint.limit;
        if !(l.lower.is_finite() && l.upper.is_finite() && l.lower < l.upper) {
            return Err(bad_joint(format!(
                "its <limit> lower {} / upper {} rad must be finite with lower < upper",
                l.lower, l.upper
            )));
        }
        if !(l.velocity.is_finite() && l.velocity > 0.0) {
            return Err(bad_joint(format!(
                "its <limit> velocity {} rad/s must be finite and positive",
                l.velocity
            )));
        }
        if !(l.effort.is_finite() && l.effort > 0.0) {
            return Err(bad_joint(format!(
                "its <limit> effort {} Nm must be finite and positive",
                l.effort
            )));
        }
        limits.q_min[i] = l.lower;
        limits.q_max[i] = l.upper;
        limits.qd_max[i] = l.velocity;
        limits.tau_max[i] = l.effort;
        origins[i] = pose_of(&joint.origin);
        alignments[i + 1] = axis_alignment(&(axis / norm));
        chain_links.push(joint.child.link.as_str());
    }

    Ok(SerialChain {
        links: chain_links,
        origins,
        alignments,
        limits,
    })
}

/// Where each link hangs (chain index, pose in that chain link's URDF frame).
type Attachments<'a> = HashMap<&'a str, (usize, Isometry3<f64>)>;

/// Lumps every link below a chain link (fixed joints, prismatic fingers) into that link's
/// body; `bodies[k - 1]` is chain link `k`'s.
fn lump_bodies<'a>(
    g: &UrdfGraph<'a>,
    chain_links: &[&'a str],
    source_name: &str,
) -> Result<([Body; DOF], Attachments<'a>), ModelError> {
    let src = || source_name.to_owned();
    // Everything else below the chain links: lumped into the chain link it hangs from.
    let mut visited: HashSet<&str> = chain_links.iter().copied().collect();
    let mut bodies = [Body::ZERO; DOF];
    // (chain index, pose in the chain link's URDF frame) of each attached link.
    let mut attached: Attachments<'a> = HashMap::new();
    for (k, &chain_link) in chain_links.iter().enumerate() {
        let Some(link) = g.links.get(chain_link) else {
            return Err(ModelError::MissingLink {
                source_name: src(),
                link: chain_link.to_owned(),
                context: "it is a link of the arm".to_owned(),
            });
        };
        let mut lumped = body_of(link, source_name)?;
        attached.insert(chain_link, (k, Isometry3::identity()));
        let mut stack: Vec<(&str, Isometry3<f64>)> = vec![(chain_link, Isometry3::identity())];
        while let Some((parent, pose)) = stack.pop() {
            for joint in g.children.get(parent).map(Vec::as_slice).unwrap_or(&[]) {
                if k < DOF && parent == chain_link && joint.name == JOINT_NAMES[k] {
                    continue; // the chain continues here
                }
                match joint.joint_type {
                    urdf_rs::JointType::Fixed | urdf_rs::JointType::Prismatic => {}
                    urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                        return Err(ModelError::NotSerialChain {
                            source_name: src(),
                            message: format!(
                                "joint {} is {} but not one of panda_joint1..7; the model is one 7-joint serial chain (other joints must be fixed, or prismatic fingers)",
                                joint.name,
                                type_name(&joint.joint_type)
                            ),
                        });
                    }
                    _ => {
                        return Err(ModelError::WrongJointType {
                            source_name: src(),
                            joint: joint.name.clone(),
                            found: type_name(&joint.joint_type).to_owned(),
                        });
                    }
                }
                check_origin(joint, source_name)?;
                let child = joint.child.link.as_str();
                if !visited.insert(child) {
                    return Err(ModelError::NotSerialChain {
                        source_name: src(),
                        message: format!("joint {} closes a loop back to {child}", joint.name),
                    });
                }
                let child_pose = pose * pose_of(&joint.origin);
                let Some(child_link) = g.links.get(child) else {
                    return Err(ModelError::MissingLink {
                        source_name: src(),
                        link: child.to_owned(),
                        context: format!("joint {} refers to it", joint.name),
                    });
                };
                lumped =
                    lumped.combine(&body_of(child_link, source_name)?.transformed(&child_pose));
                attached.insert(child, (k, child_pose));
                stack.push((child, child_pose));
            }
        }
        if k > 0 {
            bodies[k - 1] = lumped;
        }
    }

    Ok((bodies, attached))
}

/// The frames' anchor links, rotations and positions in the internal (axis-aligned) link
/// frames.
type FramePlacement = ([usize; 3], [Matrix3<f64>; 3], [Vector3<f64>; 3]);

/// Places the frames of [`FRAME_LINKS`] on the chain.
fn place_frames(
    g: &UrdfGraph<'_>,
    attached: &Attachments<'_>,
    alignments: &[UnitQuaternion<f64>; DOF + 1],
    source_name: &str,
) -> Result<FramePlacement, ModelError> {
    let src = || source_name.to_owned();
    // Frames, re-expressed in the internal (axis-aligned) link frames.
    let mut frame_anchor = [0usize; 3];
    let mut frame_rot = [Matrix3::identity(); 3];
    let mut frame_pos = [Vector3::zeros(); 3];
    for (frame, link) in FRAME_LINKS {
        let Some(&(k, pose)) = attached.get(link) else {
            let context = if g.links.contains_key(link) {
                format!(
                    "it carries the {} frame but is not fixed to the arm below {BASE_LINK}",
                    frame.as_str()
                )
            } else {
                format!("it carries the {} frame", frame.as_str())
            };
            return Err(ModelError::MissingLink {
                source_name: src(),
                link: link.to_owned(),
                context,
            });
        };
        let align = Isometry3::from_parts(Translation3::identity(), alignments[k]);
        let internal = align.inverse() * pose;
        let f = frame_index(frame);
        frame_anchor[f] = k;
        frame_rot[f] = internal.rotation.to_rotation_matrix().into_inner();
        frame_pos[f] = internal.translation.vector;
    }

    Ok((frame_anchor, frame_rot, frame_pos))
}

pub(super) fn read_chain(text: &str, source_name: &str) -> Result<ChainParams, ModelError> {
    let robot = urdf_rs::read_from_string(text).map_err(|e| ModelError::Urdf {
        source_name: source_name.to_owned(),
        message: locate_parse_error(text, &e.to_string()),
    })?;
    let g = index_urdf(&robot, source_name)?;
    let Some(base) = g.links.get(BASE_LINK) else {
        return Err(ModelError::MissingLink {
            source_name: source_name.to_owned(),
            link: BASE_LINK.to_owned(),
            context: "it is the base of the arm".to_owned(),
        });
    };
    body_of(base, source_name)?;

    let SerialChain {
        links: chain_links,
        origins,
        alignments,
        limits,
    } = follow_chain(&g, source_name)?;
    let (mut bodies, attached) = lump_bodies(&g, &chain_links, source_name)?;
    let (frame_anchor, frame_rot, frame_pos) =
        place_frames(&g, &attached, &alignments, source_name)?;

    let mut tree_rot = [Matrix3::identity(); DOF];
    let mut tree_pos = [Vector3::zeros(); DOF];
    for i in 0..DOF {
        let prev = Isometry3::from_parts(Translation3::identity(), alignments[i]);
        let next = Isometry3::from_parts(Translation3::identity(), alignments[i + 1]);
        let t = prev.inverse() * origins[i] * next;
        tree_rot[i] = *Rotation3::from(t.rotation).matrix();
        tree_pos[i] = t.translation.vector;
        let inv = Isometry3::from_parts(Translation3::identity(), alignments[i + 1].inverse());
        bodies[i] = bodies[i].transformed(&inv);
    }

    let link_names = std::array::from_fn(|i| chain_links[i].to_owned());
    Ok(ChainParams {
        tree_rot,
        tree_pos,
        bodies,
        frame_anchor,
        frame_rot,
        frame_pos,
        limits,
        link_names,
    })
}

/// Midpoint of the joint range (rad), used to check the model at build time.
pub(super) fn mid_range(limits: &JointLimits) -> JointVector {
    (limits.q_min + limits.q_max) * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(mass: f64, com: Vector3<f64>) -> Body {
        Body {
            mass,
            com,
            inertia: Matrix3::zeros(),
        }
    }

    #[test]
    fn combination_follows_the_parallel_axis_theorem() {
        // Two 1 kg points 1 m apart on x: 2 kg at the middle, I = 2 · 0.5² about y and z.
        let c = point(1.0, Vector3::new(-0.5, 0.0, 0.0))
            .combine(&point(1.0, Vector3::new(0.5, 0.0, 0.0)));
        assert_eq!(c.mass, 2.0);
        assert!(c.com.norm() < 1e-15);
        let expected = Matrix3::from_diagonal(&Vector3::new(0.0, 0.5, 0.5));
        assert!((c.inertia - expected).abs().max() < 1e-15);
    }

    #[test]
    fn massless_bodies_add_only_rotational_inertia() {
        let mut a = point(0.0, Vector3::new(1.0, 2.0, 3.0));
        a.inertia = Matrix3::identity();
        let c = a.combine(&a);
        assert_eq!(c.mass, 0.0);
        assert_eq!(c.inertia, Matrix3::identity() * 2.0);
    }

    #[test]
    fn transformed_body_rotates_its_inertia_and_moves_its_centre() {
        let mut b = point(2.0, Vector3::new(1.0, 0.0, 0.0));
        b.inertia = Matrix3::from_diagonal(&Vector3::new(1.0, 2.0, 3.0));
        let t = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 1.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
        );
        let moved = b.transformed(&t);
        assert!((moved.com - Vector3::new(0.0, 1.0, 1.0)).norm() < 1e-15);
        let expected = Matrix3::from_diagonal(&Vector3::new(2.0, 1.0, 3.0));
        assert!((moved.inertia - expected).abs().max() < 1e-15);
    }

    #[test]
    fn axis_alignment_maps_z_onto_the_axis() {
        for axis in [
            Vector3::z(),
            -Vector3::z(),
            Vector3::x(),
            Vector3::new(0.0, -0.6, 0.8),
        ] {
            let a = axis_alignment(&axis);
            assert!((a * Vector3::z() - axis).norm() < 1e-15, "{axis:?}");
        }
    }
}
