//! YUYV (YUV 4:2:2, V4L2 `V4L2_PIX_FMT_YUYV`) to RGB8, ITU-R BT.601 limited range.
//!
//! Each 4-byte group `Y0 U Y1 V` carries two pixels sharing one chroma pair. With
//! `C = Y − 16`, `D = U − 128`, `E = V − 128` (BT.601 studio swing: Y in 16–235, U and V
//! in 16–240), the inverse of BT.601's matrix scaled to full-range RGB is
//!
//! ```text
//! R = 1.164·C           + 1.596·E
//! G = 1.164·C − 0.392·D − 0.813·E
//! B = 1.164·C + 2.017·D
//! ```
//!
//! computed here in 8.8 fixed point (`298, 409, 100, 208, 516` over 256, rounded) and
//! clamped to 0–255. UVC webcams send BT.601 limited-range YUYV (UVC 1.5 §3.9.2.6 default
//! colour matching). Hand-written: it is one loop, and the only crates doing it bring
//! whole image libraries.

/// Why a YUYV buffer could not be converted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum YuyvError {
    /// YUYV needs an even width (two pixels per chroma pair).
    #[error("YUYV frame width {width} is odd; YUYV carries pixels in pairs")]
    OddWidth {
        /// The width (px).
        width: u32,
    },
    /// The buffer is shorter than `stride × height`.
    #[error("YUYV frame of {width}×{height} (stride {stride} B) needs {need} bytes, got {got}")]
    Short {
        /// Width (px).
        width: u32,
        /// Height (px).
        height: u32,
        /// Bytes per row.
        stride: usize,
        /// Bytes needed.
        need: usize,
        /// Bytes received.
        got: usize,
    },
}

/// The chroma terms of one `(u, v)` pair: `(409·E, −100·D − 208·E, 516·D)`.
fn chroma_terms(u: u8, v: u8) -> [i32; 3] {
    let d = i32::from(u) - 128;
    let e = i32::from(v) - 128;
    [409 * e, -100 * d - 208 * e, 516 * d]
}

/// One pixel of luma `y` with the chroma terms of its pair.
fn pixel(y: u8, terms: [i32; 3]) -> [u8; 3] {
    let c = 298 * (i32::from(y) - 16) + 128;
    let clamp = |x: i32| (x >> 8).clamp(0, 255) as u8;
    [
        clamp(c + terms[0]),
        clamp(c + terms[1]),
        clamp(c + terms[2]),
    ]
}

/// One pixel: `(y, u, v)` → `[r, g, b]`.
pub fn yuv_to_rgb(y: u8, u: u8, v: u8) -> [u8; 3] {
    pixel(y, chroma_terms(u, v))
}

/// Converts a `width × height` YUYV buffer with `stride` bytes per row (at least
/// `2·width`; drivers may pad rows) into `out` (resized to `width·height·3`).
pub fn yuyv_to_rgb(
    data: &[u8],
    width: u32,
    height: u32,
    stride: usize,
    out: &mut Vec<u8>,
) -> Result<(), YuyvError> {
    if !width.is_multiple_of(2) {
        return Err(YuyvError::OddWidth { width });
    }
    let (w, h) = (width as usize, height as usize);
    let stride = stride.max(2 * w);
    let need = if h == 0 { 0 } else { stride * (h - 1) + 2 * w };
    if data.len() < need {
        return Err(YuyvError::Short {
            width,
            height,
            stride,
            need,
            got: data.len(),
        });
    }
    out.clear();
    if w == 0 || h == 0 {
        return Ok(());
    }
    out.resize(w * h * 3, 0);
    for (row, rgb_row) in out.chunks_exact_mut(w * 3).enumerate() {
        let line = &data[row * stride..row * stride + 2 * w];
        for (group, rgb) in line.chunks_exact(4).zip(rgb_row.chunks_exact_mut(6)) {
            let terms = chroma_terms(group[1], group[3]);
            rgb[..3].copy_from_slice(&pixel(group[0], terms));
            rgb[3..].copy_from_slice(&pixel(group[2], terms));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The BT.601 limited-range inverse in floating point, for comparison.
    fn reference(y: u8, u: u8, v: u8) -> [f64; 3] {
        let (c, d, e) = (
            f64::from(y) - 16.0,
            f64::from(u) - 128.0,
            f64::from(v) - 128.0,
        );
        [
            1.164 * c + 1.596 * e,
            1.164 * c - 0.392 * d - 0.813 * e,
            1.164 * c + 2.017 * d,
        ]
        .map(|x| x.clamp(0.0, 255.0))
    }

    #[test]
    fn known_colours() {
        // Studio black and white, and mid grey.
        assert_eq!(yuv_to_rgb(16, 128, 128), [0, 0, 0]);
        assert_eq!(yuv_to_rgb(235, 128, 128), [255, 255, 255]);
        assert_eq!(yuv_to_rgb(126, 128, 128), [128, 128, 128]);
        // BT.601 limited-range codes of the primaries (Y, Cb, Cr), rounded to integers:
        // the rounding leaves at most one step off the pure colour.
        let near =
            |got: [u8; 3], want: [u8; 3]| got.iter().zip(want).all(|(&g, w)| g.abs_diff(w) <= 1);
        assert_eq!(yuv_to_rgb(81, 90, 240), [255, 0, 0]);
        assert!(near(yuv_to_rgb(145, 54, 34), [0, 255, 0]));
        assert!(near(yuv_to_rgb(41, 240, 110), [0, 0, 255]));
        // Below black and above white clamp.
        assert_eq!(yuv_to_rgb(0, 128, 128), [0, 0, 0]);
        assert_eq!(yuv_to_rgb(255, 128, 128), [255, 255, 255]);
    }

    #[test]
    fn fixed_point_matches_the_formula_within_one_step() {
        for y in (0..=255u8).step_by(7) {
            for u in (0..=255u8).step_by(11) {
                for v in (0..=255u8).step_by(13) {
                    let got = yuv_to_rgb(y, u, v);
                    let want = reference(y, u, v);
                    for k in 0..3 {
                        assert!(
                            (f64::from(got[k]) - want[k]).abs() <= 1.0,
                            "({y},{u},{v}) channel {k}: {} vs {}",
                            got[k],
                            want[k]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn pixel_pairs_share_chroma_and_padding_is_skipped() {
        // 2×2 image, rows padded to 6 bytes: row 0 = red + white luma, row 1 = black pair.
        let data = [81, 90, 235, 240, 0xAA, 0xAA, 16, 128, 16, 128, 0xAA, 0xAA];
        let mut out = Vec::new();
        yuyv_to_rgb(&data, 2, 2, 6, &mut out).expect("valid");
        assert_eq!(&out[0..3], &[255, 0, 0]);
        assert_eq!(&out[3..6], &yuv_to_rgb(235, 90, 240));
        assert_eq!(&out[6..12], &[0, 0, 0, 0, 0, 0]);
    }

    #[test]
    fn short_or_odd_frames_are_refused() {
        let mut out = Vec::new();
        assert!(matches!(
            yuyv_to_rgb(&[0; 10], 2, 3, 4, &mut out),
            Err(YuyvError::Short {
                need: 12,
                got: 10,
                ..
            })
        ));
        assert_eq!(
            yuyv_to_rgb(&[0; 12], 3, 2, 6, &mut out),
            Err(YuyvError::OddWidth { width: 3 })
        );
        assert_eq!(yuyv_to_rgb(&[], 0, 0, 0, &mut out), Ok(()));
        assert!(out.is_empty());
    }
}
