//! The batch simulation's camera model: the object's silhouette projected through both
//! calibrated cameras into bounding boxes, as a detector would return them, then
//! localized with the configured method.
//!
//! Per frame pair (captured at `k / fps`): the box of each camera is the bounding box
//! of the projections of points on the object's surface (three great circles of the
//! sphere; rim circles of the bottle's body, shoulder and neck; the bowl's rim and
//! base), each edge with Gaussian noise `pixel_noise_px`; with `drop_rate` no detection;
//! with `outlier_rate` one box displaced by `outlier_px` (a wrong detection). The
//! localization result reaches the tracker `latency_s` after its capture time and is
//! stamped with the capture time. This stands in for rendering + YOLO in the batch
//! runs (`graspd run` renders and detects for real), so thousands of trials fit in
//! minutes.

use std::collections::VecDeque;
use std::f64::consts::PI;

use nalgebra::{Vector2, Vector3};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

use super::config::PerceptionConfig;
use super::sim_world::TrialObject;
use crate::estimate::Observation;
use crate::vision::sim::ObjectClass;
use crate::vision::{BoundingBox, CameraModel, Localizer};

/// Counters of the camera model.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PerceptionStats {
    /// Frame pairs captured.
    pub frames: u64,
    /// Pairs without a detection (dropped, or the object outside a camera's view).
    pub missed: u64,
    /// Wrong detections produced.
    pub outliers: u64,
    /// Pairs the localizer refused.
    pub localize_errors: u64,
}

/// The camera model of one trial.
pub struct PerceptionModel {
    config: PerceptionConfig,
    localizer: Localizer,
    rng: SmallRng,
    next_capture: f64,
    pending: VecDeque<(f64, f64, Option<Observation>)>,
    stats: PerceptionStats,
    noise: Option<Normal<f64>>,
}

fn surface_points(o: &TrialObject, out: &mut Vec<Vector3<f64>>) {
    out.clear();
    let n = 16;
    let r = o.size[0] / 2.0;
    let h = o.size[2];
    let circle = |centre_z: f64, radius: f64, out: &mut Vec<Vector3<f64>>| {
        for k in 0..n {
            let a = 2.0 * PI * k as f64 / n as f64;
            out.push(Vector3::new(radius * a.cos(), radius * a.sin(), centre_z));
        }
    };
    match o.class {
        ObjectClass::Orange => {
            for k in 0..n {
                let a = 2.0 * PI * k as f64 / n as f64;
                let (s, c) = a.sin_cos();
                out.push(Vector3::new(r * c, r * s, 0.0));
                out.push(Vector3::new(r * c, 0.0, r * s));
                out.push(Vector3::new(0.0, r * c, r * s));
            }
        }
        ObjectClass::Bottle => {
            circle(-h / 2.0, r, out);
            circle(h * 0.1, r, out);
            circle(h * 0.3, r * 0.45, out);
            circle(h / 2.0, r * 0.4, out);
        }
        ObjectClass::Bowl => {
            circle(h / 2.0, r, out);
            circle(-h / 2.0, r * 0.45, out);
        }
    }
    for p in out.iter_mut() {
        *p = o.position + o.orientation * *p;
    }
}

/// The box a detector would return: the projected points' bounding box, when the
/// whole object is inside the image.
fn box_of(camera: &CameraModel, points: &[Vector3<f64>]) -> Option<BoundingBox> {
    let b = box_of_unclipped(camera, points)?;
    let inside = camera.contains(&Vector2::new(b.xmin, b.ymin))
        && camera.contains(&Vector2::new(b.xmax, b.ymax));
    (inside && b.is_valid()).then_some(b)
}

/// Localizes from two boxes, removing the box-centre bias of the class's shape.
///
/// A box's centre is not the projection of the object's centre: the near parts of a
/// round object look bigger (a bowl's rim, seen obliquely from above, shifts its box
/// by about a centimetre). With the class's nominal shape (upright, typical size) the
/// bias at a position `p` is `b(p) = centre(box of the shape at p) − π(p)`; the
/// measured centres are corrected by `b(p)` and `p` re-triangulated, twice (the bias
/// changes slowly with `p`, so this fixed point converges at once). Returns `None` when
/// the localizer refuses the boxes.
pub fn localize_shape_corrected(
    localizer: &Localizer,
    class: ObjectClass,
    top: &BoundingBox,
    side: &BoundingBox,
    points: &mut Vec<Vector3<f64>>,
) -> Option<Vector3<f64>> {
    let mut p = localizer.localize(top, side).ok()?.position;
    let shift = |b: &BoundingBox, d: Vector2<f64>| {
        BoundingBox::new(b.xmin - d.x, b.ymin - d.y, b.xmax - d.x, b.ymax - d.y)
    };
    for _ in 0..2 {
        let nominal = TrialObject {
            class,
            position: p,
            orientation: nalgebra::UnitQuaternion::identity(),
            size: class.typical_size(),
        };
        surface_points(&nominal, points);
        let bias = |camera: &CameraModel| -> Option<Vector2<f64>> {
            let b = box_of_unclipped(camera, points)?;
            let (cx, cy) = b.centre();
            Some(Vector2::new(cx, cy) - camera.project(&p)?)
        };
        let (bt, bs) = (bias(localizer.top())?, bias(localizer.side())?);
        p = localizer
            .localize(&shift(top, bt), &shift(side, bs))
            .ok()?
            .position;
    }
    p.iter().all(|v| v.is_finite()).then_some(p)
}

fn box_of_unclipped(camera: &CameraModel, points: &[Vector3<f64>]) -> Option<BoundingBox> {
    let (mut xmin, mut ymin, mut xmax, mut ymax) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in points {
        let px: Vector2<f64> = camera.project(p)?;
        xmin = xmin.min(px.x);
        xmax = xmax.max(px.x);
        ymin = ymin.min(px.y);
        ymax = ymax.max(px.y);
    }
    Some(BoundingBox::new(xmin, ymin, xmax, ymax))
}

impl PerceptionModel {
    /// The model over the localizer's two cameras.
    pub fn new(config: &PerceptionConfig, localizer: Localizer, seed: u64) -> Self {
        PerceptionModel {
            noise: (config.pixel_noise_px > 0.0)
                .then(|| Normal::new(0.0, config.pixel_noise_px).ok())
                .flatten(),
            config: config.clone(),
            localizer,
            rng: SmallRng::seed_from_u64(seed),
            next_capture: 0.0,
            pending: VecDeque::new(),
            stats: PerceptionStats::default(),
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> PerceptionStats {
        self.stats
    }

    fn noisy(&mut self, b: BoundingBox) -> BoundingBox {
        let Some(n) = self.noise else { return b };
        BoundingBox::new(
            b.xmin + n.sample(&mut self.rng),
            b.ymin + n.sample(&mut self.rng),
            b.xmax + n.sample(&mut self.rng),
            b.ymax + n.sample(&mut self.rng),
        )
    }

    fn capture(
        &mut self,
        object: &TrialObject,
        points: &mut Vec<Vector3<f64>>,
    ) -> Option<Observation> {
        if self.rng.random::<f64>() < self.config.drop_rate {
            return None;
        }
        surface_points(object, points);
        let top = box_of(self.localizer.top(), points)?;
        let side = box_of(self.localizer.side(), points)?;
        let (mut top, side) = (self.noisy(top), self.noisy(side));
        if self.rng.random::<f64>() < self.config.outlier_rate {
            self.stats.outliers += 1;
            let [lo, hi] = self.config.outlier_px;
            let d = self.rng.random_range(lo..=hi);
            let a = self.rng.random_range(0.0..2.0 * PI);
            top = BoundingBox::new(
                top.xmin + d * a.cos(),
                top.ymin + d * a.sin(),
                top.xmax + d * a.cos(),
                top.ymax + d * a.sin(),
            );
        }
        match localize_shape_corrected(&self.localizer, object.class, &top, &side, points) {
            Some(position) => Some(Observation {
                position,
                covariance: None,
            }),
            None => {
                self.stats.localize_errors += 1;
                None
            }
        }
    }

    /// Advances to `now` (s): captures frames that are due, and returns the detections
    /// that have arrived by `now` as `(capture_time, observation or None for a missed frame)`.
    pub fn step(
        &mut self,
        now: f64,
        object: &TrialObject,
        points: &mut Vec<Vector3<f64>>,
        out: &mut Vec<(f64, Option<Observation>)>,
    ) {
        out.clear();
        while self.next_capture <= now {
            let t = self.next_capture;
            self.next_capture += 1.0 / self.config.fps;
            self.stats.frames += 1;
            let obs = self.capture(object, points);
            if obs.is_none() {
                self.stats.missed += 1;
            }
            self.pending.push_back((t + self.config.latency_s, t, obs));
        }
        while self
            .pending
            .front()
            .is_some_and(|(arrive, _, _)| *arrive <= now)
        {
            if let Some((_, t, obs)) = self.pending.pop_front() {
                out.push((t, obs));
            }
        }
    }
}
