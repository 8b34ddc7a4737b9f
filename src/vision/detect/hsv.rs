//! HSV colour detector (paper B §5.2's classical baseline): each pixel gets the first
//! class whose HSV box contains it, 4-connected pixels of one class form blobs
//! (two-pass labelling with union-find), and the largest blob of each class of at least
//! `min_area_px` pixels is reported.
//!
//! `V = max(R, G, B)`, `S = (V − min)/V`, `H = 60°·(…)` in `[0, 360)` (the usual hexcone
//! model, RGB scaled to `[0, 1]`). A hue range with `hue_min > hue_max` wraps through 0°.
//! Score = the blob's share of its box (a filled disc gives π/4).

use super::{DetectError, Detection, Detector, DetectorStats, check_frame};
use crate::vision::bbox::BoundingBox;
use crate::vision::config::HsvClassConfig;
use crate::vision::frame::ImageFrame;

/// `(h in degrees, s, v)` of an RGB8 pixel.
pub fn rgb_to_hsv(r: u8, g: u8, b: u8) -> (f32, f32, f32) {
    let (r, g, b) = (
        f32::from(r) / 255.0,
        f32::from(g) / 255.0,
        f32::from(b) / 255.0,
    );
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let d = max - min;
    let s = if max > 0.0 { d / max } else { 0.0 };
    let h = if d <= 0.0 {
        0.0
    } else if max == r {
        60.0 * ((g - b) / d).rem_euclid(6.0)
    } else if max == g {
        60.0 * ((b - r) / d + 2.0)
    } else {
        60.0 * ((r - g) / d + 4.0)
    };
    (h, s, max)
}

/// Detector of coloured blobs.
#[derive(Debug, Clone)]
pub struct HsvDetector {
    ranges: Vec<HsvClassConfig>,
    names: Vec<String>,
    /// Colour class of each 5-bit-per-channel RGB cube cell (255 = none): the HSV test
    /// done once per cell instead of once per pixel.
    lut: Vec<u8>,
    labels: Vec<u32>,
    parent: Vec<u32>,
    stats: DetectorStats,
}

const NONE: u8 = u8::MAX;

impl HsvDetector {
    /// One class per `[[detector.hsv]]` entry; with a non-empty `keep`, other classes are
    /// not reported.
    pub fn new(ranges: &[HsvClassConfig], keep: &[String]) -> Result<Self, DetectError> {
        let ranges: Vec<HsvClassConfig> = ranges
            .iter()
            .filter(|r| keep.is_empty() || keep.contains(&r.class))
            .cloned()
            .collect();
        if ranges.is_empty() {
            return Err(DetectError::Config(
                "the HSV detector has no class to look for: add [[detector.hsv]] entries \
                 whose class is in detector.classes"
                    .into(),
            ));
        }
        if ranges.len() >= usize::from(NONE) {
            return Err(DetectError::Config("at most 254 HSV classes".into()));
        }
        let names = ranges.iter().map(|r| r.class.clone()).collect();
        // Quantizing to 5 bits per channel moves a colour by at most 4/255 per channel,
        // far below the width of any useful HSV box.
        let mut lut = vec![NONE; 1 << 15];
        for (i, slot) in lut.iter_mut().enumerate() {
            let q = |s: usize| (((i >> s) & 31) as u8) << 3 | 4;
            let (h, s, v) = rgb_to_hsv(q(10), q(5), q(0));
            if let Some(k) = ranges.iter().position(|r| in_range(r, h, s, v)) {
                *slot = k as u8;
            }
        }
        Ok(HsvDetector {
            ranges,
            names,
            lut,
            labels: Vec::new(),
            parent: Vec::new(),
            stats: DetectorStats::default(),
        })
    }
}

fn in_range(r: &HsvClassConfig, h: f32, s: f32, v: f32) -> bool {
    let hue_ok = if r.hue_min <= r.hue_max {
        h >= r.hue_min && h <= r.hue_max
    } else {
        h >= r.hue_min || h <= r.hue_max
    };
    hue_ok && s >= r.saturation_min && s <= r.saturation_max && v >= r.value_min && v <= r.value_max
}

fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let p = parent[x as usize];
        parent[x as usize] = parent[p as usize];
        x = p;
    }
    x
}

impl Detector for HsvDetector {
    fn detect(&mut self, frame: &ImageFrame) -> Result<Vec<Detection>, DetectError> {
        if let Err(e) = check_frame(frame) {
            self.stats.bad_frames += 1;
            return Err(e);
        }
        self.stats.frames += 1;
        let (w, h) = (frame.width as usize, frame.height as usize);
        let class_of = |i: usize| {
            let p = &frame.data[i * 3..i * 3 + 3];
            let idx = (usize::from(p[0] >> 3) << 10)
                | (usize::from(p[1] >> 3) << 5)
                | usize::from(p[2] >> 3);
            self.lut[idx]
        };
        let classes: Vec<u8> = (0..w * h).map(class_of).collect();
        self.labels.clear();
        self.labels.resize(w * h, 0);
        self.parent.clear();
        self.parent.push(0);
        // Pass 1: provisional labels, union of left and upper neighbours of the same class.
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                let c = classes[i];
                if c == NONE {
                    continue;
                }
                let left = (x > 0 && classes[i - 1] == c).then(|| self.labels[i - 1]);
                let up = (y > 0 && classes[i - w] == c).then(|| self.labels[i - w]);
                let label = match (left, up) {
                    (None, None) => {
                        let l = self.parent.len() as u32;
                        self.parent.push(l);
                        l
                    }
                    (Some(a), None) | (None, Some(a)) => a,
                    (Some(a), Some(b)) => {
                        let (ra, rb) = (find(&mut self.parent, a), find(&mut self.parent, b));
                        let (lo, hi) = (ra.min(rb), ra.max(rb));
                        self.parent[hi as usize] = lo;
                        lo
                    }
                };
                self.labels[i] = label;
            }
        }
        // Pass 2: area and extent per root.
        let n = self.parent.len();
        let mut area = vec![0usize; n];
        let mut ext = vec![(usize::MAX, usize::MAX, 0usize, 0usize); n];
        let mut class_of_root = vec![NONE; n];
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                let l = self.labels[i];
                if l == 0 {
                    continue;
                }
                let r = find(&mut self.parent, l) as usize;
                area[r] += 1;
                class_of_root[r] = classes[i];
                let e = &mut ext[r];
                e.0 = e.0.min(x);
                e.1 = e.1.min(y);
                e.2 = e.2.max(x);
                e.3 = e.3.max(y);
            }
        }
        let mut best: Vec<Option<usize>> = vec![None; self.ranges.len()];
        for r in 1..n {
            let c = class_of_root[r];
            if c == NONE || area[r] < self.ranges[usize::from(c)].min_area_px as usize {
                continue;
            }
            let slot = &mut best[usize::from(c)];
            if slot.is_none_or(|b| area[r] > area[b]) {
                *slot = Some(r);
            }
        }
        Ok(best
            .iter()
            .enumerate()
            .filter_map(|(c, r)| {
                let r = (*r)?;
                let (x0, y0, x1, y1) = ext[r];
                let bbox = BoundingBox::new(x0 as f64, y0 as f64, (x1 + 1) as f64, (y1 + 1) as f64);
                Some(Detection {
                    class: self.names[c].clone(),
                    class_id: c,
                    score: (area[r] as f64 / bbox.area()).min(1.0) as f32,
                    bbox,
                })
            })
            .collect())
    }

    fn stats(&self) -> DetectorStats {
        self.stats
    }

    fn class_names(&self) -> &[String] {
        &self.names
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn range(class: &str, hmin: f32, hmax: f32) -> HsvClassConfig {
        HsvClassConfig {
            class: class.into(),
            hue_min: hmin,
            hue_max: hmax,
            saturation_min: 0.5,
            saturation_max: 1.0,
            value_min: 0.2,
            value_max: 1.0,
            min_area_px: 4,
        }
    }

    #[test]
    fn hsv_of_primaries() {
        assert_eq!(rgb_to_hsv(255, 0, 0), (0.0, 1.0, 1.0));
        let (h, s, v) = rgb_to_hsv(0, 255, 0);
        assert!((h - 120.0).abs() < 1e-4 && s == 1.0 && v == 1.0);
        let (h, _, _) = rgb_to_hsv(0, 0, 255);
        assert!((h - 240.0).abs() < 1e-4);
        let (h, s, _) = rgb_to_hsv(128, 128, 128);
        assert_eq!((h, s), (0.0, 0.0));
    }

    #[test]
    fn finds_the_largest_blob_per_class_and_wraps_hue() {
        let mut f = ImageFrame::new_rgb8("t", 20, 10);
        let mut paint = |x0: usize, y0: usize, x1: usize, y1: usize, c: [u8; 3]| {
            for y in y0..y1 {
                for x in x0..x1 {
                    f.data[(y * 20 + x) * 3..(y * 20 + x) * 3 + 3].copy_from_slice(&c);
                }
            }
        };
        paint(1, 1, 4, 4, [250, 120, 10]); // small orange
        paint(8, 2, 14, 8, [250, 120, 10]); // large orange
        paint(16, 0, 19, 3, [240, 10, 30]); // red, hue ≈ 355°
        let mut d = HsvDetector::new(
            &[range("orange", 15.0, 45.0), range("red", 340.0, 10.0)],
            &[],
        )
        .expect("detector");
        let dets = d.detect(&f).expect("detects");
        assert_eq!(dets.len(), 2);
        assert_eq!(dets[0].class, "orange");
        assert_eq!(dets[0].bbox, BoundingBox::new(8.0, 2.0, 14.0, 8.0));
        assert!((dets[0].score - 1.0).abs() < 1e-6);
        assert_eq!(dets[1].class, "red");
        assert_eq!(dets[1].bbox, BoundingBox::new(16.0, 0.0, 19.0, 3.0));
    }

    #[test]
    fn u_shapes_merge_into_one_blob() {
        // A U: two arms joined at the bottom; pass 1 sees two labels, union merges them.
        let mut f = ImageFrame::new_rgb8("t", 5, 4);
        for (x, y) in [
            (0, 0),
            (0, 1),
            (0, 2),
            (4, 0),
            (4, 1),
            (4, 2),
            (0, 3),
            (1, 3),
            (2, 3),
            (3, 3),
            (4, 3),
        ] {
            f.data[(y * 5 + x) * 3..(y * 5 + x) * 3 + 3].copy_from_slice(&[0, 200, 0]);
        }
        let mut d = HsvDetector::new(&[range("g", 100.0, 140.0)], &[]).expect("detector");
        let dets = d.detect(&f).expect("detects");
        assert_eq!(dets.len(), 1);
        assert_eq!(dets[0].bbox, BoundingBox::new(0.0, 0.0, 5.0, 4.0));
    }

    #[test]
    fn refuses_an_inconsistent_frame_and_counts_it() {
        let mut d = HsvDetector::new(&[range("g", 100.0, 140.0)], &[]).expect("detector");
        let mut f = ImageFrame::new_rgb8("t", 5, 4);
        f.data.truncate(7);
        assert!(matches!(d.detect(&f), Err(DetectError::BadFrame { .. })));
        assert_eq!(d.stats().bad_frames, 1);
        assert!(HsvDetector::new(&[range("g", 100.0, 140.0)], &["x".into()]).is_err());
    }
}
