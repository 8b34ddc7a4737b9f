//! Raw YOLOv5 detection heads: a model exported without the Detect layer's decoding
//! (SPEC §3, "anchor/grid decoding for v5") has one output of logits per stride
//! `s = 8·2^i` (8, 16, 32; a P6 model adds 64), in either memory layout:
//! - `[1, A, H, W, 5 + C]` (after the Detect layer's permute; "permuted"), or
//! - `[1, A·(5 + C), H, W]` (the convolution's output, channel `a·(5 + C) + f`),
//!
//! with `H = W = S/s` for the `S × S` letterboxed input and `A` anchors per level.
//! Per cell `(g_x, g_y)` and anchor `(a_w, a_h)` (input pixels), with `σ(t) = 1/(1 + e^{−t})`,
//! the YOLOv5 v6+ Detect layer (Ultralytics YOLOv5 `models/yolo.py`, `Detect.forward`;
//! Jocher et al., "YOLOv5", 2020) decodes:
//!
//! ```text
//! x = (2σ(t_x) − 0.5 + g_x)·s        y = (2σ(t_y) − 0.5 + g_y)·s
//! w = (2σ(t_w))²·a_w                 h = (2σ(t_h))²·a_h
//! score = σ(t_obj)·max_c σ(t_c)
//! ```
//!
//! Cheap by construction: `σ` is monotone, so a cell is skipped with one comparison of
//! its objectness logit against `logit(confidence)` (score ≤ `σ(t_obj)`), the best class
//! is chosen on logits, and the sigmoids are evaluated only for the few cells that pass.
//! The layout (strides, grids, anchors) is fixed once at warm-up; per frame nothing is
//! allocated here. Boxes then go through the same threshold, class filter, letterbox
//! mapping and NMS as the other layouts ([`super::decode`]).

use super::decode::{CandidateSink, DecodeParams, NanValue, best_class};
use crate::vision::config::{MAX_ANCHORS_PER_LEVEL, MAX_RAW_LEVELS};

/// How one raw head's values are ordered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RawMemory {
    /// `[1, A, H, W, 5 + C]`: a cell's `5 + C` values are adjacent.
    Permuted,
    /// `[1, A·(5 + C), H, W]`: one `H × W` plane per anchor and value.
    Channels,
}

/// One level (stride) of the raw heads.
#[derive(Debug, Clone, PartialEq)]
pub struct RawLevel {
    /// Stride `s` (input px per cell).
    pub stride: u32,
    /// Cells per side (`H = W = S/s`).
    pub grid: usize,
    /// Memory layout of its output.
    pub memory: RawMemory,
    /// Index of its output among the model's outputs.
    pub output: usize,
    /// Anchor sizes `(a_w, a_h)` (input px).
    pub anchors: Vec<[f32; 2]>,
}

impl RawLevel {
    /// Values its output holds: `A·H·W·(5 + C)`.
    pub fn len(&self, classes: usize) -> usize {
        self.anchors.len() * self.grid * self.grid * (5 + classes)
    }
}

/// The raw heads of a YOLOv5 model, levels in stride order (8, 16, 32, …).
#[derive(Debug, Clone, PartialEq)]
pub struct RawHead {
    /// Classes `C`.
    pub classes: usize,
    /// Levels, stride ascending.
    pub levels: Vec<RawLevel>,
}

/// What a set of raw heads must look like, for error messages.
pub fn expected_heads(input_size: u32, anchors: &[Vec<f32>]) -> String {
    let a = anchors.first().map_or(0, |l| l.len() / 2);
    let strides: Vec<String> = (0..anchors.len().max(1))
        .map(|i| (8u32 << i).to_string())
        .collect();
    let grids: Vec<String> = (0..anchors.len().max(1))
        .map(|i| (input_size / (8u32 << i)).to_string())
        .collect();
    format!(
        "{} raw v5 heads [1, {a}, G, G, 5+classes] or [1, {a}·(5+classes), G, G] with G = {} \
         (input {input_size} / strides {}; anchors from detector.yolo.anchors)",
        anchors.len(),
        grids.join(", "),
        strides.join(", ")
    )
}

/// Decides the raw heads from the model's output shapes.
///
/// The rank-4 and rank-5 outputs are taken, one per level of `anchors`
/// (`detector.yolo.anchors`, validated by the config); each output's level follows from
/// its grid (`S/G` must be the level's stride `8·2^i`), so the outputs may come in any order.
pub fn head_of(
    shapes: &[Vec<i64>],
    input_size: u32,
    anchors: &[Vec<f32>],
    classes: Option<usize>,
) -> Result<RawHead, String> {
    let levels = anchors.len();
    let per_level = anchors.first().map_or(0, |l| l.len() / 2);
    if !(1..=MAX_RAW_LEVELS).contains(&levels)
        || !(1..=MAX_ANCHORS_PER_LEVEL).contains(&per_level)
        || anchors.iter().any(|l| l.len() != 2 * per_level)
    {
        return Err(format!(
            "detector.yolo.anchors has {levels} levels of {per_level} anchors; give 1 to \
             {MAX_RAW_LEVELS} levels with the same number of w, h pairs"
        ));
    }
    let heads: Vec<(usize, &Vec<i64>)> = shapes
        .iter()
        .enumerate()
        .filter(|(_, s)| matches!(s.len(), 4 | 5))
        .collect();
    if heads.len() != levels {
        return Err(format!(
            "{} of the outputs are rank-4/5 heads, but detector.yolo.anchors has {levels} levels",
            heads.len()
        ));
    }
    let mut found: Vec<Option<RawLevel>> = vec![None; levels];
    let mut features = None;
    for (output, shape) in heads {
        if shape.iter().any(|&d| d <= 0) {
            return Err(format!(
                "output {output} {shape:?} has dynamic or empty axes; export the model with a fixed input size"
            ));
        }
        let dim = |i: usize| shape[i] as usize;
        let (grid_h, grid_w, f, memory) = match shape.len() {
            5 if shape[0] == 1 && dim(1) == per_level => {
                (dim(2), dim(3), dim(4), RawMemory::Permuted)
            }
            4 if shape[0] == 1 && dim(1) % per_level == 0 => {
                (dim(2), dim(3), dim(1) / per_level, RawMemory::Channels)
            }
            _ => {
                return Err(format!(
                    "output {output} {shape:?} is neither [1, {per_level}, G, G, 5+classes] nor \
                     [1, {per_level}·(5+classes), G, G]"
                ));
            }
        };
        if grid_h != grid_w || f <= 5 {
            return Err(format!(
                "output {output} {shape:?} needs a square grid and more than 5 values per anchor"
            ));
        }
        if *features.get_or_insert(f) != f {
            return Err(format!(
                "output {output} {shape:?} has {f} values per anchor, another head has {}",
                features.unwrap_or(f)
            ));
        }
        let level = (0..levels).find(|&i| (input_size as usize) == grid_w * (8usize << i));
        let Some(level) = level else {
            return Err(format!(
                "output {output} {shape:?} has a {grid_w}×{grid_w} grid, which is input \
                 {input_size} / none of the strides of the {levels} anchor levels"
            ));
        };
        if found[level].is_some() {
            return Err(format!(
                "two outputs have the {grid_w}×{grid_w} grid of stride {}",
                8u32 << level
            ));
        }
        found[level] = Some(RawLevel {
            stride: 8u32 << level,
            grid: grid_w,
            memory,
            output,
            anchors: anchors[level]
                .chunks_exact(2)
                .map(|p| [p[0], p[1]])
                .collect(),
        });
    }
    let levels: Vec<RawLevel> = found.into_iter().flatten().collect();
    let head = RawHead {
        classes: features.unwrap_or(5) - 5,
        levels,
    };
    if let Some(c) = classes
        && head.classes != c
    {
        return Err(format!(
            "the raw heads have {} classes but {c} class names are configured",
            head.classes
        ));
    }
    Ok(head)
}

fn sigmoid(t: f32) -> f32 {
    1.0 / (1.0 + (-t).exp())
}

/// A logit below which `σ` is surely under `confidence`: `logit(c) − 0.01`, or −∞ where
/// that shortcut could disagree with the exact test by rounding (c ≤ 0 or c > 0.999).
fn objectness_floor(confidence: f32) -> f32 {
    let c = f64::from(confidence);
    if c > 0.0 && c <= 0.999 {
        ((c / (1.0 - c)).ln() - 0.01) as f32
    } else {
        f32::NEG_INFINITY
    }
}

/// Decodes the raw heads (`outputs[i]`: level `i`'s tensor) into `sink`. Outputs shorter
/// than their level's shape decode to nothing.
pub(super) fn decode_heads(
    outputs: &[&[f32]],
    head: &RawHead,
    params: &DecodeParams<'_>,
    sink: &mut CandidateSink<'_>,
) {
    let f = 5 + head.classes;
    if outputs.len() < head.levels.len()
        || head
            .levels
            .iter()
            .zip(outputs)
            .any(|(l, o)| o.len() < l.len(head.classes))
    {
        return;
    }
    let floor = objectness_floor(params.confidence);
    for (level, out) in head.levels.iter().zip(outputs) {
        let cells = level.grid * level.grid;
        // Offset of value `k` of cell `c` of anchor `a`: a·F·H·W + c·cell_step + k·value_step.
        let (cell_step, value_step) = match level.memory {
            RawMemory::Permuted => (f, 1),
            RawMemory::Channels => (1, cells),
        };
        let s = level.stride as f32;
        for (a, &[anchor_w, anchor_h]) in level.anchors.iter().enumerate() {
            let plane = &out[a * f * cells..(a + 1) * f * cells];
            for cell in 0..cells {
                let at = |k: usize| plane[cell * cell_step + k * value_step];
                let t_obj = at(4);
                if t_obj.is_nan() {
                    sink.non_finite();
                    continue;
                }
                if t_obj < floor {
                    continue;
                }
                let obj = sigmoid(t_obj);
                if obj <= params.confidence {
                    continue;
                }
                // σ is monotone: the best class logit gives the best class probability.
                let (class, t_class) =
                    match best_class((0..head.classes).map(|c| at(5 + c)), params) {
                        Err(NanValue) => {
                            sink.non_finite();
                            continue;
                        }
                        Ok(Some(best)) => best,
                        Ok(None) => continue,
                    };
                let score = obj * sigmoid(t_class);
                if score <= params.confidence {
                    continue;
                }
                let (gx, gy) = ((cell % level.grid) as f32, (cell / level.grid) as f32);
                let cx = (2.0 * sigmoid(at(0)) - 0.5 + gx) * s;
                let cy = (2.0 * sigmoid(at(1)) - 0.5 + gy) * s;
                let w = (2.0 * sigmoid(at(2))).powi(2) * anchor_w;
                let h = (2.0 * sigmoid(at(3))).powi(2) * anchor_h;
                sink.push(cx, cy, w, h, class, score);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::bbox::BoundingBox;
    use crate::vision::config::{YOLOV5_ANCHORS, YoloLayout};
    use crate::vision::detect::yolo::decode::{Dropped, Layout, decode, layout_of_outputs};
    use crate::vision::detect::yolo::letterbox::Letterbox;
    use proptest::prelude::*;

    const CLASSES: usize = 3;
    const F: usize = 5 + CLASSES;

    fn anchors() -> Vec<Vec<f32>> {
        YOLOV5_ANCHORS.iter().map(|l| l.to_vec()).collect()
    }

    fn logit(p: f64) -> f32 {
        (p / (1.0 - p)).ln() as f32
    }

    /// A box to plant: the cell is the one holding its centre.
    struct Planted {
        level: usize,
        anchor: usize,
        /// `cx, cy, w, h` (input px).
        bbox: [f64; 4],
        obj: f64,
        probs: [f64; CLASSES],
    }

    /// Permuted `[1, 3, G, G, F]` tensors, one per level, for an `input` square: every
    /// logit −10 (σ ≈ 5·10⁻⁵), the planted boxes written as the inverse of the decode.
    fn permuted(input: usize, planted: &[Planted]) -> Vec<Vec<f32>> {
        let mut out: Vec<Vec<f32>> = (0..3)
            .map(|i| vec![-10.0; 3 * (input >> (3 + i)).pow(2) * F])
            .collect();
        for p in planted {
            let s = f64::from(8u32 << p.level);
            let g = input >> (3 + p.level);
            let [cx, cy, w, h] = p.bbox;
            let (gx, gy) = ((cx / s).floor(), (cy / s).floor());
            let anchor = YOLOV5_ANCHORS[p.level];
            let (aw, ah) = (
                f64::from(anchor[2 * p.anchor]),
                f64::from(anchor[2 * p.anchor + 1]),
            );
            // x = (2σ − 0.5 + g)·s  ⇒  σ = (x/s − g + 0.5)/2;  w = (2σ)²·a  ⇒  σ = √(w/a)/2.
            let values = [
                logit((cx / s - gx + 0.5) / 2.0),
                logit((cy / s - gy + 0.5) / 2.0),
                logit((w / aw).sqrt() / 2.0),
                logit((h / ah).sqrt() / 2.0),
                logit(p.obj),
            ];
            let base = ((p.anchor * g + gy as usize) * g + gx as usize) * F;
            out[p.level][base..base + 5].copy_from_slice(&values);
            for (c, &q) in p.probs.iter().enumerate() {
                out[p.level][base + 5 + c] = logit(q);
            }
        }
        out
    }

    /// The same values as `[1, 3·F, G, G]` (the convolution's order before the permute).
    fn channels(permuted: &[f32], g: usize) -> Vec<f32> {
        let mut out = vec![0.0; permuted.len()];
        for a in 0..3 {
            for cell in 0..g * g {
                for k in 0..F {
                    out[(a * F + k) * g * g + cell] = permuted[(a * g * g + cell) * F + k];
                }
            }
        }
        out
    }

    fn params(keep: &[bool]) -> DecodeParams<'_> {
        DecodeParams {
            confidence: 0.4,
            keep,
            nms_iou: 0.45,
            max_detections: 100,
        }
    }

    /// Decodes `tensors` (level order) given to the model in `order` (level of each output).
    fn run(
        tensors: &[Vec<f32>],
        order: [usize; 3],
        permuted_memory: bool,
        input: u32,
        keep: &[bool],
        dropped: &mut Dropped,
    ) -> Vec<super::super::decode::Candidate> {
        let shapes: Vec<Vec<i64>> = order
            .iter()
            .map(|&level| {
                let g = i64::from(input >> (3 + level));
                if permuted_memory {
                    vec![1, 3, g, g, F as i64]
                } else {
                    vec![1, 3 * F as i64, g, g]
                }
            })
            .collect();
        let layout = layout_of_outputs(&shapes, input, YoloLayout::Auto, Some(3), &anchors())
            .expect("raw heads");
        let model_outputs: Vec<Vec<f32>> = order
            .iter()
            .map(|&level| {
                if permuted_memory {
                    tensors[level].clone()
                } else {
                    channels(&tensors[level], input as usize >> (3 + level))
                }
            })
            .collect();
        let given: Vec<&[f32]> = layout
            .outputs()
            .iter()
            .map(|&i| model_outputs[i].as_slice())
            .collect();
        let lb = Letterbox::new(640, 480, input);
        decode(&given, &layout, &lb, &params(keep), dropped)
    }

    fn near(a: &BoundingBox, b: &BoundingBox) -> bool {
        [
            (a.xmin, b.xmin),
            (a.ymin, b.ymin),
            (a.xmax, b.xmax),
            (a.ymax, b.ymax),
        ]
        .iter()
        .all(|(x, y)| (x - y).abs() < 1e-3)
    }

    fn scene() -> Vec<Planted> {
        vec![
            // Orange, P3 anchor (16, 30).
            Planted {
                level: 0,
                anchor: 1,
                bbox: [100.0, 140.0, 20.0, 36.0],
                obj: 0.9,
                probs: [0.95, 0.02, 0.01],
            },
            // Its duplicate on another anchor, weaker: NMS removes it.
            Planted {
                level: 0,
                anchor: 0,
                bbox: [101.0, 141.0, 20.0, 34.0],
                obj: 0.8,
                probs: [0.9, 0.02, 0.01],
            },
            // Bowl, P5 anchor (116, 90).
            Planted {
                level: 2,
                anchor: 0,
                bbox: [200.0, 180.0, 150.0, 100.0],
                obj: 0.8,
                probs: [0.1, 0.2, 0.7],
            },
            // Bottle, P4 anchor (59, 119).
            Planted {
                level: 1,
                anchor: 2,
                bbox: [250.0, 100.0, 40.0, 150.0],
                obj: 0.7,
                probs: [0.001, 0.9, 0.001],
            },
            // Objectness below the threshold.
            Planted {
                level: 0,
                anchor: 2,
                bbox: [300.0, 200.0, 30.0, 20.0],
                obj: 0.3,
                probs: [0.99, 0.0001, 0.0001],
            },
            // Objectness above, objectness × class below (0.3).
            Planted {
                level: 1,
                anchor: 0,
                bbox: [60.0, 250.0, 30.0, 60.0],
                obj: 0.6,
                probs: [0.5, 0.0001, 0.0001],
            },
        ]
    }

    #[test]
    fn planted_boxes_decode_to_their_pixels_in_both_memory_layouts() {
        let tensors = permuted(320, &scene());
        // 640×480 into 320: scale ½, 40 px of padding above and below.
        let expected = [
            (0, 0.9 * 0.95, BoundingBox::new(180.0, 164.0, 220.0, 236.0)),
            (2, 0.8 * 0.7, BoundingBox::new(250.0, 180.0, 550.0, 380.0)),
            (1, 0.7 * 0.9, BoundingBox::new(460.0, 0.0, 540.0, 270.0)),
        ];
        for (permuted_memory, order) in [(true, [0, 1, 2]), (false, [2, 0, 1]), (true, [1, 2, 0])] {
            let mut d = Dropped::default();
            let got = run(&tensors, order, permuted_memory, 320, &[], &mut d);
            assert_eq!(got.len(), 3, "{permuted_memory} {order:?}: {got:?}");
            // NMS output is sorted by score: orange, bottle, bowl.
            for (g, e) in got.iter().zip([&expected[0], &expected[2], &expected[1]]) {
                assert_eq!(g.class, e.0, "{g:?}");
                assert!((f64::from(g.score) - e.1).abs() < 1e-5, "{g:?} vs {e:?}");
                assert!(near(&g.bbox, &e.2), "{g:?} vs {e:?}");
            }
            assert_eq!(d, Dropped::default());
        }
        // The class filter: only bowls.
        let mut d = Dropped::default();
        let got = run(
            &tensors,
            [0, 1, 2],
            false,
            320,
            &[false, false, true],
            &mut d,
        );
        assert_eq!(got.len(), 1, "{got:?}");
        assert_eq!(got[0].class, 2);
        assert!(near(&got[0].bbox, &expected[1].2));
    }

    #[test]
    fn nan_logits_are_dropped_and_counted() {
        let mut planted = scene();
        planted.truncate(1);
        // Entirely inside the top padding (input y < 40): degenerate after mapping.
        planted.push(Planted {
            level: 0,
            anchor: 0,
            bbox: [200.0, 20.0, 10.0, 10.0],
            obj: 0.9,
            probs: [0.9, 0.0, 0.0],
        });
        for (permuted_memory, order) in [(true, [0, 1, 2]), (false, [0, 1, 2])] {
            let mut tensors = permuted(320, &planted);
            let g = 40;
            let cell = |a: usize, x: usize, y: usize| ((a * g + y) * g + x) * F;
            tensors[0][cell(0, 5, 5) + 4] = f32::NAN; // objectness
            let c = cell(1, 6, 6);
            tensors[0][c + 4] = 3.0;
            tensors[0][c + 6] = f32::NAN; // a class
            let c = cell(2, 7, 7);
            tensors[0][c + 4] = 3.0;
            tensors[0][c + 5] = 3.0;
            tensors[0][c] = f32::NAN; // t_x
            let c = 30 * F; // stride 16, anchor 0, cell (10, 1): t_h
            tensors[1][c + 4] = 3.0;
            tensors[1][c + 5] = 3.0;
            tensors[1][c + 3] = f32::NAN;
            // Below the threshold, but NaN: still counted, as the v5 path does.
            tensors[2][4] = f32::NAN;
            let mut d = Dropped::default();
            let got = run(&tensors, order, permuted_memory, 320, &[], &mut d);
            assert_eq!(got.len(), 1, "{got:?}");
            assert_eq!(
                d,
                Dropped {
                    non_finite: 5,
                    degenerate: 1
                },
                "permuted {permuted_memory}"
            );
        }
    }

    #[test]
    fn short_outputs_decode_to_nothing() {
        let shapes = vec![
            vec![1, 3, 8, 8, 8],
            vec![1, 3, 4, 4, 8],
            vec![1, 3, 2, 2, 8],
        ];
        let layout =
            layout_of_outputs(&shapes, 64, YoloLayout::V5Raw, None, &anchors()).expect("raw");
        assert_eq!(layout.output_len(0), 3 * 64 * 8);
        assert_eq!(layout.output_len(3), 0);
        let full = vec![5.0f32; 3 * 64 * 8];
        let short = vec![5.0f32; 10];
        let lb = Letterbox::new(64, 64, 64);
        let mut d = Dropped::default();
        assert!(decode(&[&full, &short, &short], &layout, &lb, &params(&[]), &mut d).is_empty());
        assert!(decode(&[&full], &layout, &lb, &params(&[]), &mut d).is_empty());
        assert_eq!(d, Dropped::default());
    }

    #[test]
    fn heads_from_shapes() {
        let a = anchors();
        let permuted = vec![
            vec![1, 3, 80, 80, 85],
            vec![1, 3, 40, 40, 85],
            vec![1, 3, 20, 20, 85],
        ];
        let head = head_of(&permuted, 640, &a, None).expect("raw heads");
        assert_eq!(head.classes, 80);
        let summary: Vec<_> = head
            .levels
            .iter()
            .map(|l| (l.stride, l.grid, l.memory, l.output))
            .collect();
        assert_eq!(
            summary,
            [
                (8, 80, RawMemory::Permuted, 0),
                (16, 40, RawMemory::Permuted, 1),
                (32, 20, RawMemory::Permuted, 2)
            ]
        );
        assert_eq!(head.levels[2].anchors[2], [373.0, 326.0]);
        // Channel layout, outputs in another order.
        let chans = vec![
            vec![1, 255, 20, 20],
            vec![1, 255, 80, 80],
            vec![1, 255, 40, 40],
        ];
        let head = head_of(&chans, 640, &a, Some(80)).expect("raw heads");
        let outputs: Vec<_> = head.levels.iter().map(|l| (l.output, l.memory)).collect();
        assert_eq!(
            outputs,
            [
                (1, RawMemory::Channels),
                (2, RawMemory::Channels),
                (0, RawMemory::Channels)
            ]
        );
        // A P6 model: four levels, strides up to 64.
        let p6 = vec![
            vec![1, 3, 80, 80, 85],
            vec![1, 3, 40, 40, 85],
            vec![1, 3, 20, 20, 85],
            vec![1, 3, 10, 10, 85],
        ];
        let mut a6 = a.clone();
        a6.push(vec![436.0, 615.0, 739.0, 380.0, 925.0, 792.0]);
        let head = head_of(&p6, 640, &a6, None).expect("P6 heads");
        assert_eq!(head.levels[3].stride, 64);

        // An old export with the decoded tensor first and the raw heads after it.
        let mut both = vec![vec![1, 25200, 85]];
        both.extend(permuted.iter().cloned());
        assert_eq!(
            layout_of_outputs(&both, 640, YoloLayout::Auto, None, &a),
            Ok(Layout::V5 {
                anchors: 25200,
                classes: 80
            })
        );
        let Ok(Layout::V5Raw(head)) = layout_of_outputs(&both, 640, YoloLayout::V5Raw, None, &a)
        else {
            panic!("v5-raw takes the raw heads");
        };
        assert_eq!(head.levels[0].output, 1);
    }

    #[test]
    fn wrong_head_shapes_are_named_errors() {
        let a = anchors();
        let err = |shapes: Vec<Vec<i64>>, input: u32, classes: Option<usize>| {
            layout_of_outputs(&shapes, input, YoloLayout::Auto, classes, &a).expect_err("refused")
        };
        let e = err(
            vec![vec![1, 3, 80, 80, 85], vec![1, 3, 40, 40, 85]],
            640,
            None,
        );
        assert!(
            e.contains("[[1, 3, 80, 80, 85], [1, 3, 40, 40, 85]]"),
            "{e}"
        );
        assert!(e.contains("2 of the outputs"), "{e}");
        assert!(e.contains("G = 80, 40, 20"), "{e}");
        assert!(e.contains("[1, 4+classes, anchors] (v8)"), "{e}");
        // Grids that are not input/8, /16, /32.
        let e = err(
            vec![
                vec![1, 3, 7, 7, 8],
                vec![1, 3, 4, 4, 8],
                vec![1, 3, 2, 2, 8],
            ],
            64,
            None,
        );
        assert!(e.contains("7×7 grid"), "{e}");
        let cases = [
            vec![
                vec![1, 4, 8, 8, 8],
                vec![1, 3, 4, 4, 8],
                vec![1, 3, 2, 2, 8],
            ], // 4 anchors
            vec![
                vec![1, 3, 8, 8, 8],
                vec![1, 3, 4, 4, 9],
                vec![1, 3, 2, 2, 8],
            ], // classes differ
            vec![
                vec![1, 3, 8, 4, 8],
                vec![1, 3, 4, 4, 8],
                vec![1, 3, 2, 2, 8],
            ], // not square
            vec![
                vec![1, 3, -1, -1, 8],
                vec![1, 3, 4, 4, 8],
                vec![1, 3, 2, 2, 8],
            ], // dynamic
            vec![
                vec![1, 3, 8, 8, 8],
                vec![1, 3, 8, 8, 8],
                vec![1, 3, 2, 2, 8],
            ], // same grid
            vec![vec![1, 25, 8, 8], vec![1, 24, 4, 4], vec![1, 24, 2, 2]], // 25 channels
            vec![
                vec![1, 3, 8, 8, 5],
                vec![1, 3, 4, 4, 5],
                vec![1, 3, 2, 2, 5],
            ], // no classes
            vec![
                vec![2, 3, 8, 8, 8],
                vec![2, 3, 4, 4, 8],
                vec![2, 3, 2, 2, 8],
            ], // batch 2
        ];
        for shapes in cases {
            let e = err(shapes.clone(), 64, None);
            assert!(e.contains(&format!("{shapes:?}")), "{e}");
            assert!(e.contains("raw v5 heads"), "{e}");
        }
        // Right shapes, wrong number of configured class names.
        let ok = vec![
            vec![1, 3, 8, 8, 8],
            vec![1, 3, 4, 4, 8],
            vec![1, 3, 2, 2, 8],
        ];
        assert!(layout_of_outputs(&ok, 64, YoloLayout::Auto, Some(3), &a).is_ok());
        assert!(err(ok.clone(), 64, Some(4)).contains("3 classes but 4"));
        // v5 / v8 asked for, raw heads given: the single-tensor error.
        let e = layout_of_outputs(&ok, 64, YoloLayout::V8, None, &a).expect_err("refused");
        assert!(e.contains("raw v5 heads"), "{e}");
        // v5-raw asked for, one decoded tensor given.
        let e = layout_of_outputs(&[vec![1, 252, 8]], 64, YoloLayout::V5Raw, None, &a)
            .expect_err("refused");
        assert!(e.contains("0 of the outputs"), "{e}");
        assert!(layout_of_outputs(&[], 64, YoloLayout::Auto, None, &a).is_err());
    }

    proptest! {
        /// The logit shortcut never skips a cell the exact test keeps.
        #[test]
        fn the_objectness_floor_is_conservative(c in 0.0f32..=1.0, t in -30.0f32..30.0) {
            if t < objectness_floor(c) {
                prop_assert!(sigmoid(t) < c, "σ({t}) = {} ≥ {c}", sigmoid(t));
            }
        }

        /// Any box a cell/anchor can represent comes back where it was planted.
        #[test]
        fn planted_box_round_trips(
            level in 0usize..3,
            anchor in 0usize..3,
            fx in 0.0f64..1.0,
            fy in 0.0f64..1.0,
            sw in 0.1f64..3.9,
            sh in 0.1f64..3.9,
            permuted_memory: bool,
        ) {
            // 320 input from a 320×320 image: no letterbox scaling, no clipping inside.
            let s = f64::from(8u32 << level);
            let g = f64::from(320u32 >> (3 + level));
            let [aw, ah] = [
                f64::from(YOLOV5_ANCHORS[level][2 * anchor]),
                f64::from(YOLOV5_ANCHORS[level][2 * anchor + 1]),
            ];
            let cx = (fx * (g - 1.0)).floor() * s + s * (0.05 + 0.9 * fx.fract());
            let cy = (fy * (g - 1.0)).floor() * s + s * (0.05 + 0.9 * fy.fract());
            let p = Planted { level, anchor, bbox: [cx, cy, sw * aw, sh * ah], obj: 0.9, probs: [0.01, 0.95, 0.01] };
            let tensors = permuted(320, &[p]);
            let shapes: Vec<Vec<i64>> = (0..3).map(|l| {
                let g = i64::from(320u32 >> (3 + l));
                if permuted_memory { vec![1, 3, g, g, F as i64] } else { vec![1, 3 * F as i64, g, g] }
            }).collect();
            let layout = layout_of_outputs(&shapes, 320, YoloLayout::V5Raw, Some(3), &anchors()).expect("raw");
            let given: Vec<Vec<f32>> = (0..3).map(|l| if permuted_memory {
                tensors[l].clone()
            } else {
                channels(&tensors[l], 320 >> (3 + l))
            }).collect();
            let given: Vec<&[f32]> = given.iter().map(Vec::as_slice).collect();
            let mut d = Dropped::default();
            let got = decode(&given, &layout, &Letterbox::new(320, 320, 320), &params(&[]), &mut d);
            prop_assert_eq!(got.len(), 1);
            let want = BoundingBox::from_centre(cx, cy, sw * aw, sh * ah).clipped(320.0, 320.0);
            prop_assert!(near(&got[0].bbox, &want) || !want.is_valid(), "{:?} vs {:?}", got[0].bbox, want);
            prop_assert_eq!(got[0].class, 1);
            prop_assert!((got[0].score - 0.9 * 0.95).abs() < 1e-5);
        }
    }
}
