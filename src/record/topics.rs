//! The recording's topics: Foxglove's well-known schemas (JSON Schema encoding, JSON
//! messages, so Foxglove's 3D, Image and Plot panels show them as they are) and plain
//! JSON time series (PlotJuggler plots any of their numeric fields).
//!
//! [`TopicWriter`] turns the stages' plain data into messages; the caller decides the
//! rates (see the module doc of [`super`] for the table). All poses are in the frame
//! `base` (the robot's base frame); times are UNIX nanoseconds.

use std::collections::BTreeMap;
use std::io::Write;

use nalgebra::{Isometry3, Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde_json::{Value, json};

use super::live::LiveServer;
use super::mcap::{McapError, McapWriter};
use crate::control::stats::unit_quaternion_xyzw;
use crate::control::{LoopMode, LoopStats};
use crate::gripper::GripperState;
use crate::model::{Frame, JointVector, PandaModel};
use crate::object::ObjectClass;
use crate::vision::Detection;
use crate::vision::config::CameraConfig;
use crate::vision::frame::ImageFrame;

/// Frame transforms: the arm's link frames, hand, TCP and its target, the cameras.
pub const TF: &str = "/tf";
/// Measured and desired TCP pose, and their distance.
pub const ARM_TCP: &str = "/arm/tcp";
/// Joint positions, velocities and commanded torques.
pub const ARM_JOINTS: &str = "/arm/joints";
/// The 1 kHz loop's latency, misses and mode.
pub const CONTROL_LOOP: &str = "/control/loop";
/// The arm's capsules (locked to the link frames of [`TF`]).
pub const SCENE_ARM: &str = "/scene/arm";
/// Camera frustums.
pub const SCENE_CAMERAS: &str = "/scene/cameras";
/// Object estimates, their covariance ellipsoids and 1 s predictions.
pub const SCENE_OBJECTS: &str = "/scene/objects";
/// The meeting point, the trail of set-points sent and the planned path ahead.
pub const SCENE_PLAN: &str = "/scene/plan";
/// `/scene/plan`'s meeting point (magenta).
pub const MEETING_COLOUR: [f64; 4] = [1.0, 0.2, 0.8, 0.9];
/// `/scene/plan`'s trail of the set-points sent in the last 3 s (yellow).
pub const TRAIL_COLOUR: [f64; 4] = [1.0, 0.85, 0.1, 0.9];
/// `/scene/plan`'s planned path of the current motion, start to goal (green).
pub const PATH_COLOUR: [f64; 4] = [0.2, 1.0, 0.35, 0.9];
/// Innovations of the trackers (measurement − prediction).
pub const TRACKER_INNOVATION: &str = "/tracker/innovation";
/// The hand's opening.
pub const GRIPPER: &str = "/gripper/state";
/// Task steps and pipeline events.
pub const TASK_EVENTS: &str = "/task/events";

/// `/camera/<name>/image` (foxglove.CompressedImage, JPEG).
pub fn image_topic(camera: &str) -> String {
    format!("/camera/{camera}/image")
}
/// `/camera/<name>/annotations` (foxglove.ImageAnnotations: boxes and class labels).
pub fn annotations_topic(camera: &str) -> String {
    format!("/camera/{camera}/annotations")
}
/// `/camera/<name>/calibration` (foxglove.CameraCalibration).
pub fn calibration_topic(camera: &str) -> String {
    format!("/camera/{camera}/calibration")
}
/// The frame id of a camera (x right, y down, z forward: the optical frame).
pub fn camera_frame(camera: &str) -> String {
    format!("camera_{camera}")
}

/// The base frame every pose is given in.
pub const BASE_FRAME: &str = "base";

/// Link frame names of [`TF`], `panda_link0` … `panda_link7`.
pub const LINK_FRAMES: [&str; 8] = [
    "panda_link0",
    "panda_link1",
    "panda_link2",
    "panda_link3",
    "panda_link4",
    "panda_link5",
    "panda_link6",
    "panda_link7",
];

/// The arm's capsules in their own frames `(frame, centre, axis 0/1/2, radius, length)`:
/// franka_description's self-collision model (the table of `crate::sim::occlusion`).
const CAPSULES: [(&str, [f64; 3], usize, f64, f64); 11] = [
    ("panda_link0", [-0.075, 0.0, 0.06], 0, 0.06, 0.03),
    ("panda_link1", [0.0, 0.0, -0.1915], 2, 0.06, 0.283),
    ("panda_link2", [0.0, 0.0, 0.0], 2, 0.06, 0.12),
    ("panda_link3", [0.0, 0.0, -0.145], 2, 0.06, 0.15),
    ("panda_link4", [0.0, 0.0, 0.0], 2, 0.06, 0.12),
    ("panda_link5", [0.0, 0.0, -0.26], 2, 0.06, 0.10),
    ("panda_link5", [0.0, 0.08, -0.13], 2, 0.025, 0.14),
    ("panda_link6", [0.0, 0.0, -0.03], 2, 0.05, 0.08),
    ("panda_link7", [0.0, 0.0, 0.01], 2, 0.04, 0.14),
    ("panda_hand", [0.0, 0.0, 0.04], 1, 0.04, 0.10),
    ("panda_hand", [0.0, 0.0, 0.10], 1, 0.02, 0.10),
];

fn time(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

fn vec3(v: &Vector3<f64>) -> Value {
    json!({"x": v.x, "y": v.y, "z": v.z})
}

fn quat(q: &UnitQuaternion<f64>) -> Value {
    json!({"x": q.i, "y": q.j, "z": q.k, "w": q.w})
}

fn pose(p: &Vector3<f64>, q: &UnitQuaternion<f64>) -> Value {
    json!({"position": vec3(p), "orientation": quat(q)})
}

fn colour(c: [f64; 4]) -> Value {
    json!({"r": c[0], "g": c[1], "b": c[2], "a": c[3]})
}

fn class_colour(class: ObjectClass, alpha: f64) -> [f64; 4] {
    let [r, g, b] = class.typical_colour();
    [r as f64, g as f64, b as f64, alpha]
}

/// Base64 (RFC 4648, with padding): how JSON carries the `bytes` fields of Foxglove's schemas.
pub fn base64(bytes: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            chunk.get(1).copied().unwrap_or(0),
            chunk.get(2).copied().unwrap_or(0),
        ];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(ALPHABET[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// A scene entity with every primitive list present (Foxglove's schema lists them all).
fn entity(ns: u64, id: &str, frame: &str, lifetime_ns: u64, locked: bool) -> Value {
    json!({
        "timestamp": time(ns), "frame_id": frame, "id": id,
        "lifetime": time(lifetime_ns), "frame_locked": locked, "metadata": [],
        "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": [],
        "triangles": [], "texts": [], "models": []
    })
}

fn push(e: &mut Value, list: &str, item: Value) {
    if let Some(a) = e.get_mut(list).and_then(Value::as_array_mut) {
        a.push(item);
    }
}

fn scene(entities: Vec<Value>) -> Value {
    json!({"deletions": [], "entities": entities})
}

fn line_strip(points: &[Vector3<f64>], thickness: f64, c: [f64; 4], kind: u8) -> Value {
    json!({
        "type": kind, "pose": pose(&Vector3::zeros(), &UnitQuaternion::identity()),
        "thickness": thickness, "scale_invariant": false,
        "points": points.iter().map(vec3).collect::<Vec<_>>(),
        "color": colour(c), "colors": [], "indices": []
    })
}

fn sphere(at: &Vector3<f64>, size: [f64; 3], c: [f64; 4]) -> Value {
    json!({
        "pose": pose(at, &UnitQuaternion::identity()),
        "size": {"x": size[0], "y": size[1], "z": size[2]}, "color": colour(c)
    })
}

fn text(at: &Vector3<f64>, label: &str, c: [f64; 4]) -> Value {
    json!({
        "pose": pose(at, &UnitQuaternion::identity()), "billboard": true,
        "font_size": 14.0, "scale_invariant": true, "color": colour(c), "text": label
    })
}

/// The 3σ ellipsoid of the covariance `c` (m²): its orientation (principal axes as the
/// rotation's columns) and its full axis lengths, 2 × 3σ along each principal axis.
pub fn ellipsoid(c: &Matrix3<f64>) -> (UnitQuaternion<f64>, [f64; 3]) {
    let symmetric = (c + c.transpose()) * 0.5;
    if !symmetric.iter().all(|v| v.is_finite()) {
        return (UnitQuaternion::identity(), [0.0; 3]);
    }
    let eigen = symmetric.symmetric_eigen();
    let mut axes = eigen.eigenvectors;
    if axes.determinant() < 0.0 {
        axes.set_column(2, &(-axes.column(2)));
    }
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(axes));
    let size = [0, 1, 2].map(|k| 6.0 * eigen.eigenvalues[k].max(0.0).sqrt());
    (rotation, size)
}

/// What the recording shows of one tracked object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectView {
    /// The class.
    pub class: ObjectClass,
    /// Position (m, base frame).
    pub position: Vector3<f64>,
    /// Velocity (m/s).
    pub velocity: Vector3<f64>,
    /// The tracker's prediction 1 s ahead, if it has one.
    pub predicted: Option<Vector3<f64>>,
    /// The covariance of the position (m², base frame), if known: the ellipsoid's half
    /// axes are 3 standard deviations along its principal axes.
    pub covariance: Option<Matrix3<f64>>,
    /// Where [`covariance`](Self::covariance) comes from: `tracker` (the filter's own) or
    /// `innovations` (the spread of its innovations, for filters without one).
    pub covariance_source: &'static str,
    /// Whether this is the planner's target.
    pub target: bool,
    /// The object's true position (simulations only).
    pub truth: Option<Vector3<f64>>,
}

/// The JSON Schema (draft 2020-12 subset) of each Foxglove message we write. Foxglove
/// recognizes the schema *name*; the schema text declares the fields and marks the
/// base64-encoded `bytes` fields (`contentEncoding`), as Foxglove's own schemas do.
fn schema_text(name: &str) -> Value {
    let time = json!({"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}});
    let obj = |props: Value| json!({"type": "object", "properties": props});
    let arr = |items: Value| json!({"type": "array", "items": items});
    let num = json!({"type": "number"});
    let vec3 = obj(json!({"x": num, "y": num, "z": num}));
    let quat = obj(json!({"x": num, "y": num, "z": num, "w": num}));
    let pose = obj(json!({"position": vec3, "orientation": quat}));
    let colour = obj(json!({"r": num, "g": num, "b": num, "a": num}));
    let point2 = obj(json!({"x": num, "y": num}));
    let string = json!({"type": "string"});
    let body = match name {
        "foxglove.FrameTransforms" => json!({"transforms": arr(obj(json!({
            "timestamp": time, "parent_frame_id": string, "child_frame_id": string,
            "translation": vec3, "rotation": quat})))}),
        "foxglove.SceneUpdate" => {
            let size = vec3.clone();
            let prim = obj(json!({"pose": pose, "size": size, "color": colour}));
            let line = obj(
                json!({"type": {"type": "integer"}, "pose": pose, "thickness": num,
                "scale_invariant": {"type": "boolean"}, "points": arr(vec3.clone()),
                "color": colour, "colors": arr(colour.clone()), "indices": arr(json!({"type": "integer"}))}),
            );
            let text = obj(
                json!({"pose": pose, "billboard": {"type": "boolean"}, "font_size": num,
                "scale_invariant": {"type": "boolean"}, "color": colour, "text": string}),
            );
            let cylinder = obj(json!({"pose": pose, "size": vec3, "bottom_scale": num,
                "top_scale": num, "color": colour}));
            json!({
                "deletions": arr(obj(json!({"timestamp": time, "type": {"type": "integer"}, "id": string}))),
                "entities": arr(obj(json!({
                    "timestamp": time, "frame_id": string, "id": string, "lifetime": time,
                    "frame_locked": {"type": "boolean"}, "metadata": arr(obj(json!({"key": string, "value": string}))),
                    "arrows": arr(obj(json!({}))), "cubes": arr(prim.clone()), "spheres": arr(prim),
                    "cylinders": arr(cylinder), "lines": arr(line), "triangles": arr(obj(json!({}))),
                    "texts": arr(text), "models": arr(obj(json!({})))})))
            })
        }
        "foxglove.CompressedImage" => json!({
            "timestamp": time, "frame_id": string,
            "data": {"type": "string", "contentEncoding": "base64"}, "format": string}),
        "foxglove.ImageAnnotations" => json!({
            "circles": arr(obj(json!({}))),
            "points": arr(obj(json!({"timestamp": time, "type": {"type": "integer"},
                "points": arr(point2.clone()), "outline_color": colour,
                "outline_colors": arr(colour.clone()), "fill_color": colour, "thickness": num}))),
            "texts": arr(obj(json!({"timestamp": time, "position": point2, "text": string,
                "font_size": num, "text_color": colour, "background_color": colour})))}),
        "foxglove.CameraCalibration" => json!({
            "timestamp": time, "frame_id": string, "width": {"type": "integer"},
            "height": {"type": "integer"}, "distortion_model": string, "D": arr(num.clone()),
            "K": arr(num.clone()), "R": arr(num.clone()), "P": arr(num)}),
        _ => json!({}),
    };
    json!({"title": name, "type": "object", "properties": body})
}

/// Writes the topics of a recording into an MCAP file; channels are created at their
/// first message.
pub struct TopicWriter<W: Write> {
    mcap: Option<McapWriter<W>>,
    live: Option<LiveServer>,
    schemas: BTreeMap<String, u16>,
    /// Per topic: its MCAP channel id and its live channel id.
    channels: BTreeMap<String, (u16, u32)>,
    capsules: Vec<Capsule>,
    messages: u64,
}

/// An arm capsule drawn as a cylinder and two end spheres in its frame.
#[derive(Debug, Clone)]
struct Capsule {
    frame: &'static str,
    centre: Vector3<f64>,
    rotation: UnitQuaternion<f64>,
    radius: f64,
    length: f64,
    half: Vector3<f64>,
}

impl<W: Write> TopicWriter<W> {
    /// Starts the file.
    pub fn new(out: W) -> Result<Self, McapError> {
        Self::with_outputs(Some(out), None)
    }

    /// Writes to the MCAP file `out` and/or serves the messages live on `live`.
    pub fn with_outputs(out: Option<W>, live: Option<LiveServer>) -> Result<Self, McapError> {
        let capsules = CAPSULES
            .iter()
            .map(|&(frame, c, axis, radius, length)| {
                let mut half = Vector3::zeros();
                half[axis] = length / 2.0;
                // Foxglove's cylinder runs along its z axis.
                let rotation = match axis {
                    0 => UnitQuaternion::from_axis_angle(
                        &Vector3::y_axis(),
                        std::f64::consts::FRAC_PI_2,
                    ),
                    1 => UnitQuaternion::from_axis_angle(
                        &Vector3::x_axis(),
                        std::f64::consts::FRAC_PI_2,
                    ),
                    _ => UnitQuaternion::identity(),
                };
                Capsule {
                    frame,
                    centre: Vector3::from(c),
                    rotation,
                    radius,
                    length,
                    half,
                }
            })
            .collect();
        let library = concat!("graspd ", env!("CARGO_PKG_VERSION"));
        Ok(TopicWriter {
            mcap: out.map(|o| McapWriter::new(o, library)).transpose()?,
            live,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            capsules,
            messages: 0,
        })
    }

    /// Messages written so far.
    pub fn message_count(&self) -> u64 {
        self.messages
    }

    /// Whether anything takes the messages: a file, or a connected live viewer (the
    /// recorder skips encoding images and frames for nobody).
    pub fn is_listened(&self) -> bool {
        self.mcap.is_some() || self.live.as_ref().is_some_and(|l| l.clients() > 0)
    }

    /// The live server, if one serves.
    pub fn live(&self) -> Option<&LiveServer> {
        self.live.as_ref()
    }

    /// Writes `message` on `topic` with schema `schema` (a Foxglove name, or a plain
    /// JSON series `graspd.<something>` with an open schema).
    pub fn write_json(
        &mut self,
        topic: &str,
        schema: &str,
        ns: u64,
        message: &Value,
    ) -> Result<(), McapError> {
        let (channel, live_id) = match self.channels.get(topic) {
            Some(&c) => c,
            None => {
                let text = schema_text(schema).to_string();
                let schema_id = match (self.schemas.get(schema), self.mcap.as_mut()) {
                    (Some(&s), _) => s,
                    (None, Some(mcap)) => {
                        let s = mcap.add_schema(schema, "jsonschema", text.as_bytes())?;
                        self.schemas.insert(schema.to_string(), s);
                        s
                    }
                    (None, None) => 0,
                };
                let c = match self.mcap.as_mut() {
                    Some(mcap) => mcap.add_channel(schema_id, topic, "json")?,
                    None => 0,
                };
                let live_id = self.channels.len() as u32 + 1;
                if let Some(live) = &self.live {
                    live.advertise(live_id, topic, schema, &text);
                }
                self.channels.insert(topic.to_string(), (c, live_id));
                (c, live_id)
            }
        };
        let bytes = serde_json::to_vec(message).unwrap_or_default();
        self.messages += 1;
        if let Some(live) = &self.live {
            live.publish(live_id, ns, &bytes);
        }
        match self.mcap.as_mut() {
            Some(mcap) => mcap.write(channel, ns, &bytes),
            None => Ok(()),
        }
    }

    /// [`TF`] of the arm at `stats`: link frames from `model`, hand, TCP, target.
    pub fn arm_frames(
        &mut self,
        ns: u64,
        stats: &LoopStats,
        model: &PandaModel,
    ) -> Result<(), McapError> {
        let q = JointVector::from(stats.q);
        let links = model.link_poses(&q);
        let hand = model.pose(&q, Frame::Hand);
        let tcp = model.pose(&q, Frame::Tcp);
        let target = Isometry3::from_parts(
            Vector3::from(stats.target_position).into(),
            unit_quaternion_xyzw(stats.target_orientation),
        );
        let tf = |parent: &str, child: &str, iso: &Isometry3<f64>| {
            json!({
                "timestamp": time(ns), "parent_frame_id": parent, "child_frame_id": child,
                "translation": vec3(&iso.translation.vector), "rotation": quat(&iso.rotation)
            })
        };
        let mut transforms: Vec<Value> = LINK_FRAMES
            .iter()
            .zip(links.iter())
            .map(|(name, iso)| tf(BASE_FRAME, name, iso))
            .collect();
        transforms.push(tf(BASE_FRAME, "panda_hand", &hand));
        transforms.push(tf(BASE_FRAME, "tcp", &tcp));
        transforms.push(tf(BASE_FRAME, "tcp_target", &target));
        self.write_json(
            TF,
            "foxglove.FrameTransforms",
            ns,
            &json!({"transforms": transforms}),
        )
    }

    /// [`ARM_TCP`] (measured and desired TCP pose) and [`ARM_JOINTS`] at `stats`.
    pub fn arm_state(&mut self, ns: u64, stats: &LoopStats) -> Result<(), McapError> {
        let measured = Vector3::from(stats.position);
        let desired = Vector3::from(stats.target_position);
        let pose_fields = |p: &Vector3<f64>, o: [f64; 4]| json!({"x": p.x, "y": p.y, "z": p.z, "qx": o[0], "qy": o[1], "qz": o[2], "qw": o[3]});
        self.write_json(
            ARM_TCP,
            "graspd.ArmTcp",
            ns,
            &json!({
                "timestamp": time(ns),
                "robot_time_s": stats.time_s,
                "measured": pose_fields(&measured, stats.orientation),
                "desired": pose_fields(&desired, stats.target_orientation),
                "position_error_m": stats.position_error_m,
                "orientation_error_rad": stats.orientation_error_rad,
            }),
        )?;
        self.write_json(
            ARM_JOINTS,
            "graspd.ArmJoints",
            ns,
            &json!({
                "timestamp": time(ns),
                "position_rad": stats.q, "velocity_rad_s": stats.dq, "torque_nm": stats.tau,
            }),
        )
    }

    /// [`CONTROL_LOOP`]: latency percentiles (refreshed by the loop every 100 ticks), misses, mode.
    pub fn loop_stats(&mut self, ns: u64, s: &LoopStats) -> Result<(), McapError> {
        let mode = match s.mode {
            LoopMode::Starting => "starting",
            LoopMode::Tracking => "tracking",
            LoopMode::Resting => "resting",
            LoopMode::Holding => "holding",
            LoopMode::Faulted => "faulted",
            LoopMode::Stopped => "stopped",
        };
        self.write_json(
            CONTROL_LOOP,
            "graspd.ControlLoop",
            ns,
            &json!({
                "timestamp": time(ns), "ticks": s.ticks, "deadline_misses": s.deadline_misses,
                "max_consecutive_misses": s.max_consecutive_misses, "host_stalls": s.host_stalls,
                "driver_errors": s.driver_errors,
                "latency_p50_us": s.latency.p50_us, "latency_p99_us": s.latency.p99_us,
                "latency_max_us": s.latency.max_us, "compute_p50_us": s.compute.p50_us,
                "compute_p99_us": s.compute.p99_us, "mode": mode,
                "rest_reason": s.rest_reason.map(|r| format!("{r:?}")),
            }),
        )
    }

    /// [`SCENE_ARM`]: the arm's capsules, locked to their link frames (a 2 s lifetime:
    /// write it at 1 Hz).
    pub fn arm_scene(&mut self, ns: u64) -> Result<(), McapError> {
        let grey = [0.75, 0.75, 0.78, 0.6];
        let mut entities = Vec::new();
        for (k, c) in self.capsules.iter().enumerate() {
            let mut e = entity(ns, &format!("capsule{k}"), c.frame, 2_000_000_000, true);
            let d = 2.0 * c.radius;
            push(
                &mut e,
                "cylinders",
                json!({"pose": pose(&c.centre, &c.rotation),
                       "size": {"x": d, "y": d, "z": c.length}, "bottom_scale": 1.0,
                       "top_scale": 1.0, "color": colour(grey)}),
            );
            for end in [c.centre - c.half, c.centre + c.half] {
                push(&mut e, "spheres", sphere(&end, [d, d, d], grey));
            }
            entities.push(e);
        }
        self.write_json(SCENE_ARM, "foxglove.SceneUpdate", ns, &scene(entities))
    }

    /// The cameras: their frames in [`TF`], [`calibration_topic`] and the frustums of
    /// [`SCENE_CAMERAS`] (to 0.3 m).
    pub fn cameras(&mut self, ns: u64, cameras: &[CameraConfig]) -> Result<(), McapError> {
        let mut transforms = Vec::new();
        let mut entities = Vec::new();
        for c in cameras {
            let frame = camera_frame(&c.name);
            let q = unit_quaternion_xyzw(c.orientation);
            let p = Vector3::from(c.position);
            transforms.push(json!({
                "timestamp": time(ns), "parent_frame_id": BASE_FRAME, "child_frame_id": frame,
                "translation": vec3(&p), "rotation": quat(&q)
            }));
            let k = [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0];
            let p_matrix = [
                c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
            ];
            self.write_json(
                &calibration_topic(&c.name),
                "foxglove.CameraCalibration",
                ns,
                &json!({
                    "timestamp": time(ns), "frame_id": frame, "width": c.width,
                    "height": c.height, "distortion_model": "plumb_bob",
                    "D": c.distortion, "K": k, "R": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                    "P": p_matrix,
                }),
            )?;
            let depth = 0.3;
            let corner = |u: f64, v: f64| {
                Vector3::new((u - c.cx) / c.fx * depth, (v - c.cy) / c.fy * depth, depth)
            };
            let (w, h) = (c.width as f64, c.height as f64);
            let corners = [
                corner(0.0, 0.0),
                corner(w, 0.0),
                corner(w, h),
                corner(0.0, h),
            ];
            let o = Vector3::zeros();
            let mut list = Vec::new();
            for k in 0..4 {
                list.extend_from_slice(&[o, corners[k], corners[k], corners[(k + 1) % 4]]);
            }
            let mut e = entity(ns, &frame, &frame, 2_000_000_000, true);
            push(
                &mut e,
                "lines",
                line_strip(&list, 0.005, [0.2, 0.8, 1.0, 1.0], 2),
            );
            push(&mut e, "texts", text(&o, &c.name, [1.0, 1.0, 1.0, 1.0]));
            entities.push(e);
        }
        self.write_json(
            TF,
            "foxglove.FrameTransforms",
            ns,
            &json!({"transforms": transforms}),
        )?;
        self.write_json(SCENE_CAMERAS, "foxglove.SceneUpdate", ns, &scene(entities))
    }

    /// [`image_topic`]: one frame as JPEG ([`JPEG_QUALITY`]). A frame whose buffer does
    /// not match its size is skipped (`Ok(false)`).
    pub fn image(&mut self, ns: u64, frame: &ImageFrame) -> Result<bool, McapError> {
        let Some(jpeg) = encode_jpeg(frame) else {
            return Ok(false);
        };
        self.write_json(
            &image_topic(&frame.camera),
            "foxglove.CompressedImage",
            ns,
            &json!({
                "timestamp": time(ns), "frame_id": camera_frame(&frame.camera),
                "data": base64(&jpeg), "format": "jpeg"
            }),
        )?;
        Ok(true)
    }

    /// [`annotations_topic`]: the detector's boxes with class and score.
    pub fn detections(
        &mut self,
        ns: u64,
        camera: &str,
        detections: &[Detection],
    ) -> Result<(), McapError> {
        let mut points = Vec::new();
        let mut texts = Vec::new();
        for d in detections {
            let c = ObjectClass::ALL
                .iter()
                .find(|c| c.name() == d.class)
                .map_or([1.0, 1.0, 0.0, 1.0], |c| class_colour(*c, 1.0));
            let b = &d.bbox;
            let corners = [
                (b.xmin, b.ymin),
                (b.xmax, b.ymin),
                (b.xmax, b.ymax),
                (b.xmin, b.ymax),
            ];
            points.push(json!({
                "timestamp": time(ns), "type": 2,
                "points": corners.iter().map(|(x, y)| json!({"x": x, "y": y})).collect::<Vec<_>>(),
                "outline_color": colour(c), "outline_colors": [],
                "fill_color": colour([0.0, 0.0, 0.0, 0.0]), "thickness": 2.0
            }));
            texts.push(json!({
                "timestamp": time(ns), "position": {"x": b.xmin, "y": (b.ymin - 4.0).max(0.0)},
                "text": format!("{} {:.2}", d.class, d.score), "font_size": 14.0,
                "text_color": colour(c), "background_color": colour([0.0, 0.0, 0.0, 0.6])
            }));
        }
        self.write_json(
            &annotations_topic(camera),
            "foxglove.ImageAnnotations",
            ns,
            &json!({"circles": [], "points": points, "texts": texts}),
        )
    }

    /// [`SCENE_OBJECTS`]: per object its estimate, its 3σ ellipsoid and its 1 s
    /// prediction (lifetime 0.5 s: a lost object disappears).
    pub fn objects(&mut self, ns: u64, objects: &[ObjectView]) -> Result<(), McapError> {
        let mut entities = Vec::new();
        for o in objects {
            let name = o.class.name();
            let mut e = entity(ns, name, BASE_FRAME, 500_000_000, false);
            push(
                &mut e,
                "spheres",
                sphere(
                    &o.position,
                    o.class.typical_size(),
                    class_colour(o.class, 0.9),
                ),
            );
            if let Some(c) = o.covariance {
                let (rotation, axes) = ellipsoid(&c);
                push(
                    &mut e,
                    "spheres",
                    json!({
                        "pose": pose(&o.position, &rotation),
                        "size": {"x": axes[0], "y": axes[1], "z": axes[2]},
                        "color": colour(class_colour(o.class, 0.25))
                    }),
                );
                let rows: Vec<f64> = (0..9).map(|k| c[(k / 3, k % 3)]).collect();
                let value = serde_json::to_string(&rows).unwrap_or_default();
                push(
                    &mut e,
                    "metadata",
                    json!({"key": "covariance_m2", "value": value}),
                );
                push(
                    &mut e,
                    "metadata",
                    json!({"key": "covariance_source", "value": o.covariance_source}),
                );
            }
            if let Some(t) = o.truth {
                push(
                    &mut e,
                    "spheres",
                    sphere(&t, o.class.typical_size(), [1.0, 1.0, 1.0, 0.3]),
                );
            }
            if let Some(p) = o.predicted {
                push(
                    &mut e,
                    "spheres",
                    sphere(&p, [0.02, 0.02, 0.02], [1.0, 1.0, 1.0, 0.8]),
                );
                push(
                    &mut e,
                    "lines",
                    line_strip(&[o.position, p], 0.004, [1.0, 1.0, 1.0, 0.8], 0),
                );
            }
            let label = format!(
                "{name}{} {:.2} m/s",
                if o.target { " (target)" } else { "" },
                o.velocity.norm()
            );
            push(
                &mut e,
                "texts",
                text(
                    &(o.position + Vector3::new(0.0, 0.0, 0.08)),
                    &label,
                    [1.0, 1.0, 1.0, 1.0],
                ),
            );
            entities.push(e);
        }
        self.write_json(SCENE_OBJECTS, "foxglove.SceneUpdate", ns, &scene(entities))
    }

    /// [`TRACKER_INNOVATION`]: measurement − the tracker's prediction at its capture time.
    pub fn innovation(
        &mut self,
        ns: u64,
        class: ObjectClass,
        innovation: &Vector3<f64>,
    ) -> Result<(), McapError> {
        self.write_json(
            TRACKER_INNOVATION,
            "graspd.TrackerInnovation",
            ns,
            &json!({"timestamp": time(ns), "class": class.name(), "x": innovation.x,
                    "y": innovation.y, "z": innovation.z, "norm_m": innovation.norm()}),
        )
    }

    /// [`GRIPPER`].
    pub fn gripper(&mut self, ns: u64, g: &GripperState) -> Result<(), McapError> {
        self.write_json(
            GRIPPER,
            "graspd.Gripper",
            ns,
            &json!({"timestamp": time(ns), "opening": g.opening, "moving": g.moving, "holding": g.holding}),
        )
    }

    /// [`SCENE_PLAN`]: the meeting point (if planned) and the trail of set-points sent
    /// (entity `plan`), and the planned path of the motion being streamed, from its start
    /// to its goal (entity `planned_path`, metadata `start_s` and `duration_s`: the
    /// motion's planner time and length, s).
    pub fn plan(
        &mut self,
        ns: u64,
        meeting: Option<Vector3<f64>>,
        trail: &[Vector3<f64>],
        path: &super::PlannedPath,
    ) -> Result<(), McapError> {
        let mut e = entity(ns, "plan", BASE_FRAME, 500_000_000, false);
        if let Some(m) = meeting {
            push(
                &mut e,
                "cubes",
                json!({"pose": pose(&m, &UnitQuaternion::identity()),
                       "size": {"x": 0.03, "y": 0.03, "z": 0.03}, "color": colour(MEETING_COLOUR)}),
            );
            push(
                &mut e,
                "texts",
                text(
                    &(m + Vector3::new(0.0, 0.0, 0.05)),
                    "meeting point",
                    MEETING_COLOUR,
                ),
            );
        }
        if trail.len() >= 2 {
            push(&mut e, "lines", line_strip(trail, 0.006, TRAIL_COLOUR, 0));
        }
        let mut entities = vec![e];
        if path.points.len() >= 2 {
            let mut e = entity(ns, "planned_path", BASE_FRAME, 500_000_000, false);
            for (key, v) in [("start_s", path.start_s), ("duration_s", path.duration_s)] {
                push(
                    &mut e,
                    "metadata",
                    json!({"key": key, "value": v.to_string()}),
                );
            }
            push(
                &mut e,
                "lines",
                line_strip(&path.points, 0.004, PATH_COLOUR, 0),
            );
            if let Some(goal) = path.points.last() {
                push(
                    &mut e,
                    "spheres",
                    sphere(goal, [0.02, 0.02, 0.02], PATH_COLOUR),
                );
            }
            entities.push(e);
        }
        self.write_json(SCENE_PLAN, "foxglove.SceneUpdate", ns, &scene(entities))
    }

    /// [`TASK_EVENTS`]: one task step change or pipeline event.
    pub fn event(
        &mut self,
        ns: u64,
        stage: &str,
        kind: &str,
        message: &str,
    ) -> Result<(), McapError> {
        self.write_json(
            TASK_EVENTS,
            "graspd.TaskEvent",
            ns,
            &json!({"timestamp": time(ns), "stage": stage, "kind": kind, "message": message}),
        )
    }

    /// Writes the MCAP file's summary and footer (the file's writer back, if there is a file).
    pub fn finish(self) -> Result<Option<W>, McapError> {
        self.mcap.map(McapWriter::finish).transpose()
    }
}

/// JPEG quality of recorded images (the sim's renders and webcam frames carry sensor
/// noise, which PNG cannot compress: ~0.6 MB a 640×480 frame against ~60 kB as JPEG).
pub const JPEG_QUALITY: u8 = 80;

/// JPEG bytes of an RGB8 frame; `None` when the buffer does not match the size or the
/// size exceeds JPEG's 65535 px.
pub fn encode_jpeg(frame: &ImageFrame) -> Option<Vec<u8>> {
    if !frame.is_consistent() || frame.width == 0 || frame.height == 0 {
        return None;
    }
    let w = u16::try_from(frame.width).ok()?;
    let h = u16::try_from(frame.height).ok()?;
    let mut bytes = Vec::with_capacity(frame.data.len() / 10);
    jpeg_encoder::Encoder::new(&mut bytes, JPEG_QUALITY)
        .encode(&frame.data, w, h, jpeg_encoder::ColorType::Rgb)
        .ok()?;
    Some(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc_4648_test_vectors() {
        for (input, out) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(input.as_bytes()), out, "{input}");
        }
    }

    #[test]
    fn the_recorded_ellipsoid_is_three_sigma_of_the_covariance_and_the_matrix_is_recorded() {
        let r0 = Rotation3::from_euler_angles(0.3, -0.2, 1.1);
        let d = Matrix3::from_diagonal(&Vector3::new(1e-4, 4e-4, 9e-6));
        let c = r0.matrix() * d * r0.matrix().transpose();
        let view = |covariance: Matrix3<f64>| ObjectView {
            class: ObjectClass::Orange,
            position: Vector3::new(0.4, 0.1, 0.05),
            velocity: Vector3::zeros(),
            predicted: None,
            covariance: Some(covariance),
            covariance_source: "tracker",
            target: true,
            truth: None,
        };
        let mut w = TopicWriter::new(Vec::new()).expect("writer");
        w.objects(1_000, &[view(c)]).expect("objects");
        w.objects(2_000, &[view(c * 4.0)]).expect("objects");
        let bytes = w.finish().expect("finish").expect("file");
        let read = super::super::summarize(bytes.as_slice(), SCENE_OBJECTS).expect("read");
        let mut sizes = Vec::new();
        for (_, text) in &read.events {
            let m: Value = serde_json::from_str(text).expect("JSON");
            let e = &m["entities"][0];
            let s = &e["spheres"][1];
            let f = |v: &Value, k: &str| v[k].as_f64().expect(k);
            let o = &s["pose"]["orientation"];
            let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                f(o, "w"),
                f(o, "x"),
                f(o, "y"),
                f(o, "z"),
            ));
            let size = Vector3::new(f(&s["size"], "x"), f(&s["size"], "y"), f(&s["size"], "z"));
            // Back from the drawn ellipsoid: R diag((size / 6)²) Rᵀ.
            let sigma = size / 6.0;
            let back = q.to_rotation_matrix().matrix()
                * Matrix3::from_diagonal(&sigma.component_mul(&sigma))
                * q.to_rotation_matrix().matrix().transpose();
            let meta = e["metadata"].as_array().expect("metadata");
            let value = |key: &str| {
                meta.iter()
                    .find(|kv| kv["key"] == key)
                    .and_then(|kv| kv["value"].as_str())
                    .expect(key)
                    .to_string()
            };
            let rows: Vec<f64> = serde_json::from_str(&value("covariance_m2")).expect("rows");
            let recorded = Matrix3::from_row_slice(&rows);
            assert!((back - recorded).norm() < 1e-12, "{back} vs {recorded}");
            assert_eq!(value("covariance_source"), "tracker");
            sizes.push(size);
        }
        assert_eq!(sizes.len(), 2);
        let sorted = |v: &Vector3<f64>| {
            let mut a = [v.x, v.y, v.z];
            a.sort_by(f64::total_cmp);
            a
        };
        // Full axes 2 × 3σ: σ = 3 mm, 1 cm, 2 cm; four times the covariance: twice the size.
        let (a, b) = (sorted(&sizes[0]), sorted(&sizes[1]));
        for k in 0..3 {
            assert!((a[k] - [0.018, 0.06, 0.12][k]).abs() < 1e-9, "{a:?}");
            assert!((b[k] - 2.0 * a[k]).abs() < 1e-9, "{a:?} {b:?}");
        }
    }

    #[test]
    fn schemas_mark_image_data_as_base64() {
        let s = schema_text("foxglove.CompressedImage");
        assert_eq!(s["properties"]["data"]["contentEncoding"], "base64");
        assert_eq!(s["title"], "foxglove.CompressedImage");
    }
}
