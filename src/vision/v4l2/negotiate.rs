//! Negotiating the capture format (`VIDIOC_S_FMT`) and frame interval (`VIDIOC_S_PARM`).
//!
//! The V4L2 API (Linux media docs, "Data Formats", `VIDIOC_G_FMT`) lets a driver change
//! what it is asked for to the nearest thing it can do, and report that back. So the
//! configured format (`pixel_format`, default MJPEG) is asked for first, then the other
//! one, skipping formats the device does not list (`VIDIOC_ENUM_FMT`). A driver that
//! answers with another pixel format means "not this one": the next is tried. A driver that
//! keeps the format but changes the size cannot give the configured intrinsics' image:
//! if no format gives the configured size, the error names the device and both sizes.
//!
//! The frame interval is `1/fps` as a fraction `1000/round(1000·fps)`; a driver that picks
//! another rate is reported (a warning), not refused.

use std::io;

use super::settings::V4l2PixelFormat;

/// What the driver granted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GrantedFormat {
    /// Pixel format.
    pub format: V4l2PixelFormat,
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Bytes per row (`bytesperline`; 0 for compressed formats).
    pub stride: u32,
}

/// What `VIDIOC_S_FMT` answered: four-character code, width, height, bytes per line.
pub type DriverFormat = ([u8; 4], u32, u32, u32);

/// Why no format was agreed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum NegotiationError {
    /// The device offers neither MJPEG nor YUYV.
    #[error("offers neither MJPEG nor YUYV (it lists {offered}); graspd decodes only those two")]
    NoUsableFormat {
        /// The codes the device lists.
        offered: String,
    },
    /// The driver changed the size for every usable format.
    #[error(
        "cannot capture {want_w}×{want_h}: asked for {format:?} at {want_w}×{want_h}, the driver \
         set {got_w}×{got_h}; set [[cameras]] width/height to a size the camera lists \
         (`v4l2-ctl -d DEVICE --list-formats-ext`) and calibrate at that size"
    )]
    SizeChanged {
        /// The format of the last attempt.
        format: V4l2PixelFormat,
        /// Configured width.
        want_w: u32,
        /// Configured height.
        want_h: u32,
        /// Width the driver set.
        got_w: u32,
        /// Height the driver set.
        got_h: u32,
    },
    /// `VIDIOC_S_FMT` failed.
    #[error("setting the format {format:?} {width}×{height} failed: {source}")]
    Ioctl {
        /// Format asked for.
        format: V4l2PixelFormat,
        /// Width asked for.
        width: u32,
        /// Height asked for.
        height: u32,
        /// The OS error.
        #[source]
        source: io::Error,
    },
}

/// The formats to try, in order: `preferred`, then the other one, each only if the
/// device lists it (an empty `offered` list means the device did not say: try both).
pub fn candidates(preferred: V4l2PixelFormat, offered: &[[u8; 4]]) -> Vec<V4l2PixelFormat> {
    [preferred, preferred.other()]
        .into_iter()
        .filter(|f| offered.is_empty() || offered.contains(&f.fourcc()))
        .collect()
}

/// Printable list of four-character codes.
pub fn fourcc_list(codes: &[[u8; 4]]) -> String {
    if codes.is_empty() {
        return "nothing".into();
    }
    codes
        .iter()
        .map(|c| String::from_utf8_lossy(c).into_owned())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Agrees on a format: `set(format, width, height)` performs `VIDIOC_S_FMT` and returns
/// what the driver set.
pub fn negotiate_format(
    preferred: V4l2PixelFormat,
    width: u32,
    height: u32,
    offered: &[[u8; 4]],
    mut set: impl FnMut(V4l2PixelFormat, u32, u32) -> io::Result<DriverFormat>,
) -> Result<GrantedFormat, NegotiationError> {
    let order = candidates(preferred, offered);
    if order.is_empty() {
        return Err(NegotiationError::NoUsableFormat {
            offered: fourcc_list(offered),
        });
    }
    let mut last: Option<NegotiationError> = None;
    for format in order {
        let (code, w, h, stride) = match set(format, width, height) {
            Ok(granted) => granted,
            Err(source) => {
                last = Some(NegotiationError::Ioctl {
                    format,
                    width,
                    height,
                    source,
                });
                continue;
            }
        };
        if V4l2PixelFormat::from_fourcc(code) != Some(format) {
            // The driver substituted another format: this one is not available.
            continue;
        }
        if (w, h) != (width, height) {
            last = Some(NegotiationError::SizeChanged {
                format,
                want_w: width,
                want_h: height,
                got_w: w,
                got_h: h,
            });
            continue;
        }
        return Ok(GrantedFormat {
            format,
            width: w,
            height: h,
            stride,
        });
    }
    Err(last.unwrap_or(NegotiationError::NoUsableFormat {
        offered: fourcc_list(offered),
    }))
}

/// The frame interval for `fps` as `(numerator, denominator)` seconds.
pub fn frame_interval(fps: f64) -> (u32, u32) {
    let den = (fps * 1000.0).round();
    let den = if den.is_finite() && den >= 1.0 {
        den.min(f64::from(u32::MAX)) as u32
    } else {
        30_000
    };
    (1000, den)
}

/// The rate of a granted interval, and whether it is within 1% of `fps`.
pub fn granted_rate(fps: f64, numerator: u32, denominator: u32) -> (f64, bool) {
    if numerator == 0 {
        return (0.0, false);
    }
    let rate = f64::from(denominator) / f64::from(numerator);
    (rate, (rate - fps).abs() <= 0.01 * fps)
}

#[cfg(test)]
mod tests {
    use super::*;

    const BOTH: [[u8; 4]; 3] = [*b"YUYV", *b"MJPG", *b"H264"];

    #[test]
    fn the_preferred_format_comes_first_when_offered() {
        use V4l2PixelFormat::{Mjpeg, Yuyv};
        assert_eq!(candidates(Mjpeg, &BOTH), vec![Mjpeg, Yuyv]);
        assert_eq!(candidates(Yuyv, &BOTH), vec![Yuyv, Mjpeg]);
        assert_eq!(candidates(Mjpeg, &[*b"YUYV"]), vec![Yuyv]);
        assert_eq!(candidates(Yuyv, &[]), vec![Yuyv, Mjpeg]);
        assert!(candidates(Mjpeg, &[*b"H264"]).is_empty());
    }

    #[test]
    fn agrees_on_the_preferred_format() {
        let mut asked = Vec::new();
        let g = negotiate_format(V4l2PixelFormat::Mjpeg, 640, 480, &BOTH, |f, w, h| {
            asked.push(f);
            Ok((f.fourcc(), w, h, 0))
        })
        .expect("agreed");
        assert_eq!(g.format, V4l2PixelFormat::Mjpeg);
        assert_eq!(asked, vec![V4l2PixelFormat::Mjpeg]);
    }

    #[test]
    fn falls_back_when_the_driver_substitutes_or_refuses() {
        // The driver answers MJPEG requests with YUYV.
        let g = negotiate_format(V4l2PixelFormat::Mjpeg, 640, 480, &[], |_, w, h| {
            Ok((*b"YUYV", w, h, 2 * w))
        })
        .expect("agreed");
        assert_eq!((g.format, g.stride), (V4l2PixelFormat::Yuyv, 1280));
        // The ioctl fails for YUYV.
        let g = negotiate_format(V4l2PixelFormat::Yuyv, 640, 480, &BOTH, |f, w, h| match f {
            V4l2PixelFormat::Yuyv => Err(io::Error::from_raw_os_error(libc::EINVAL)),
            V4l2PixelFormat::Mjpeg => Ok((*b"MJPG", w, h, 0)),
        })
        .expect("agreed");
        assert_eq!(g.format, V4l2PixelFormat::Mjpeg);
    }

    #[test]
    fn a_changed_size_tries_the_other_format_then_names_both_sizes() {
        // YUYV only up to 640×480, MJPEG at 1280×720: asking YUYV at 720p falls back.
        let set = |f: V4l2PixelFormat, w, h| {
            Ok(match f {
                V4l2PixelFormat::Yuyv => (*b"YUYV", 640, 480, 1280),
                V4l2PixelFormat::Mjpeg => (*b"MJPG", w, h, 0),
            })
        };
        let g = negotiate_format(V4l2PixelFormat::Yuyv, 1280, 720, &BOTH, set).expect("agreed");
        assert_eq!(g.format, V4l2PixelFormat::Mjpeg);
        // Neither can do 1000×1000.
        let e = negotiate_format(V4l2PixelFormat::Mjpeg, 1000, 1000, &BOTH, |f, _, _| {
            Ok((f.fourcc(), 960, 720, 0))
        })
        .expect_err("refused");
        let text = e.to_string();
        assert!(
            text.contains("1000×1000") && text.contains("960×720"),
            "{text}"
        );
    }

    #[test]
    fn a_device_without_usable_formats_lists_what_it_has() {
        let e = negotiate_format(
            V4l2PixelFormat::Mjpeg,
            640,
            480,
            &[*b"H264", *b"GREY"],
            |_, _, _| Ok((*b"H264", 640, 480, 0)),
        )
        .expect_err("refused");
        assert!(e.to_string().contains("H264, GREY"), "{e}");
    }

    #[test]
    fn frame_intervals() {
        assert_eq!(frame_interval(30.0), (1000, 30_000));
        assert_eq!(frame_interval(29.97), (1000, 29_970));
        assert_eq!(frame_interval(f64::NAN), (1000, 30_000));
        assert_eq!(granted_rate(30.0, 1, 30), (30.0, true));
        assert!(!granted_rate(30.0, 1, 15).1);
        assert!(!granted_rate(30.0, 0, 30).1);
    }
}
