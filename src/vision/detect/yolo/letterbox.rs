//! Letterbox pre-processing of YOLO exports: scale the image by
//! `s = min(S/w, S/h)` into an `S × S` canvas, centred, padding grey (114/255), and
//! write it as a `[1, 3, S, S]` f32 tensor in `[0, 1]` (planar RGB).
//!
//! Resampling is bilinear with pixel centres aligned (`x_src = (x_dst + ½)/s − ½`).
//!
//! A region of interest (a [`PixelRegion`] of the frame, [`Resampler::run_region`]) is
//! letterboxed the same way, read in place from the frame; boxes map back to the full
//! image by adding the region's origin: `x = (x_in − pad_x)/scale + x₀`.
//! Hand-written instead of an image crate: it writes straight into the planar f32
//! tensor in one pass with precomputed index/weight tables, which is what keeps
//! pre-processing a small fraction of inference time.

use crate::vision::bbox::BoundingBox;
use crate::vision::frame::PixelRegion;

/// Grey of the padding, as Ultralytics uses.
pub const PAD_VALUE: f32 = 114.0 / 255.0;

/// How an image maps into the network input: `x_in = x·scale + pad_x`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Letterbox {
    /// Network input size `S` (px).
    pub input_size: u32,
    /// Scale from the image to the input.
    pub scale: f64,
    /// Left padding (px of the input).
    pub pad_x: f64,
    /// Top padding (px of the input).
    pub pad_y: f64,
    /// Width of the letterboxed image or region (px).
    pub width: u32,
    /// Height of the letterboxed image or region (px).
    pub height: u32,
    /// Column of the region's first pixel in the full image (0 for a whole frame).
    pub origin_x: u32,
    /// Row of the region's first pixel in the full image (0 for a whole frame).
    pub origin_y: u32,
}

impl Letterbox {
    /// The mapping of a `width × height` image into an `input_size` square.
    pub fn new(width: u32, height: u32, input_size: u32) -> Self {
        let s = f64::from(input_size);
        let scale = (s / f64::from(width.max(1))).min(s / f64::from(height.max(1)));
        let new_w = (f64::from(width) * scale).round().min(s);
        let new_h = (f64::from(height) * scale).round().min(s);
        Letterbox {
            input_size,
            scale,
            pad_x: ((s - new_w) / 2.0).floor(),
            pad_y: ((s - new_h) / 2.0).floor(),
            width,
            height,
            origin_x: 0,
            origin_y: 0,
        }
    }

    /// The mapping of `region` of a frame into an `input_size` square.
    pub fn of_region(region: &PixelRegion, input_size: u32) -> Self {
        Letterbox {
            origin_x: region.x,
            origin_y: region.y,
            ..Letterbox::new(region.width, region.height, input_size)
        }
    }

    /// Resized width and height inside the canvas (px).
    pub fn inner_size(&self) -> (usize, usize) {
        let s = f64::from(self.input_size);
        (
            (f64::from(self.width) * self.scale).round().min(s) as usize,
            (f64::from(self.height) * self.scale).round().min(s) as usize,
        )
    }

    /// A box from network-input pixels back to image pixels, clipped to the image (the
    /// region).
    pub fn to_image(&self, b: &BoundingBox) -> BoundingBox {
        self.clip(&self.to_image_unclipped(b))
    }

    /// A box from network-input pixels back to image pixels, not clipped: it may reach
    /// past the image's border (NMS runs on these, as ultralytics does).
    pub fn to_image_unclipped(&self, b: &BoundingBox) -> BoundingBox {
        let (ox, oy) = (f64::from(self.origin_x), f64::from(self.origin_y));
        let f = |v: f64, pad: f64, origin: f64| (v - pad) / self.scale + origin;
        BoundingBox::new(
            f(b.xmin, self.pad_x, ox),
            f(b.ymin, self.pad_y, oy),
            f(b.xmax, self.pad_x, ox),
            f(b.ymax, self.pad_y, oy),
        )
    }

    /// A box in image pixels clipped to the image (the region).
    pub fn clip(&self, b: &BoundingBox) -> BoundingBox {
        let (x0, y0) = (f64::from(self.origin_x), f64::from(self.origin_y));
        let (x1, y1) = (x0 + f64::from(self.width), y0 + f64::from(self.height));
        BoundingBox::new(
            b.xmin.clamp(x0, x1),
            b.ymin.clamp(y0, y1),
            b.xmax.clamp(x0, x1),
            b.ymax.clamp(y0, y1),
        )
    }
}

/// Source index pairs and weights of one axis.
#[derive(Debug, Clone, Default)]
struct Axis {
    i0: Vec<usize>,
    i1: Vec<usize>,
    w1: Vec<f32>,
}

impl Axis {
    fn new(src: usize, dst: usize) -> Self {
        let scale = dst as f64 / src.max(1) as f64;
        let mut a = Axis::default();
        for d in 0..dst {
            let s = ((d as f64 + 0.5) / scale - 0.5).clamp(0.0, (src - 1) as f64);
            let i0 = s.floor() as usize;
            let i1 = (i0 + 1).min(src - 1);
            a.i0.push(i0);
            a.i1.push(i1);
            a.w1.push((s - i0 as f64) as f32);
        }
        a
    }
}

/// Reusable letterbox resampler (tables cached per image size).
#[derive(Debug, Clone, Default)]
pub struct Resampler {
    key: Option<(u32, u32, u32)>,
    xs: Axis,
    ys: Axis,
}

impl Resampler {
    /// Writes the letterboxed `rgb` (`width × height` RGB8) into `out`
    /// (`3·S·S` values, planar R, G, B) and returns the mapping.
    pub fn run(
        &mut self,
        rgb: &[u8],
        width: u32,
        height: u32,
        input_size: u32,
        out: &mut Vec<f32>,
    ) -> Letterbox {
        self.run_region(
            rgb,
            width,
            &PixelRegion::whole(width, height),
            input_size,
            out,
        )
    }

    /// Writes `region` of `rgb` (RGB8 rows of `width` px) letterboxed into `out`, read in
    /// place, and returns the mapping back to the full image. The caller checks that the
    /// region fits the image ([`PixelRegion::fits`]).
    pub fn run_region(
        &mut self,
        rgb: &[u8],
        width: u32,
        region: &PixelRegion,
        input_size: u32,
        out: &mut Vec<f32>,
    ) -> Letterbox {
        let lb = Letterbox::of_region(region, input_size);
        let (full_w, x_off, y_off) = (width as usize, region.x as usize, region.y as usize);
        let (width, height) = (region.width, region.height);
        let s = input_size as usize;
        let (nw, nh) = lb.inner_size();
        if self.key != Some((width, height, input_size)) {
            self.xs = Axis::new(width as usize, nw);
            self.ys = Axis::new(height as usize, nh);
            self.key = Some((width, height, input_size));
        }
        out.clear();
        out.resize(3 * s * s, PAD_VALUE);
        let (px, py) = (lb.pad_x as usize, lb.pad_y as usize);
        let w = width as usize;
        // Byte offset of the region's pixel (x, y) in `rgb`.
        let at = |x: usize, y: usize| ((y + y_off) * full_w + x + x_off) * 3;
        let plane = s * s;
        let k = 1.0 / 255.0;
        if nw * 2 == w && nh * 2 == height as usize {
            // Exactly half size (640×480 webcams into 320): centre-aligned bilinear
            // weights are ½, ½, so each output pixel is the mean of a 2×2 block.
            let k4 = k / 4.0;
            let (rp, rest) = out.split_at_mut(plane);
            let (gp, bp) = rest.split_at_mut(plane);
            for oy in 0..nh {
                let r0 = &rgb[at(0, 2 * oy)..at(w, 2 * oy)];
                let r1 = &rgb[at(0, 2 * oy + 1)..at(w, 2 * oy + 1)];
                let base = (oy + py) * s + px;
                let dst = (
                    &mut rp[base..base + nw],
                    &mut gp[base..base + nw],
                    &mut bp[base..base + nw],
                );
                for (ox, (a, b)) in r0.chunks_exact(6).zip(r1.chunks_exact(6)).enumerate() {
                    let sum = |c: usize| {
                        (u16::from(a[c])
                            + u16::from(a[c + 3])
                            + u16::from(b[c])
                            + u16::from(b[c + 3])) as f32
                            * k4
                    };
                    dst.0[ox] = sum(0);
                    dst.1[ox] = sum(1);
                    dst.2[ox] = sum(2);
                }
            }
            return lb;
        }
        for (oy, ((&y0, &y1), &wy)) in self
            .ys
            .i0
            .iter()
            .zip(&self.ys.i1)
            .zip(&self.ys.w1)
            .enumerate()
        {
            let r0 = &rgb[at(0, y0)..at(w, y0)];
            let r1 = &rgb[at(0, y1)..at(w, y1)];
            let base = (oy + py) * s + px;
            let (rp, rest) = out.split_at_mut(plane);
            let (gp, bp) = rest.split_at_mut(plane);
            let rows = (
                &mut rp[base..base + nw],
                &mut gp[base..base + nw],
                &mut bp[base..base + nw],
            );
            for (ox, ((&x0, &x1), &wx)) in self
                .xs
                .i0
                .iter()
                .zip(&self.xs.i1)
                .zip(&self.xs.w1)
                .enumerate()
            {
                let (a, b) = (x0 * 3, x1 * 3);
                let mut v = [0.0f32; 3];
                for (c, slot) in v.iter_mut().enumerate() {
                    let top =
                        f32::from(r0[a + c]) + (f32::from(r0[b + c]) - f32::from(r0[a + c])) * wx;
                    let bot =
                        f32::from(r1[a + c]) + (f32::from(r1[b + c]) - f32::from(r1[a + c])) * wx;
                    *slot = (top + (bot - top) * wy) * k;
                }
                rows.0[ox] = v[0];
                rows.1[ox] = v[1];
                rows.2[ox] = v[2];
            }
        }
        lb
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mapping_of_a_webcam_frame() {
        let lb = Letterbox::new(640, 480, 320);
        assert_eq!(lb.scale, 0.5);
        assert_eq!((lb.pad_x, lb.pad_y), (0.0, 40.0));
        assert_eq!(lb.inner_size(), (320, 240));
        let b = lb.to_image(&BoundingBox::new(10.0, 50.0, 30.0, 90.0));
        assert_eq!(b, BoundingBox::new(20.0, 20.0, 60.0, 100.0));
        // Boxes in the padding are clipped away to nothing.
        assert_eq!(
            lb.to_image(&BoundingBox::new(0.0, 0.0, 10.0, 20.0)).area(),
            0.0
        );
    }

    #[test]
    fn resampling_keeps_flat_colours_and_pads_grey() {
        let rgb: Vec<u8> = std::iter::repeat_n([255u8, 0, 51], 64 * 32)
            .flatten()
            .collect();
        let mut r = Resampler::default();
        let mut out = Vec::new();
        let lb = r.run(&rgb, 64, 32, 32, &mut out);
        assert_eq!(out.len(), 3 * 32 * 32);
        assert_eq!((lb.pad_x, lb.pad_y), (0.0, 8.0));
        let at = |c: usize, y: usize, x: usize| out[c * 1024 + y * 32 + x];
        assert_eq!(at(0, 0, 0), PAD_VALUE);
        assert!((at(0, 16, 5) - 1.0).abs() < 1e-6);
        assert!(at(1, 16, 5).abs() < 1e-6);
        assert!((at(2, 16, 5) - 0.2).abs() < 1e-6);
        assert_eq!(at(2, 31, 31), PAD_VALUE);
    }

    #[test]
    fn the_half_size_fast_path_equals_the_bilinear_path() {
        let (w, h) = (64u32, 48u32);
        let rgb: Vec<u8> = (0..w * h * 3).map(|i| (i * 37 % 251) as u8).collect();
        let mut fast = Vec::new();
        Resampler::default().run(&rgb, w, h, 32, &mut fast);
        // The generic bilinear formula, computed directly from the index/weight tables.
        let mut slow = vec![PAD_VALUE; 3 * 32 * 32];
        let lb = Letterbox::new(w, h, 32);
        let (nw, nh) = lb.inner_size();
        let xs = Axis::new(w as usize, nw);
        let ys = Axis::new(h as usize, nh);
        for oy in 0..nh {
            for ox in 0..nw {
                for c in 0..3 {
                    let p = |x: usize, y: usize| f32::from(rgb[(y * w as usize + x) * 3 + c]);
                    let (x0, x1, wx) = (xs.i0[ox], xs.i1[ox], xs.w1[ox]);
                    let (y0, y1, wy) = (ys.i0[oy], ys.i1[oy], ys.w1[oy]);
                    let top = p(x0, y0) + (p(x1, y0) - p(x0, y0)) * wx;
                    let bot = p(x0, y1) + (p(x1, y1) - p(x0, y1)) * wx;
                    slow[c * 1024 + (oy + lb.pad_y as usize) * 32 + ox] =
                        (top + (bot - top) * wy) / 255.0;
                }
            }
        }
        for (a, b) in fast.iter().zip(&slow) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
    }

    #[test]
    fn a_region_letterboxes_as_its_crop_and_maps_back_to_the_full_image() {
        let (w, h) = (64u32, 48u32);
        let rgb: Vec<u8> = (0..w * h * 3).map(|i| (i * 53 % 241) as u8).collect();
        let crop = |r: &PixelRegion| -> Vec<u8> {
            (r.y..r.y + r.height)
                .flat_map(|y| {
                    let start = ((y * w + r.x) * 3) as usize;
                    rgb[start..start + (r.width * 3) as usize].to_vec()
                })
                .collect()
        };
        // An odd region (bilinear path) and one halved exactly (the fast path).
        for (region, input) in [
            (
                PixelRegion {
                    x: 7,
                    y: 5,
                    width: 21,
                    height: 30,
                },
                16u32,
            ),
            (
                PixelRegion {
                    x: 10,
                    y: 4,
                    width: 32,
                    height: 24,
                },
                16,
            ),
        ] {
            let (mut a, mut b) = (Vec::new(), Vec::new());
            let in_place = Resampler::default().run_region(&rgb, w, &region, input, &mut a);
            let copied = Resampler::default().run(
                &crop(&region),
                region.width,
                region.height,
                input,
                &mut b,
            );
            assert_eq!(a, b, "{region:?}");
            assert_eq!(
                (in_place.scale, in_place.pad_x, in_place.pad_y),
                (copied.scale, copied.pad_x, copied.pad_y)
            );
            // A box in the input maps to the crop's pixels plus the region's origin.
            let input_box = BoundingBox::new(2.0, 3.0, 9.5, 12.0);
            let full = in_place.to_image_unclipped(&input_box);
            let local = copied.to_image_unclipped(&input_box);
            let (ox, oy) = (f64::from(region.x), f64::from(region.y));
            assert_eq!(
                full,
                BoundingBox::new(
                    local.xmin + ox,
                    local.ymin + oy,
                    local.xmax + ox,
                    local.ymax + oy
                )
            );
            // Clipped to the region, not to the full image.
            let past = in_place.to_image(&BoundingBox::new(-50.0, -50.0, 500.0, 500.0));
            assert_eq!(
                past,
                BoundingBox::new(
                    ox,
                    oy,
                    ox + f64::from(region.width),
                    oy + f64::from(region.height)
                )
            );
        }
    }

    #[test]
    fn halving_averages_two_by_two_blocks() {
        // 4×2 image, columns 0, 100, 200, 250 in red.
        let mut rgb = vec![0u8; 4 * 2 * 3];
        for y in 0..2 {
            for (x, v) in [0u8, 100, 200, 250].iter().enumerate() {
                rgb[(y * 4 + x) * 3] = *v;
            }
        }
        let mut r = Resampler::default();
        let mut out = Vec::new();
        r.run(&rgb, 4, 2, 2, &mut out);
        // Row 0 of the canvas is padding (1 row of content, centred at row 0 after floor).
        let lb = Letterbox::new(4, 2, 2);
        let row = lb.pad_y as usize;
        assert!((out[row * 2] * 255.0 - 50.0).abs() < 1e-3);
        assert!((out[row * 2 + 1] * 255.0 - 225.0).abs() < 1e-3);
    }
}
