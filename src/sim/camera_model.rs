//! The batch simulation's camera model: the object's silhouette projected through the
//! trial's *true* cameras into bounding boxes, as a detector would return them, then
//! localized with the *configured* (calibrated, so slightly wrong) cameras.
//!
//! Per frame (captured at `k / fps`), per camera ([`crate::sim::camera_error`] states the
//! distributions and their sources):
//! 1. the Gilbert–Elliott chain of the camera may drop the frame (bursts of misses);
//! 2. points on the object's surface (three great circles of the sphere; rim circles of
//!    the bottle's body, shoulder and neck; the bowl's rim and base) hidden from the
//!    camera's true centre by an arm or hand capsule ([`crate::sim::occlusion`]) are left
//!    out: with fewer than `occlusion_min_visible` of them visible the camera gives no box,
//!    otherwise the box of the visible ones (truncated);
//! 3. the box is the projected points' bounding box through the true camera, each edge
//!    moved outward by the class's fitted detector error; an object cut by the image
//!    border gives a box only when at least `border_min_visible` of its outline lies in
//!    the image, and then its cut edges stay on the border (as the shipped detector's do:
//!    `graspd sim-fit-boxes --border-scenes`);
//! 4. with `outlier_rate` the box is displaced by `outlier_px` (a wrong detection);
//! 5. the box is clipped to the image, as a detector's boxes are.
//!
//! With boxes from both cameras the pair is localized; the result reaches the tracker
//! after `latency_s` + jitter (`latency_jitter_s`, in order, as a pipeline delivers) and is
//! stamped with the capture time + jitter (`stamp_jitter_s`). This stands in for
//! rendering + YOLO in the batch runs (`graspd run` renders and detects for real), so
//! thousands of trials fit in minutes.
//!
//! [`PerceptionModel::rendering`] (`graspd sim --fidelity render`) replaces steps 1–4: each
//! frame renders the world with the arm and hand ([`crate::sim::render::SimRenderer`],
//! the daemon's sim cameras' renderer) through the same true cameras and runs the detector
//! on both images; the highest-scoring box of the object's class per camera goes to the
//! same localization, latency and stamps. Drops, occlusion, truncation and wrong boxes
//! are then whatever the detector makes of the images; the detector's own run time is not
//! simulated time (the configured latency stands for it, as in the model), so the two
//! fidelities differ only in where the boxes come from.

use std::collections::VecDeque;

use nalgebra::{Vector2, Vector3};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

use super::world::{PerceptionConfig, TrialObject, World};
use crate::estimate::Observation;
use crate::object::ObjectClass;
use crate::sim::camera_error::{
    CalibrationError, DropoutChain, jittered, outlier_shift, true_camera,
};
use crate::sim::occlusion::{Capsule, hidden};
use crate::sim::render::{RenderOptions, SimRenderer};
use crate::vision::config::CameraConfig;
use crate::vision::detect::best_per_class;
use crate::vision::frame::ImageFrame;
use crate::vision::localize::shape::{localize_shape_corrected, projected_box};
use crate::vision::{BoundingBox, CameraModel, Detector, LocalizeError, Localizer};

/// Counters of the camera model.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct PerceptionStats {
    /// Frame pairs captured.
    pub frames: u64,
    /// Pairs without a detection (dropped, occluded, or outside a camera's view).
    pub missed: u64,
    /// Camera frames the dropout chain dropped.
    pub dropped: u64,
    /// Camera frames without a box because the arm or hand hid the object.
    pub occluded: u64,
    /// Camera boxes cut by the arm or hand (part of the object hidden).
    pub truncated: u64,
    /// Camera boxes cut by the image border (part of the object outside the image).
    pub cut_by_border: u64,
    /// Camera frames without a box because too little of the object was in the image.
    pub out_of_view: u64,
    /// Wrong detections produced.
    pub outliers: u64,
    /// Pairs the localizer refused.
    pub localize_errors: u64,
    /// Camera frames the detector refused (render fidelity).
    pub detector_errors: u64,
}

/// The rendered cameras of `--fidelity render`: a renderer per true camera, the detector.
struct Rendered {
    renderers: [SimRenderer; 2],
    detector: Box<dyn Detector>,
    options: RenderOptions,
    image: ImageFrame,
}

/// What a frame is captured of: the object and the arm's and hand's capsules (the model's
/// occlusion); the render fidelity draws `world` (table, belt, object, arm and hand).
#[derive(Clone, Copy)]
pub struct FrameScene<'a> {
    /// The object as it really is.
    pub object: &'a TrialObject,
    /// The arm's and hand's capsules.
    pub capsules: &'a [Capsule],
    /// The world to render (`None` with the camera model).
    pub world: Option<&'a World>,
}

/// The camera model of one trial.
pub struct PerceptionModel {
    config: PerceptionConfig,
    localizer: Localizer,
    /// The cameras as they really are (top, side).
    truth: [CameraModel; 2],
    dropout: [DropoutChain; 2],
    rng: SmallRng,
    next_capture: f64,
    last_arrival: f64,
    pending: VecDeque<(f64, f64, Option<Observation>)>,
    stats: PerceptionStats,
    stamp_noise: Option<Normal<f64>>,
    last_cameras: u8,
    visible: Vec<Vector3<f64>>,
    rendered: Option<Box<Rendered>>,
}

fn surface_points(o: &TrialObject, out: &mut Vec<Vector3<f64>>) {
    crate::object::surface_points(o.class, &o.position, &o.orientation, o.size, out);
}

/// The fraction of `points` that project into `camera`'s image.
pub fn fraction_in_image(camera: &CameraModel, points: &[Vector3<f64>]) -> f64 {
    let inside = points
        .iter()
        .filter(|p| {
            camera
                .project(p)
                .is_some_and(|px: Vector2<f64>| camera.contains(&px))
        })
        .count();
    inside as f64 / points.len().max(1) as f64
}

/// The points of `points` that `camera`'s centre sees past the arm's and hand's
/// `capsules`, into `out` (cleared first); returns their fraction of `points`.
pub fn visible_points(
    camera: &CameraModel,
    points: &[Vector3<f64>],
    capsules: &[Capsule],
    out: &mut Vec<Vector3<f64>>,
) -> f64 {
    let eye = camera.to_base(&Vector3::zeros());
    out.clear();
    out.extend(
        points
            .iter()
            .filter(|p| !hidden(&eye, p, capsules))
            .copied(),
    );
    out.len() as f64 / points.len().max(1) as f64
}

/// Which edges of `b` (left, top, right, bottom) lie outside `camera`'s image.
fn cut_edges(camera: &CameraModel, b: &BoundingBox) -> [bool; 4] {
    let k = &camera.intrinsics;
    let (w, h) = (f64::from(k.width), f64::from(k.height));
    [b.xmin < 0.0, b.ymin < 0.0, b.xmax > w, b.ymax > h]
}

/// `b` clipped to `camera`'s image.
fn clipped(camera: &CameraModel, b: &BoundingBox) -> BoundingBox {
    let k = &camera.intrinsics;
    let (w, h) = (f64::from(k.width), f64::from(k.height));
    BoundingBox::new(
        b.xmin.clamp(0.0, w),
        b.ymin.clamp(0.0, h),
        b.xmax.clamp(0.0, w),
        b.ymax.clamp(0.0, h),
    )
}

impl PerceptionModel {
    /// The model of one trial: `cameras` are the configured (calibrated) top and side
    /// cameras the `localizer` uses; the true ones are drawn around them from `seed`.
    pub fn new(
        config: &PerceptionConfig,
        localizer: Localizer,
        cameras: &[CameraConfig],
        seed: u64,
    ) -> Result<Self, LocalizeError> {
        let [top, side, ..] = cameras else {
            return Err(LocalizeError::NotEnoughCameras {
                found: cameras.len(),
            });
        };
        let mut rng = SmallRng::seed_from_u64(seed);
        let error = CalibrationError {
            position_m: config.calibration_error_position_m,
            rotation_deg: config.calibration_error_rotation_deg,
            focal_fraction: config.calibration_error_focal_fraction,
        };
        let truth = [
            CameraModel::from_config(&true_camera(top, &error, &mut rng))?,
            CameraModel::from_config(&true_camera(side, &error, &mut rng))?,
        ];
        Ok(PerceptionModel {
            stamp_noise: (config.stamp_jitter_s > 0.0)
                .then(|| Normal::new(0.0, config.stamp_jitter_s).ok())
                .flatten(),
            config: config.clone(),
            localizer,
            truth,
            dropout: [DropoutChain::default(); 2],
            rng,
            next_capture: 0.0,
            last_arrival: f64::NEG_INFINITY,
            pending: VecDeque::new(),
            stats: PerceptionStats::default(),
            last_cameras: 0,
            visible: Vec::new(),
            rendered: None,
        })
    }

    /// From now on the boxes come from rendering the scene's world through the true
    /// cameras with `options`' noise and running `detector` on the images (see the module
    /// doc), instead of the fitted camera model.
    pub fn rendering(mut self, detector: Box<dyn Detector>, options: RenderOptions) -> Self {
        let [top, side] = &self.truth;
        self.rendered = Some(Box::new(Rendered {
            renderers: [SimRenderer::new(top), SimRenderer::new(side)],
            detector,
            options,
            image: ImageFrame::new_rgb8("", 0, 0),
        }));
        self
    }

    /// True when the boxes come from rendered images and the detector.
    pub fn renders(&self) -> bool {
        self.rendered.is_some()
    }

    /// True when a frame is due at `now` (the caller then updates the arm's capsules).
    pub fn capture_due(&self, now: f64) -> bool {
        self.next_capture <= now
    }

    /// How many cameras gave a box of the latest captured frame.
    pub fn last_capture_cameras(&self) -> u8 {
        self.last_cameras
    }

    /// Counters so far.
    pub fn stats(&self) -> PerceptionStats {
        self.stats
    }

    /// The box camera `i` (0 top, 1 side) gives of the object's surface `points`.
    fn camera_box(
        &mut self,
        i: usize,
        class: ObjectClass,
        points: &[Vector3<f64>],
        capsules: &[Capsule],
    ) -> Option<BoundingBox> {
        if self.dropout[i].drops(&self.config.dropout, &mut self.rng) {
            self.stats.dropped += 1;
            return None;
        }
        let camera = &self.truth[i];
        let seen = visible_points(camera, points, capsules, &mut self.visible);
        if seen < self.config.occlusion_min_visible {
            self.stats.occluded += 1;
            return None;
        }
        if self.visible.len() < points.len() {
            self.stats.truncated += 1;
        }
        let b = projected_box(camera, &self.visible)?;
        let cut = cut_edges(camera, &b);
        if cut != [false; 4] {
            if fraction_in_image(camera, points) < self.config.border_min_visible {
                self.stats.out_of_view += 1;
                return None;
            }
            self.stats.cut_by_border += 1;
        }
        let b = clipped(camera, &b);
        let model = *self.config.box_error.of(class);
        let mut e = || model.sample(&mut self.rng);
        let errors = [e(), e(), e(), e()];
        // A cut edge stays on the border: the detector's box ends where the image does.
        let [l, t, r, btm] = std::array::from_fn(|k| if cut[k] { 0.0 } else { errors[k] });
        let mut b = BoundingBox::new(b.xmin - l, b.ymin - t, b.xmax + r, b.ymax + btm);
        if self.rng.random::<f64>() < self.config.outlier_rate {
            self.stats.outliers += 1;
            let (dx, dy) = outlier_shift(&mut self.rng, self.config.outlier_px);
            b = BoundingBox::new(b.xmin + dx, b.ymin + dy, b.xmax + dx, b.ymax + dy);
        }
        let b = clipped(camera, &b);
        b.is_valid().then_some(b)
    }

    /// The detector's box of `class` in camera `i`'s render of `world`.
    fn rendered_box(&mut self, i: usize, class: ObjectClass, world: &World) -> Option<BoundingBox> {
        // Each camera's own noise: the frame index of the pair, interleaved.
        let frame = self.stats.frames * 2 + i as u64;
        let r = self.rendered.as_deref_mut()?;
        r.renderers[i].render(world, frame, &r.options, &mut r.image, None);
        match r.detector.detect(&r.image) {
            Ok(dets) => best_per_class(&dets)[class.index()].map(|d| d.bbox),
            Err(_) => {
                self.stats.detector_errors += 1;
                None
            }
        }
    }

    fn capture(
        &mut self,
        scene: &FrameScene<'_>,
        points: &mut Vec<Vector3<f64>>,
    ) -> Option<Observation> {
        let object = scene.object;
        surface_points(object, points);
        let (top, side) = match (self.rendered.is_some(), scene.world) {
            (true, Some(world)) => (
                self.rendered_box(0, object.class, world),
                self.rendered_box(1, object.class, world),
            ),
            (true, None) => (None, None),
            (false, _) => (
                self.camera_box(0, object.class, points, scene.capsules),
                self.camera_box(1, object.class, points, scene.capsules),
            ),
        };
        self.last_cameras = u8::from(top.is_some()) + u8::from(side.is_some());
        let (top, side) = (top?, side?);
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

    /// Advances to `now` (s): captures frames that are due of `scene` (the arm and hand
    /// where they are now), and returns the detections that have arrived by `now` as
    /// `(capture stamp, observation or None for a missed frame)`.
    pub fn step(
        &mut self,
        now: f64,
        scene: &FrameScene<'_>,
        points: &mut Vec<Vector3<f64>>,
        out: &mut Vec<(f64, Option<Observation>)>,
    ) {
        out.clear();
        while self.next_capture <= now {
            let t = self.next_capture;
            self.next_capture += 1.0 / self.config.fps;
            self.stats.frames += 1;
            let obs = self.capture(scene, points);
            if obs.is_none() {
                self.stats.missed += 1;
            }
            let stamp = t + self.stamp_noise.map_or(0.0, |n| n.sample(&mut self.rng));
            let delay = jittered(
                &mut self.rng,
                self.config.latency_s,
                self.config.latency_jitter_s,
            );
            let arrive = (t + delay).max(self.last_arrival);
            self.last_arrival = arrive;
            self.pending.push_back((arrive, stamp, obs));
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

#[cfg(test)]
mod tests {
    use nalgebra::UnitQuaternion;

    use super::*;
    use crate::config::Config;

    /// A model with exact cameras, no drops and no wrong boxes.
    fn exact_model() -> (PerceptionModel, CameraModel) {
        let config = Config::embedded_sim().expect("embedded sim config");
        let mut perception = config.world.perception.clone();
        perception.calibration_error_position_m = 0.0;
        perception.calibration_error_rotation_deg = 0.0;
        perception.calibration_error_focal_fraction = 0.0;
        perception.outlier_rate = 0.0;
        perception.dropout.drop_good = 0.0;
        perception.dropout.drop_bad = 0.0;
        let localizer = Localizer::new(&config.cameras, &config.localization).expect("cameras");
        let top = localizer.top().clone();
        let model =
            PerceptionModel::new(&perception, localizer, &config.cameras, 1).expect("model");
        (model, top)
    }

    fn orange_at(p: Vector3<f64>) -> Vec<Vector3<f64>> {
        let mut points = Vec::new();
        crate::object::surface_points(
            ObjectClass::Orange,
            &p,
            &UnitQuaternion::identity(),
            ObjectClass::Orange.typical_size(),
            &mut points,
        );
        points
    }

    #[test]
    fn an_object_cut_by_the_image_border_gives_a_box_clipped_to_it() {
        let (mut model, top) = exact_model();
        // The point at the left border's middle at the height of an orange on the table.
        let ray = top
            .ray_base(&Vector2::new(0.0, top.intrinsics.cy))
            .expect("a pixel of the image");
        let z = 0.0375;
        let along = (z - top.position.z) / ray.z;
        let on_border = top.position + ray * along;
        let outward = {
            let d = top
                .ray_base(&Vector2::new(-50.0, top.intrinsics.cy))
                .expect("ray")
                * along
                + top.position
                - on_border;
            Vector3::new(d.x, d.y, 0.0).normalize()
        };
        // Half out of the image: a box whose left edge is the border.
        let points = orange_at(on_border);
        let frac = fraction_in_image(&top, &points);
        assert!((0.2..0.8).contains(&frac), "{frac}");
        let b = model
            .camera_box(0, ObjectClass::Orange, &points, &[])
            .expect("a cut object with half its outline in the image is detected");
        assert_eq!(b.xmin, 0.0, "{b}");
        assert!(b.xmax > 5.0 && b.ymin > 0.0 && b.ymax < f64::from(top.intrinsics.height));
        assert_eq!(model.stats.cut_by_border, 1);
        // Almost entirely outside: no box.
        let mut p = on_border;
        while fraction_in_image(&top, &orange_at(p)) >= model.config.border_min_visible / 2.0 {
            p += outward * 0.002;
        }
        let points = orange_at(p);
        assert!(fraction_in_image(&top, &points) > 0.0 || model.config.border_min_visible > 0.0);
        assert!(
            model
                .camera_box(0, ObjectClass::Orange, &points, &[])
                .is_none()
        );
        assert_eq!(model.stats.out_of_view, 1);
        // Inside the image: a box inside it, not counted as cut.
        let points = orange_at(on_border - outward * 0.2);
        let b = model
            .camera_box(0, ObjectClass::Orange, &points, &[])
            .expect("inside");
        assert!(b.xmin > 0.0, "{b}");
        assert_eq!(model.stats.cut_by_border, 1);
    }

    #[test]
    fn an_object_the_arm_partly_hides_gives_a_truncated_box_down_to_occlusion_min_visible() {
        let (mut model, top) = exact_model();
        let min_visible = model.config.occlusion_min_visible;
        // The fitted threshold (`sim-fit-boxes --occlusion-scenes`): the shipped detector
        // still finds objects with a fifth of their outline visible past the capsules.
        assert!((0.05..0.3).contains(&min_visible), "{min_visible}");
        let centre = Vector3::new(top.position.x, top.position.y, 0.0375);
        let points = orange_at(centre);
        let (mut hidden_box, mut truncated, mut boxes) = (0, 0, 0);
        let mut visible = Vec::new();
        // A bar across the line of sight 0.3 m above the table, moved sideways.
        for radius in [0.01, 0.02, 0.03, 0.045] {
            for step in 0..30 {
                let y = centre.y + 0.002 * f64::from(step);
                let bar = Capsule {
                    a: Vector3::new(centre.x - 0.3, y, 0.3),
                    b: Vector3::new(centre.x + 0.3, y, 0.3),
                    radius,
                };
                let seen = visible_points(&top, &points, &[bar], &mut visible);
                let b = model.camera_box(0, ObjectClass::Orange, &points, &[bar]);
                assert_eq!(b.is_some(), seen >= min_visible, "{seen} visible: {b:?}");
                match b {
                    None => hidden_box += 1,
                    Some(_) if seen < 1.0 => {
                        truncated += 1;
                        if seen < 0.5 {
                            boxes += 1;
                        }
                    }
                    Some(_) => {}
                }
            }
        }
        assert!(hidden_box > 0 && truncated > 0, "{hidden_box} {truncated}");
        assert!(boxes > 0, "no box with less than half the outline visible");
        assert_eq!(model.stats.occluded, hidden_box);
        assert_eq!(model.stats.truncated, truncated);
    }
}
