//! Decoding of YOLO ONNX outputs (pure Rust, no runtime needed).
//!
//! Layouts, told apart by the outputs' count and shapes (SPEC §3):
//! - **YOLOv8** (anchor-free): `[1, 4 + C, A]`, per anchor `cx, cy, w, h` (input px) and
//!   `C` class scores (already sigmoid); score = `max_c s_c`.
//! - **YOLOv5**: `[1, A, 5 + C]`, per anchor `cx, cy, w, h, objectness, C class
//!   probabilities` (the export's Detect layer has already applied the grid/anchor
//!   decoding and the sigmoids); score = `obj·max_c p_c`.
//! - **YOLOv5 raw heads**: one logit tensor per stride, `[1, 3, S/s, S/s, 5 + C]` or
//!   `[1, 3·(5 + C), S/s, S/s]`, decoded with the anchors ([`super::raw_head`]).
//!
//! With the class count `C` known (from the configured names), the layout whose size
//! matches is taken; otherwise the longer axis is the anchor axis (`A` is in the
//! thousands, `4 + C` / `5 + C` below a few hundred). A first output of rank 4 or 5
//! means raw heads. Then: confidence threshold, class filter, drop non-finite and
//! degenerate boxes (counted), map back through the letterbox, per-class greedy NMS at
//! IoU `τ`, at most `max_detections` boxes.

use super::letterbox::Letterbox;
use super::raw_head::{self, RawHead};
use crate::vision::bbox::BoundingBox;

/// An output layout.
#[derive(Debug, Clone, PartialEq)]
pub enum Layout {
    /// `[1, A, 5 + classes]`.
    V5 {
        /// Anchors.
        anchors: usize,
        /// Classes.
        classes: usize,
    },
    /// `[1, 4 + classes, A]`.
    V8 {
        /// Anchors.
        anchors: usize,
        /// Classes.
        classes: usize,
    },
    /// Raw YOLOv5 heads, one output per stride.
    V5Raw(RawHead),
}

impl Layout {
    /// Number of classes.
    pub fn classes(&self) -> usize {
        match self {
            Layout::V5 { classes, .. } | Layout::V8 { classes, .. } => *classes,
            Layout::V5Raw(head) => head.classes,
        }
    }

    /// Indices of the model outputs that are decoded, in the order [`decode`] takes them.
    pub fn outputs(&self) -> Vec<usize> {
        match self {
            Layout::V5 { .. } | Layout::V8 { .. } => vec![0],
            Layout::V5Raw(head) => head.levels.iter().map(|l| l.output).collect(),
        }
    }

    /// Number of values the `i`-th decoded output holds (0 past the last).
    pub fn output_len(&self, i: usize) -> usize {
        match (self, i) {
            (Layout::V5 { anchors, classes }, 0) => anchors * (5 + classes),
            (Layout::V8 { anchors, classes }, 0) => anchors * (4 + classes),
            (Layout::V5Raw(head), i) => head.levels.get(i).map_or(0, |l| l.len(head.classes)),
            _ => 0,
        }
    }
}

/// Which layout a configuration asks for.
pub use crate::vision::config::YoloLayout as LayoutChoice;

/// Decides the layout of an output of shape `shape`.
pub fn layout_of(
    shape: &[i64],
    choice: LayoutChoice,
    classes: Option<usize>,
) -> Result<Layout, String> {
    let dims: Vec<i64> = match shape {
        [1, a, b] => vec![*a, *b],
        [a, b] => vec![*a, *b],
        _ => {
            return Err(format!(
                "output shape {shape:?} is not a YOLO output; expected [1, 4+classes, anchors] (v8) or [1, anchors, 5+classes] (v5), or raw v5 heads [1, 3, G, G, 5+classes] / [1, 3·(5+classes), G, G] (one per stride)"
            ));
        }
    };
    let (a, b) = (dims[0], dims[1]);
    if a <= 0 || b <= 0 {
        return Err(format!(
            "output shape {shape:?} has dynamic or empty axes; export the model with a fixed input size"
        ));
    }
    let (a, b) = (a as usize, b as usize);
    let v8 = |features: usize, anchors: usize| {
        (features > 4).then_some(Layout::V8 {
            anchors,
            classes: features - 4,
        })
    };
    let v5 = |anchors: usize, features: usize| {
        (features > 5).then_some(Layout::V5 {
            anchors,
            classes: features - 5,
        })
    };
    let guess = match choice {
        LayoutChoice::V8 => v8(a, b),
        LayoutChoice::V5 => v5(a, b),
        LayoutChoice::V5Raw => None,
        LayoutChoice::Auto => match classes {
            Some(c) if a == 4 + c => v8(a, b),
            Some(c) if b == 5 + c => v5(a, b),
            Some(_) => None,
            None if a < b => v8(a, b),
            None => v5(a, b),
        },
    };
    let layout = guess.ok_or_else(|| {
        format!(
            "output shape {shape:?} fits neither [1, 4+classes, anchors] (v8) nor [1, anchors, 5+classes] (v5){}; a model with raw v5 heads has one output per stride (layout = \"v5-raw\")",
            classes.map_or(String::new(), |c| format!(" with the {c} configured class names"))
        )
    })?;
    if let Some(c) = classes
        && layout.classes() != c
    {
        return Err(format!(
            "output shape {shape:?} has {} classes but {c} class names are configured",
            layout.classes()
        ));
    }
    Ok(layout)
}

/// Decides the layout from the shapes of all the model's outputs (in model order):
/// `v5` / `v8` read the first output, `v5-raw` the rank-4/5 outputs with `anchors`
/// (`detector.yolo.anchors`) on an `input_size` square input; `auto` takes raw heads
/// when the first output has rank 4 or 5, else the first output alone.
pub fn layout_of_outputs(
    shapes: &[Vec<i64>],
    input_size: u32,
    choice: LayoutChoice,
    classes: Option<usize>,
    anchors: &[Vec<f32>],
) -> Result<Layout, String> {
    let Some(first) = shapes.first() else {
        return Err("the model has no outputs".into());
    };
    let raw = choice == LayoutChoice::V5Raw
        || (choice == LayoutChoice::Auto && matches!(first.len(), 4 | 5));
    if !raw {
        return layout_of(first, choice, classes);
    }
    raw_head::head_of(shapes, input_size, anchors, classes)
        .map(Layout::V5Raw)
        .map_err(|why| {
            format!(
                "outputs {shapes:?} fit no YOLO layout ({why}); expected one output \
                 [1, 4+classes, anchors] (v8) or [1, anchors, 5+classes] (v5), or {}",
                raw_head::expected_heads(input_size, anchors)
            )
        })
}

/// A decoded box before NMS, in image pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Class index.
    pub class: usize,
    /// Score in `[0, 1]`.
    pub score: f32,
    /// Box (px of the original image).
    pub bbox: BoundingBox,
}

/// Counts of raw boxes thrown away.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Dropped {
    /// NaN / infinite coordinates or score.
    pub non_finite: u64,
    /// Width or height ≤ 0, or nothing left after NMS and clipping to the image.
    pub degenerate: u64,
}

/// Parameters of [`decode`].
#[derive(Debug, Clone)]
pub struct DecodeParams<'a> {
    /// Minimum score.
    pub confidence: f32,
    /// `keep[c]`: whether class `c` is reported (empty = all).
    pub keep: &'a [bool],
    /// IoU of NMS.
    pub nms_iou: f32,
    /// Boxes at most.
    pub max_detections: usize,
}

impl DecodeParams<'_> {
    /// Whether class `c` passes the class filter.
    pub(super) fn keeps(&self, c: usize) -> bool {
        self.keep.is_empty() || self.keep.get(c).copied().unwrap_or(false)
    }
}

/// A box whose class values hold a NaN.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct NanValue;

/// The kept class (`c`: the `c`-th of `values`) with the highest value, `Ok(None)` when
/// the class filter keeps none, `Err` when a value is NaN.
#[inline]
pub(super) fn best_class(
    values: impl Iterator<Item = f32>,
    params: &DecodeParams<'_>,
) -> Result<Option<(usize, f32)>, NanValue> {
    let mut best = (usize::MAX, f32::NEG_INFINITY);
    let mut nan = false;
    for (c, v) in values.enumerate() {
        if v.is_nan() {
            nan = true;
        } else if params.keeps(c) && v > best.1 {
            best = (c, v);
        }
    }
    if nan {
        Err(NanValue)
    } else {
        Ok((best.0 != usize::MAX).then_some(best))
    }
}

/// Collects the boxes of one frame: drops (and counts) non-finite and degenerate ones,
/// maps the rest from input pixels back through the letterbox.
pub(super) struct CandidateSink<'a> {
    letterbox: &'a Letterbox,
    dropped: &'a mut Dropped,
    cands: Vec<Candidate>,
}

impl CandidateSink<'_> {
    /// Counts a box whose values hold a NaN.
    pub(super) fn non_finite(&mut self) {
        self.dropped.non_finite += 1;
    }

    /// A box `cx, cy, w, h` in input pixels.
    pub(super) fn push(&mut self, cx: f32, cy: f32, w: f32, h: f32, class: usize, score: f32) {
        if !(cx.is_finite()
            && cy.is_finite()
            && w.is_finite()
            && h.is_finite()
            && score.is_finite())
        {
            self.dropped.non_finite += 1;
            return;
        }
        if w <= 0.0 || h <= 0.0 {
            self.dropped.degenerate += 1;
            return;
        }
        let b = BoundingBox::from_centre(f64::from(cx), f64::from(cy), f64::from(w), f64::from(h));
        // Not clipped yet: NMS compares the boxes as the network gave them (ultralytics'
        // `non_max_suppression` runs before `scale_boxes` clips), clipping comes after.
        let b = self.letterbox.to_image_unclipped(&b);
        if !b.is_valid() {
            self.dropped.degenerate += 1;
            return;
        }
        self.cands.push(Candidate {
            class,
            score: score.min(1.0),
            bbox: b,
        });
    }
}

/// Boxes above the threshold (strictly, as ultralytics and YOLOv5 filter), mapped back
/// through `letterbox` without clipping, NMS, then clipped to the image.
///
/// `outputs` are the tensors of [`Layout::outputs`], in that order. Outputs shorter
/// than the layout decode to nothing.
pub fn decode(
    outputs: &[&[f32]],
    layout: &Layout,
    letterbox: &Letterbox,
    params: &DecodeParams<'_>,
    dropped: &mut Dropped,
) -> Vec<Candidate> {
    let mut sink = CandidateSink {
        letterbox,
        dropped,
        cands: Vec::new(),
    };
    let output = outputs.first().copied().unwrap_or_default();
    match *layout {
        Layout::V5Raw(ref head) => raw_head::decode_heads(outputs, head, params, &mut sink),
        _ if output.len() < layout.output_len(0) => {}
        Layout::V8 { anchors, classes } => {
            let at = |f: usize, a: usize| output[f * anchors + a];
            for a in 0..anchors {
                let (class, score) = match best_class((0..classes).map(|c| at(4 + c, a)), params) {
                    Err(NanValue) => {
                        sink.non_finite();
                        continue;
                    }
                    Ok(Some(best)) if best.1 > params.confidence => best,
                    Ok(_) => continue,
                };
                sink.push(at(0, a), at(1, a), at(2, a), at(3, a), class, score);
            }
        }
        Layout::V5 { anchors, classes } => {
            let f = 5 + classes;
            for a in 0..anchors {
                let row = &output[a * f..(a + 1) * f];
                let obj = row[4];
                if obj.is_nan() {
                    sink.non_finite();
                    continue;
                }
                if obj <= params.confidence {
                    continue;
                }
                let (class, p) = match best_class(row[5..].iter().copied(), params) {
                    Err(NanValue) => {
                        sink.non_finite();
                        continue;
                    }
                    Ok(Some(best)) => best,
                    Ok(None) => continue,
                };
                let score = obj * p;
                if score <= params.confidence {
                    continue;
                }
                sink.push(row[0], row[1], row[2], row[3], class, score);
            }
        }
    }
    let CandidateSink { cands, dropped, .. } = sink;
    let mut kept = nms(cands, params.nms_iou, params.max_detections);
    // Clip after NMS (ultralytics' `scale_boxes` → `clip_boxes`); a box wholly outside the
    // image (in the letterbox padding) has nothing left and is dropped here.
    kept.retain_mut(|c| {
        c.bbox = letterbox.clip(&c.bbox);
        let valid = c.bbox.is_valid();
        if !valid {
            dropped.degenerate += 1;
        }
        valid
    });
    kept
}

/// Greedy per-class non-maximum suppression: highest score first, a box is dropped when
/// its IoU with a kept box of the same class exceeds `iou`.
pub fn nms(mut cands: Vec<Candidate>, iou: f32, max: usize) -> Vec<Candidate> {
    cands.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut kept: Vec<Candidate> = Vec::new();
    for c in cands {
        if kept.len() >= max {
            break;
        }
        if kept
            .iter()
            .any(|k| k.class == c.class && k.bbox.iou(&c.bbox) > f64::from(iou))
        {
            continue;
        }
        kept.push(c);
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    const CLASSES: usize = 3;

    /// A v8 tensor [1, 4+C, A] with the given anchors: (cx, cy, w, h, scores).
    fn v8(anchors: &[([f32; 4], [f32; CLASSES])], total: usize) -> Vec<f32> {
        let f = 4 + CLASSES;
        let mut out = vec![0.0; f * total];
        for (a, (b, s)) in anchors.iter().enumerate() {
            for k in 0..4 {
                out[k * total + a] = b[k];
            }
            for c in 0..CLASSES {
                out[(4 + c) * total + a] = s[c];
            }
        }
        out
    }

    /// A v5 tensor [1, A, 5+C].
    fn v5(anchors: &[([f32; 4], f32, [f32; CLASSES])], total: usize) -> Vec<f32> {
        let f = 5 + CLASSES;
        let mut out = vec![0.0; f * total];
        for (a, (b, obj, p)) in anchors.iter().enumerate() {
            out[a * f..a * f + 4].copy_from_slice(b);
            out[a * f + 4] = *obj;
            out[a * f + 5..a * f + 5 + CLASSES].copy_from_slice(p);
        }
        out
    }

    fn params(keep: &[bool]) -> DecodeParams<'_> {
        DecodeParams {
            confidence: 0.25,
            keep,
            nms_iou: 0.45,
            max_detections: 100,
        }
    }

    #[test]
    fn layouts_from_shapes() {
        assert_eq!(
            layout_of(&[1, 84, 8400], LayoutChoice::Auto, None),
            Ok(Layout::V8 {
                anchors: 8400,
                classes: 80
            })
        );
        assert_eq!(
            layout_of(&[1, 25200, 85], LayoutChoice::Auto, None),
            Ok(Layout::V5 {
                anchors: 25200,
                classes: 80
            })
        );
        assert_eq!(
            layout_of(&[1, 7, 2100], LayoutChoice::Auto, Some(3)),
            Ok(Layout::V8 {
                anchors: 2100,
                classes: 3
            })
        );
        // The class count decides even when the anchor axis is short.
        assert_eq!(
            layout_of(&[1, 6, 8], LayoutChoice::Auto, Some(3)),
            Ok(Layout::V5 {
                anchors: 6,
                classes: 3
            })
        );
        assert!(layout_of(&[1, 84, 8400], LayoutChoice::Auto, Some(3)).is_err());
        assert!(layout_of(&[1, 3, 80, 80, 85], LayoutChoice::Auto, None).is_err());
        assert!(layout_of(&[1, -1, 85], LayoutChoice::Auto, None).is_err());
        assert!(layout_of(&[1, 4, 100], LayoutChoice::V8, None).is_err());
        assert!(layout_of(&[2, 84, 8400], LayoutChoice::Auto, None).is_err());
    }

    #[test]
    fn v8_and_v5_decode_to_the_same_boxes() {
        let lb = Letterbox::new(640, 480, 320);
        // Input px: orange at (100, 140) 40×40 and a weaker bowl at (200, 100).
        let o8 = v8(
            &[
                ([100.0, 140.0, 40.0, 40.0], [0.9, 0.05, 0.0]),
                ([101.0, 141.0, 42.0, 40.0], [0.8, 0.0, 0.0]), // duplicate → NMS
                ([200.0, 100.0, 60.0, 30.0], [0.0, 0.1, 0.6]),
                ([50.0, 50.0, 10.0, 10.0], [0.1, 0.1, 0.1]), // below threshold
            ],
            50,
        );
        let o5 = v5(
            &[
                ([100.0, 140.0, 40.0, 40.0], 1.0, [0.9, 0.05, 0.0]),
                ([101.0, 141.0, 42.0, 40.0], 0.9, [0.89, 0.0, 0.0]),
                ([200.0, 100.0, 60.0, 30.0], 0.75, [0.0, 0.1, 0.8]),
                ([50.0, 50.0, 10.0, 10.0], 0.2, [0.9, 0.1, 0.1]),
            ],
            50,
        );
        let mut d = Dropped::default();
        let a = decode(
            &[&o8],
            &Layout::V8 {
                anchors: 50,
                classes: 3,
            },
            &lb,
            &params(&[]),
            &mut d,
        );
        let b = decode(
            &[&o5],
            &Layout::V5 {
                anchors: 50,
                classes: 3,
            },
            &lb,
            &params(&[]),
            &mut d,
        );
        for r in [&a, &b] {
            assert_eq!(r.len(), 2, "{r:?}");
            assert_eq!(r[0].class, 0);
            // Mapped back: (100 − 0)/0.5 = 200, (140 − 40)/0.5 = 200, 80 px.
            assert_eq!(r[0].bbox, BoundingBox::new(160.0, 160.0, 240.0, 240.0));
            assert_eq!(r[1].class, 2);
            assert!((r[1].score - 0.6).abs() < 1e-6);
        }
        assert_eq!(d, Dropped::default());
        // Class filter: only bowls.
        let keep = [false, false, true];
        let c = decode(
            &[&o8],
            &Layout::V8 {
                anchors: 50,
                classes: 3,
            },
            &lb,
            &params(&keep),
            &mut d,
        );
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].class, 2);
    }

    #[test]
    fn nan_and_degenerate_boxes_are_dropped_and_counted() {
        let lb = Letterbox::new(640, 480, 320);
        let o8 = v8(
            &[
                ([f32::NAN, 140.0, 40.0, 40.0], [0.9, 0.0, 0.0]),
                ([100.0, 140.0, 40.0, 40.0], [f32::NAN, 0.0, 0.0]),
                ([100.0, 140.0, 0.0, 40.0], [0.9, 0.0, 0.0]),
                ([100.0, 140.0, -5.0, 40.0], [0.9, 0.0, 0.0]),
                ([100.0, 10.0, 40.0, 20.0], [0.9, 0.0, 0.0]), // entirely in the padding
                ([100.0, 140.0, f32::INFINITY, 40.0], [0.9, 0.0, 0.0]),
                ([150.0, 140.0, 40.0, 40.0], [0.9, 0.0, 0.0]), // the one good box
            ],
            10,
        );
        let mut d = Dropped::default();
        let r = decode(
            &[&o8],
            &Layout::V8 {
                anchors: 10,
                classes: 3,
            },
            &lb,
            &params(&[]),
            &mut d,
        );
        assert_eq!(r.len(), 1);
        assert_eq!(
            d,
            Dropped {
                non_finite: 3,
                degenerate: 3
            }
        );
        // A too-short output decodes to nothing instead of reading out of bounds.
        assert!(
            decode(
                &[&o8[..5]],
                &Layout::V8 {
                    anchors: 10,
                    classes: 3
                },
                &lb,
                &params(&[]),
                &mut d
            )
            .is_empty()
        );
    }

    #[test]
    fn nms_runs_on_unclipped_boxes_and_clips_after_as_ultralytics_does() {
        // 640×480 into 320: scale 0.5, no padding in x. Box A reaches 50 input px past the
        // left border (input x −50..30), box B is input x 0..30 at the same height.
        // Unclipped IoU = 30/80 = 0.375 < 0.45: both are kept. Clipping first (the old
        // order) made A = B (IoU 1) and suppressed B.
        let lb = Letterbox::new(640, 480, 320);
        let o8 = v8(
            &[
                ([-10.0, 160.0, 80.0, 40.0], [0.9, 0.0, 0.0]),
                ([15.0, 160.0, 30.0, 40.0], [0.8, 0.0, 0.0]),
                ([200.0, 160.0, 30.0, 40.0], [0.25, 0.0, 0.0]), // at the threshold: not kept
            ],
            10,
        );
        let mut d = Dropped::default();
        let layout = Layout::V8 {
            anchors: 10,
            classes: 3,
        };
        let r = decode(&[&o8], &layout, &lb, &params(&[]), &mut d);
        assert_eq!(r.len(), 2, "{r:?}");
        // Both clipped after NMS: A's image x −100..60 becomes 0..60.
        assert_eq!(r[0].bbox, BoundingBox::new(0.0, 200.0, 60.0, 280.0));
        assert_eq!(r[1].bbox, BoundingBox::new(0.0, 200.0, 60.0, 280.0));
        assert_eq!(d, Dropped::default());
    }

    #[test]
    fn nms_keeps_overlapping_boxes_of_other_classes() {
        let b = BoundingBox::new(0.0, 0.0, 10.0, 10.0);
        let c = |class, score| Candidate {
            class,
            score,
            bbox: b,
        };
        let kept = nms(vec![c(0, 0.5), c(1, 0.9), c(0, 0.7)], 0.45, 10);
        assert_eq!(kept.len(), 2);
        assert_eq!((kept[0].class, kept[1].class), (1, 0));
        assert_eq!(kept[1].score, 0.7);
        assert_eq!(nms(vec![c(0, 0.5), c(1, 0.9)], 0.45, 1).len(), 1);
    }
}
