//! Random scenes for training and testing detectors, with exact ground-truth boxes.
//!
//! A scene has 1–4 objects (orange, bottle, bowl) standing on the table or on the belt
//! inside the region both sim cameras see, with jittered sizes, colours and light. The
//! ground truth of an object in an image is the box of its visible pixels (from the
//! renderer's id image); objects with fewer than [`MIN_LABEL_PX`] visible pixels are
//! marked "ignore" (a detection on them is neither a hit nor a false alarm).

use nalgebra::{UnitQuaternion, Vector3};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

use super::renderer::{RenderOptions, SimRenderer, boxes_from_ids};
use crate::object::ObjectClass;
use crate::sim::world::{SimObject, World};
use crate::vision::bbox::BoundingBox;
use crate::vision::camera::CameraModel;
use crate::vision::frame::ImageFrame;

/// Fewest visible pixels of a labelled object.
pub const MIN_LABEL_PX: usize = 120;

/// One ground-truth box.
#[derive(Debug, Clone, PartialEq)]
pub struct Label {
    /// The class.
    pub class: ObjectClass,
    /// Visible extent (px).
    pub bbox: BoundingBox,
    /// Visible pixels.
    pub pixels: usize,
    /// Too small or hidden to require a detection.
    pub ignore: bool,
}

fn jitter_colour(rng: &mut SmallRng, c: [f32; 3]) -> [f32; 3] {
    let f: f32 = rng.random_range(0.8..1.15);
    let mut out = c;
    for v in &mut out {
        *v = (*v * f + rng.random_range(-0.04..0.04)).clamp(0.0, 1.0);
    }
    out
}

/// A random scene; the same seed gives the same scene.
pub fn random_world(seed: u64) -> World {
    let mut rng = SmallRng::seed_from_u64(seed);
    let mut w = World::default();
    w.table.colour = jitter_colour(&mut rng, w.table.colour);
    if rng.random_bool(0.25) {
        w.belt = None;
    } else if let Some(b) = w.belt.as_mut() {
        // The belt stays where it is (the renderer caches the background geometry).
        b.travel = rng.random_range(0.0..1.0);
    }
    w.light_direction = [
        rng.random_range(-0.6..0.6),
        rng.random_range(-0.6..0.6),
        1.0,
    ];
    w.light_intensity = rng.random_range(0.75..1.25);
    let n = rng.random_range(1..=4);
    let mut placed: Vec<(f64, f64, f64)> = Vec::new();
    for _ in 0..n {
        let class = ObjectClass::ALL[rng.random_range(0..3)];
        let scale = rng.random_range(0.8..1.2);
        let s = class.typical_size();
        let size = [
            s[0] * scale,
            s[1] * scale,
            s[2] * rng.random_range(0.85..1.15) * scale,
        ];
        let radius = size[0] / 2.0;
        for _attempt in 0..20 {
            let x = rng.random_range(0.42..0.86);
            let y = rng.random_range(0.12..0.62);
            if placed
                .iter()
                .any(|&(px, py, pr)| (px - x).hypot(py - y) < pr + radius + 0.02)
            {
                continue;
            }
            let on_belt = w.belt.as_ref().is_some_and(|b| {
                (x - b.centre[0]).abs() < b.width / 2.0 - radius
                    && (y - b.centre[1]).abs() < b.length / 2.0
            });
            let z = if on_belt {
                w.belt.as_ref().map_or(w.table.height, |b| b.centre[2])
            } else {
                // Not half on the belt's edge: move it off the belt.
                let near_belt = w
                    .belt
                    .as_ref()
                    .is_some_and(|b| (x - b.centre[0]).abs() < b.width / 2.0 + radius);
                if near_belt {
                    continue;
                }
                w.table.height
            };
            let yaw = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
            let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
            w.objects.push(SimObject {
                class,
                position: [x, y, z + size[2] / 2.0],
                orientation: [q.i, q.j, q.k, q.w],
                size,
                colour: jitter_colour(&mut rng, class.typical_colour()),
            });
            placed.push((x, y, radius));
            break;
        }
    }
    w
}

/// A copy of `model` moved by up to `shift_m` and turned by up to `turn_rad` (for
/// training on more than one exact pose).
pub fn jitter_camera(
    model: &CameraModel,
    rng: &mut SmallRng,
    shift_m: f64,
    turn_rad: f64,
) -> CameraModel {
    let mut m = model.clone();
    let d = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    ) * shift_m;
    let axis = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    );
    let turn = UnitQuaternion::from_scaled_axis(axis * turn_rad);
    let k = &m.intrinsics;
    let mut cfg = crate::vision::config::CameraConfig {
        name: m.name.clone(),
        width: k.width,
        height: k.height,
        fx: k.fx * rng.random_range(0.95..1.05),
        fy: k.fy,
        cx: k.cx,
        cy: k.cy,
        distortion: k.distortion,
        position: [0.0; 3],
        orientation: [0.0, 0.0, 0.0, 1.0],
        fov_diagonal_deg: m.fov_diagonal.to_degrees(),
    };
    cfg.fy = cfg.fx * (k.fy / k.fx);
    let p = m.position + d;
    cfg.position = [p.x, p.y, p.z];
    let q = turn * m.rotation;
    cfg.orientation = [q.i, q.j, q.k, q.w];
    if let Ok(j) = CameraModel::from_config(&cfg) {
        m = j;
    }
    m
}

/// Renders `world` through `renderer` and returns the frame and its labels.
pub fn render_labelled(
    renderer: &mut SimRenderer,
    world: &World,
    frame: u64,
    options: &RenderOptions,
) -> (ImageFrame, Vec<Label>) {
    let mut img = ImageFrame::new_rgb8(&renderer.model().name, 0, 0);
    let mut ids = Vec::new();
    renderer.render(world, frame, options, &mut img, Some(&mut ids));
    let boxes = boxes_from_ids(&ids, img.width as usize, world.objects.len());
    let labels = world
        .objects
        .iter()
        .zip(boxes)
        .filter_map(|(o, b)| {
            let (bbox, pixels) = b?;
            // Cut by the image border to less than half its size: also ignore.
            Some(Label {
                class: o.class,
                bbox,
                pixels,
                ignore: pixels < MIN_LABEL_PX,
            })
        })
        .collect();
    (img, labels)
}

/// Precision and recall at an IoU threshold, per [`match_detections`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MatchCounts {
    /// Detections matching a required label of the same class.
    pub true_positives: usize,
    /// Detections matching nothing (ignored labels excepted).
    pub false_positives: usize,
    /// Required labels without a detection.
    pub false_negatives: usize,
}

impl MatchCounts {
    /// `tp / (tp + fp)`; 1 when there are no detections.
    pub fn precision(&self) -> f64 {
        let d = self.true_positives + self.false_positives;
        if d == 0 {
            1.0
        } else {
            self.true_positives as f64 / d as f64
        }
    }

    /// `tp / (tp + fn)`; 1 when there are no labels.
    pub fn recall(&self) -> f64 {
        let d = self.true_positives + self.false_negatives;
        if d == 0 {
            1.0
        } else {
            self.true_positives as f64 / d as f64
        }
    }

    /// Adds another frame's counts.
    pub fn add(&mut self, o: MatchCounts) {
        self.true_positives += o.true_positives;
        self.false_positives += o.false_positives;
        self.false_negatives += o.false_negatives;
    }
}

/// Greedy matching by score: each detection `(class, box, score)` takes the unmatched
/// label of its class with the highest IoU ≥ `iou`.
pub fn match_detections(
    labels: &[Label],
    detections: &[(String, BoundingBox, f32)],
    iou: f64,
) -> MatchCounts {
    let mut order: Vec<usize> = (0..detections.len()).collect();
    order.sort_by(|&a, &b| detections[b].2.total_cmp(&detections[a].2));
    let mut used = vec![false; labels.len()];
    let mut c = MatchCounts::default();
    for i in order {
        let (class, b, _) = &detections[i];
        let best = labels
            .iter()
            .enumerate()
            .filter(|(j, l)| !used[*j] && l.class.name() == class)
            .map(|(j, l)| (j, l.bbox.iou(b)))
            .filter(|&(_, v)| v >= iou)
            .max_by(|a, b| a.1.total_cmp(&b.1));
        match best {
            Some((j, _)) => {
                used[j] = true;
                if !labels[j].ignore {
                    c.true_positives += 1;
                }
            }
            None => c.false_positives += 1,
        }
    }
    c.false_negatives = labels
        .iter()
        .zip(&used)
        .filter(|(l, u)| !l.ignore && !**u)
        .count();
    c
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    #[test]
    fn scenes_are_deterministic_and_varied() {
        assert_eq!(random_world(5), random_world(5));
        assert_ne!(random_world(5), random_world(6));
        let mut classes = [0; 3];
        for s in 0..60 {
            for o in random_world(s).objects {
                classes[o.class.index()] += 1;
            }
        }
        assert!(classes.iter().all(|&n| n > 15), "{classes:?}");
    }

    #[test]
    fn the_top_camera_sees_every_object_of_a_random_scene() {
        let config = Config::embedded_sim().expect("sim");
        let top = CameraModel::from_config(&config.cameras[0]).expect("camera");
        let mut r = SimRenderer::new(&top);
        for s in 0..5 {
            let w = random_world(s);
            let (_, labels) = render_labelled(&mut r, &w, 0, &RenderOptions::default());
            assert_eq!(labels.len(), w.objects.len(), "scene {s}");
            assert!(labels.iter().all(|l| !l.ignore), "scene {s}: {labels:?}");
        }
    }

    #[test]
    fn matching_counts_hits_misses_and_false_alarms() {
        let l = |c, x: f64, ignore| Label {
            class: c,
            bbox: BoundingBox::new(x, 0.0, x + 10.0, 10.0),
            pixels: 100,
            ignore,
        };
        let labels = [
            l(ObjectClass::Orange, 0.0, false),
            l(ObjectClass::Bowl, 50.0, false),
            l(ObjectClass::Bottle, 100.0, true),
        ];
        let d = |c: &str, x: f64, s| (c.to_string(), BoundingBox::new(x, 0.0, x + 10.0, 10.0), s);
        let dets = [
            d("orange", 1.0, 0.9),   // hit
            d("orange", 0.5, 0.8),   // duplicate: false alarm
            d("bowl", 200.0, 0.7),   // nothing there: false alarm
            d("bottle", 100.0, 0.6), // ignored label: neither
        ];
        let c = match_detections(&labels, &dets, 0.5);
        assert_eq!(
            c,
            MatchCounts {
                true_positives: 1,
                false_positives: 2,
                false_negatives: 1
            }
        );
    }
}
