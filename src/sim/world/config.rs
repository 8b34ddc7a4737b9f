//! `[world]`: the simulated table, belt, spawn regions and place locations.

use crate::problem::ConfigProblem;
use serde::{Deserialize, Serialize};

use crate::sim::camera_error::{BoxErrorModel, BoxErrors, DropoutConfig};

/// `[world.belt]`: the conveyor belt. It runs along +y at `x` on the table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BeltConfig {
    /// x of the belt's centre line (m, base frame).
    pub x: f64,
    /// Height of the belt surface (m).
    pub height: f64,
    /// Where objects are put on the belt, along it (m, base-frame y).
    pub spawn_y: f64,
    /// Lateral spread of the spawn position across the belt (± m).
    pub spawn_lateral_m: f64,
    /// Belt speed (m/s) when not given on the command line.
    pub speed: f64,
    /// Paper B's disturbance (see `sim::belt_disturbance`) starts when the object's belt
    /// position reaches this base-frame y (m): the middle of the travel seen before the grasp.
    pub disturbance_at_y: f64,
    /// Size of the disturbance's displacement: uniform in `[min, max]` per trial (m).
    pub disturbance_size_m: [f64; 2],
    /// Its direction in the belt plane: uniform within ± this of the belt's travel (deg).
    pub disturbance_direction_deg: f64,
    /// Its duration (s).
    pub disturbance_length_s: f64,
}

impl Default for BeltConfig {
    fn default() -> Self {
        BeltConfig {
            x: 0.45,
            height: 0.06,
            spawn_y: -0.12,
            spawn_lateral_m: 0.04,
            speed: 0.06,
            disturbance_at_y: 0.005,
            disturbance_size_m: [0.01, 0.04],
            disturbance_direction_deg: 180.0,
            disturbance_length_s: 1.5,
        }
    }
}

/// `[world.place]`: where each object class is put down (m, base frame, the object's centre).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlaceConfig {
    /// The orange's place location.
    pub orange: [f64; 3],
    /// The bottle's place location.
    pub bottle: [f64; 3],
    /// The bowl's place location.
    pub bowl: [f64; 3],
    /// A release counts as placed within this horizontal distance (m).
    pub tolerance_m: f64,
}

impl Default for PlaceConfig {
    fn default() -> Self {
        PlaceConfig {
            // The nominal object's centre standing on the table, plus 1 cm (config/sim.toml).
            orange: [0.40, -0.35, 0.0475],
            bottle: [0.55, -0.30, 0.11],
            bowl: [0.30, -0.40, 0.0425],
            tolerance_m: 0.05,
        }
    }
}

/// `[world.perception]`: the batch simulation's camera model (see [`crate::sim::camera_model`]
/// and [`crate::sim::camera_error`]; config/sim.toml names each default's source).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionConfig {
    /// Frames per second of both cameras (paper B: 30).
    pub fps: f64,
    /// Mean delay capture → detection delivered (exposure, transfer, inference) (s).
    pub latency_s: f64,
    /// σ of the delay's jitter (s).
    pub latency_jitter_s: f64,
    /// σ of the capture stamps' jitter (s).
    pub stamp_jitter_s: f64,
    /// Probability a camera's detection is wrong (a box displaced by `outlier_px`).
    pub outlier_rate: f64,
    /// Displacement of a wrong box: uniform in this range (px).
    pub outlier_px: [f64; 2],
    /// RMS length of each true camera's position error around the configured one (m).
    pub calibration_error_position_m: f64,
    /// RMS angle of each true camera's orientation error (deg).
    pub calibration_error_rotation_deg: f64,
    /// σ of each true camera's relative focal-length error.
    pub calibration_error_focal_fraction: f64,
    /// A camera gives no box when less than this fraction of the object's outline is
    /// visible past the arm's and hand's capsules (fitted to the shipped detector on renders
    /// of the posed arm by `graspd sim-fit-boxes --occlusion-scenes 3000 --seed 1`).
    pub occlusion_min_visible: f64,
    /// An object cut by the image border is still detected when at least this fraction of
    /// its outline lies inside the image (fitted by `graspd sim-fit-boxes --border-scenes`);
    /// its box is then the visible part's, clipped to the image.
    pub border_min_visible: f64,
    /// Missed detections in bursts.
    pub dropout: DropoutConfig,
    /// Box edge errors per class, fitted to the shipped detector (`graspd sim-fit-boxes`).
    pub box_error: BoxErrors,
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        PerceptionConfig {
            fps: 30.0,
            latency_s: 0.06,
            latency_jitter_s: 0.01,
            stamp_jitter_s: 0.002,
            outlier_rate: 0.01,
            outlier_px: [15.0, 60.0],
            calibration_error_position_m: 0.005,
            calibration_error_rotation_deg: 0.25,
            calibration_error_focal_fraction: 0.005,
            occlusion_min_visible: 0.167,
            border_min_visible: 0.094,
            dropout: DropoutConfig::default(),
            box_error: DEFAULT_BOX_ERRORS,
        }
    }
}

/// The box errors `graspd sim-fit-boxes --scenes 1000 --seed 1` measured on the shipped
/// detector (the same values as config/sim.toml).
pub const DEFAULT_BOX_ERRORS: BoxErrors = BoxErrors {
    orange: BoxErrorModel {
        bias_px: -0.003,
        core_px: 0.784,
        tail_probability: 0.0655,
        tail_excess_px: 4.753,
        measured_rms_px: 2.312,
        measured_p99_px: 11.087,
        measured_edges: 6156,
    },
    bottle: BoxErrorModel {
        bias_px: 0.439,
        core_px: 1.763,
        tail_probability: 0.0693,
        tail_excess_px: 6.697,
        measured_rms_px: 4.009,
        measured_p99_px: 16.25,
        measured_edges: 6408,
    },
    bowl: BoxErrorModel {
        bias_px: 0.094,
        core_px: 1.02,
        tail_probability: 0.0742,
        tail_excess_px: 9.388,
        measured_rms_px: 4.357,
        measured_p99_px: 20.324,
        measured_edges: 6536,
    },
};

/// `[world]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldConfig {
    /// Height of the table top (m).
    pub table_height: f64,
    /// Static objects are spawned uniformly in this box on the table: `[x_min, y_min]`.
    pub static_region_min: [f64; 2],
    /// … to `[x_max, y_max]` (m).
    pub static_region_max: [f64; 2],
    /// Yaw of static objects is uniform in ± this (deg).
    pub static_yaw_deg: f64,
    /// The belt.
    pub belt: BeltConfig,
    /// Place locations.
    pub place: PlaceConfig,
    /// Camera model of the batch simulation.
    pub perception: PerceptionConfig,
    /// `[world.objects.<class>]`: the objects' sizes, masses and friction.
    pub objects: crate::sim::physics::ObjectsConfig,
}

impl Default for WorldConfig {
    fn default() -> Self {
        WorldConfig {
            table_height: 0.0,
            static_region_min: [0.50, 0.10],
            static_region_max: [0.70, 0.30],
            static_yaw_deg: 30.0,
            belt: BeltConfig::default(),
            place: PlaceConfig::default(),
            perception: PerceptionConfig::default(),
            objects: crate::sim::physics::ObjectsConfig::default(),
        }
    }
}

impl WorldConfig {
    /// Checks the values: `(key, message)` of the first bad one.
    pub fn check(&self) -> Result<(), ConfigProblem> {
        let finite = |key: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(ConfigProblem::new(
                    key.to_string(),
                    format!("is {v}; must be a finite number"),
                ))
            }
        };
        finite("world.table_height", self.table_height)?;
        for i in 0..2 {
            finite(
                &format!("world.static_region_min[{i}]"),
                self.static_region_min[i],
            )?;
            finite(
                &format!("world.static_region_max[{i}]"),
                self.static_region_max[i],
            )?;
            if self.static_region_min[i] > self.static_region_max[i] {
                return Err(ConfigProblem::new(
                    format!("world.static_region_max[{i}]"),
                    format!(
                        "is below static_region_min[{i}] = {}",
                        self.static_region_min[i]
                    ),
                ));
            }
        }
        let b = &self.belt;
        for (k, v) in [
            ("world.belt.x", b.x),
            ("world.belt.height", b.height),
            ("world.belt.spawn_y", b.spawn_y),
            ("world.belt.disturbance_at_y", b.disturbance_at_y),
        ] {
            finite(k, v)?;
        }
        for (k, v, hi) in [
            ("world.belt.spawn_lateral_m", b.spawn_lateral_m, 0.2),
            ("world.belt.speed", b.speed, 1.0),
            (
                "world.belt.disturbance_length_s",
                b.disturbance_length_s,
                30.0,
            ),
            (
                "world.belt.disturbance_size_m[0]",
                b.disturbance_size_m[0],
                0.2,
            ),
            (
                "world.belt.disturbance_size_m[1]",
                b.disturbance_size_m[1],
                0.2,
            ),
            (
                "world.belt.disturbance_direction_deg",
                b.disturbance_direction_deg,
                180.0,
            ),
            ("world.static_yaw_deg", self.static_yaw_deg, 180.0),
        ] {
            if !(v.is_finite() && (0.0..=hi).contains(&v)) {
                return Err(ConfigProblem::new(
                    k.to_string(),
                    format!("is {v}; allowed 0 to {hi}"),
                ));
            }
        }
        if b.disturbance_size_m[0] > b.disturbance_size_m[1] {
            return Err(ConfigProblem::new(
                "world.belt.disturbance_size_m",
                format!(
                    "is [{}, {}]; the minimum must not exceed the maximum",
                    b.disturbance_size_m[0], b.disturbance_size_m[1]
                ),
            ));
        }
        let p = &self.place;
        for (name, at) in [("orange", p.orange), ("bottle", p.bottle), ("bowl", p.bowl)] {
            for (i, v) in at.iter().enumerate() {
                finite(&format!("world.place.{name}[{i}]"), *v)?;
            }
        }
        let c = &self.perception;
        for (k, v, lo, hi) in [
            ("world.perception.fps", c.fps, 1.0, 240.0),
            ("world.perception.latency_s", c.latency_s, 0.0, 1.0),
            (
                "world.perception.latency_jitter_s",
                c.latency_jitter_s,
                0.0,
                1.0,
            ),
            (
                "world.perception.stamp_jitter_s",
                c.stamp_jitter_s,
                0.0,
                0.1,
            ),
            ("world.perception.outlier_rate", c.outlier_rate, 0.0, 0.5),
            (
                "world.perception.calibration_error_position_m",
                c.calibration_error_position_m,
                0.0,
                0.5,
            ),
            (
                "world.perception.calibration_error_rotation_deg",
                c.calibration_error_rotation_deg,
                0.0,
                20.0,
            ),
            (
                "world.perception.calibration_error_focal_fraction",
                c.calibration_error_focal_fraction,
                0.0,
                0.5,
            ),
            (
                "world.perception.occlusion_min_visible",
                c.occlusion_min_visible,
                0.0,
                1.0,
            ),
            (
                "world.perception.border_min_visible",
                c.border_min_visible,
                0.0,
                1.0,
            ),
            (
                "world.perception.dropout.enter_bad",
                c.dropout.enter_bad,
                0.0,
                1.0,
            ),
            (
                "world.perception.dropout.leave_bad",
                c.dropout.leave_bad,
                0.0,
                1.0,
            ),
            (
                "world.perception.dropout.drop_good",
                c.dropout.drop_good,
                0.0,
                1.0,
            ),
            (
                "world.perception.dropout.drop_bad",
                c.dropout.drop_bad,
                0.0,
                1.0,
            ),
            (
                "world.perception.outlier_px[0]",
                c.outlier_px[0],
                0.0,
                1000.0,
            ),
            (
                "world.perception.outlier_px[1]",
                c.outlier_px[1],
                c.outlier_px[0],
                1000.0,
            ),
        ] {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(ConfigProblem::new(
                    k.to_string(),
                    format!("is {v}; allowed {lo} to {hi}"),
                ));
            }
        }
        for (name, m) in [
            ("orange", &c.box_error.orange),
            ("bottle", &c.box_error.bottle),
            ("bowl", &c.box_error.bowl),
        ] {
            for (k, v, lo, hi) in [
                ("bias_px", m.bias_px, -100.0, 100.0),
                ("core_px", m.core_px, 0.0, 100.0),
                ("tail_probability", m.tail_probability, 0.0, 1.0),
                ("tail_excess_px", m.tail_excess_px, 0.0, 1000.0),
            ] {
                if !(v.is_finite() && v >= lo && v <= hi) {
                    return Err(ConfigProblem::new(
                        format!("world.perception.box_error.{name}.{k}"),
                        format!("is {v}; allowed {lo} to {hi}"),
                    ));
                }
            }
        }
        self.objects
            .check()
            .map_err(|(k, m)| ConfigProblem::new(k, m))?;
        if !(p.tolerance_m.is_finite() && p.tolerance_m > 0.0) {
            return Err(ConfigProblem::new(
                "world.place.tolerance_m",
                format!("is {}; must be > 0", p.tolerance_m),
            ));
        }
        Ok(())
    }
}
