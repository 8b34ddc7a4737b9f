//! Decoding of YOLO ONNX outputs (pure Rust, no runtime needed).
//!
//! Layouts, told apart by the output shape (SPEC §3):
//! - **YOLOv8** (anchor-free): `[1, 4 + C, A]`, per anchor `cx, cy, w, h` (input px) and
//!   `C` class scores (already sigmoid); score = `max_c s_c`.
//! - **YOLOv5**: `[1, A, 5 + C]`, per anchor `cx, cy, w, h, objectness, C class
//!   probabilities` (the export's Detect layer has already applied the grid/anchor decoding
//!   and the sigmoids); score = `obj·max_c p_c`.
//!
//! With the class count `C` known (from the configured names), the layout whose size
//! matches is taken; otherwise the longer axis is the anchor axis (`A` is in the
//! thousands, `4 + C` / `5 + C` below a few hundred). Then: confidence threshold, class
//! filter, drop non-finite and degenerate boxes (counted), map back through the
//! letterbox, per-class greedy NMS at IoU `τ`, at most `max_detections` boxes.

use super::letterbox::Letterbox;
use crate::vision::bbox::BoundingBox;

/// An output layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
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
}

impl Layout {
    /// Number of classes.
    pub fn classes(&self) -> usize {
        match *self {
            Layout::V5 { classes, .. } | Layout::V8 { classes, .. } => classes,
        }
    }

    /// Number of values the output holds.
    pub fn len(&self) -> usize {
        match *self {
            Layout::V5 { anchors, classes } => anchors * (5 + classes),
            Layout::V8 { anchors, classes } => anchors * (4 + classes),
        }
    }

    /// Whether the output holds no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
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
                "output shape {shape:?} is not a YOLO output; expected [1, 4+classes, anchors] (v8) or [1, anchors, 5+classes] (v5)"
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
            "output shape {shape:?} fits neither [1, 4+classes, anchors] (v8) nor [1, anchors, 5+classes] (v5){}",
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
    /// Width or height ≤ 0, or nothing left after clipping to the image.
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

/// Boxes above the threshold, mapped back through `letterbox`, after NMS.
pub fn decode(
    output: &[f32],
    layout: Layout,
    letterbox: &Letterbox,
    params: &DecodeParams<'_>,
    dropped: &mut Dropped,
) -> Vec<Candidate> {
    let mut cands = Vec::new();
    if output.len() < layout.len() {
        return cands;
    }
    let keep = |c: usize| params.keep.is_empty() || params.keep.get(c).copied().unwrap_or(false);
    let mut push = |cx: f32, cy: f32, w: f32, h: f32, class: usize, score: f32| {
        if !(cx.is_finite()
            && cy.is_finite()
            && w.is_finite()
            && h.is_finite()
            && score.is_finite())
        {
            dropped.non_finite += 1;
            return;
        }
        if w <= 0.0 || h <= 0.0 {
            dropped.degenerate += 1;
            return;
        }
        let b = BoundingBox::from_centre(f64::from(cx), f64::from(cy), f64::from(w), f64::from(h));
        let b = letterbox.to_image(&b);
        if !b.is_valid() {
            dropped.degenerate += 1;
            return;
        }
        cands.push(Candidate {
            class,
            score: score.min(1.0),
            bbox: b,
        });
    };
    match layout {
        Layout::V8 { anchors, classes } => {
            let at = |f: usize, a: usize| output[f * anchors + a];
            for a in 0..anchors {
                let mut best = (usize::MAX, f32::NEG_INFINITY);
                let mut nan = false;
                for c in 0..classes {
                    let s = at(4 + c, a);
                    if s.is_nan() {
                        nan = true;
                    } else if keep(c) && s > best.1 {
                        best = (c, s);
                    }
                }
                if nan {
                    push(f32::NAN, 0.0, 0.0, 0.0, 0, f32::NAN);
                    continue;
                }
                if best.0 == usize::MAX || best.1 < params.confidence {
                    continue;
                }
                push(at(0, a), at(1, a), at(2, a), at(3, a), best.0, best.1);
            }
        }
        Layout::V5 { anchors, classes } => {
            let f = 5 + classes;
            for a in 0..anchors {
                let row = &output[a * f..(a + 1) * f];
                let obj = row[4];
                if obj.is_nan() {
                    push(f32::NAN, 0.0, 0.0, 0.0, 0, f32::NAN);
                    continue;
                }
                if obj < params.confidence {
                    continue;
                }
                let mut best = (usize::MAX, f32::NEG_INFINITY);
                let mut nan = false;
                for (c, &p) in row[5..].iter().enumerate() {
                    if p.is_nan() {
                        nan = true;
                    } else if keep(c) && p > best.1 {
                        best = (c, p);
                    }
                }
                if nan {
                    push(f32::NAN, 0.0, 0.0, 0.0, 0, f32::NAN);
                    continue;
                }
                let score = obj * best.1;
                if best.0 == usize::MAX || score < params.confidence {
                    continue;
                }
                push(row[0], row[1], row[2], row[3], best.0, score);
            }
        }
    }
    nms(cands, params.nms_iou, params.max_detections)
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
            &o8,
            Layout::V8 {
                anchors: 50,
                classes: 3,
            },
            &lb,
            &params(&[]),
            &mut d,
        );
        let b = decode(
            &o5,
            Layout::V5 {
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
            &o8,
            Layout::V8 {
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
            &o8,
            Layout::V8 {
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
                &o8[..5],
                Layout::V8 {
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
