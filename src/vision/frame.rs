//! Camera frames: an RGB8 buffer stamped with its monotonic capture time.

use std::time::Duration;

/// Pixel layout of [`ImageFrame::data`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelFormat {
    /// 8-bit red, green, blue, interleaved, rows top to bottom.
    Rgb8,
}

impl PixelFormat {
    /// Bytes per pixel.
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            PixelFormat::Rgb8 => 3,
        }
    }
}

/// One image from one camera.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageFrame {
    /// Name of the camera (`[[cameras]].name`).
    pub camera: String,
    /// Frame counter of that camera, from 0.
    pub sequence: u64,
    /// Capture time on the monotonic clock (`CLOCK_MONOTONIC`; for the sim: sim time).
    pub capture_time: Duration,
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Layout of `data`.
    pub format: PixelFormat,
    /// Pixel data, `width × height × bytes_per_pixel` bytes.
    pub data: Vec<u8>,
}

impl ImageFrame {
    /// A black RGB8 frame.
    pub fn new_rgb8(camera: &str, width: u32, height: u32) -> Self {
        ImageFrame {
            camera: camera.to_string(),
            sequence: 0,
            capture_time: Duration::ZERO,
            width,
            height,
            format: PixelFormat::Rgb8,
            data: vec![0; width as usize * height as usize * 3],
        }
    }

    /// Whether `data` has exactly the size the header says.
    pub fn is_consistent(&self) -> bool {
        self.width > 0
            && self.height > 0
            && self.data.len()
                == self.width as usize * self.height as usize * self.format.bytes_per_pixel()
    }

    /// The RGB value at `(x, y)`; `None` outside the image.
    pub fn rgb(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = (y as usize * self.width as usize + x as usize) * 3;
        let p = self.data.get(i..i + 3)?;
        Some([p[0], p[1], p[2]])
    }
}

/// A rectangle of whole pixels inside an image: columns `x..x + width`, rows
/// `y..y + height` (a region of interest to detect in).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelRegion {
    /// First column.
    pub x: u32,
    /// First row.
    pub y: u32,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
}

impl PixelRegion {
    /// The whole `width × height` image.
    pub fn whole(width: u32, height: u32) -> Self {
        PixelRegion {
            x: 0,
            y: 0,
            width,
            height,
        }
    }

    /// The smallest region of whole pixels that covers the box `[xmin, xmax] × [ymin,
    /// ymax]` (px) grown by `margin` px on every side, cut to a `width × height` image;
    /// `None` when nothing of it lies in the image or a coordinate is not finite.
    pub fn covering(
        xmin: f64,
        ymin: f64,
        xmax: f64,
        ymax: f64,
        margin: f64,
        width: u32,
        height: u32,
    ) -> Option<Self> {
        if ![xmin, ymin, xmax, ymax, margin]
            .iter()
            .all(|v| v.is_finite())
        {
            return None;
        }
        let (w, h) = (f64::from(width), f64::from(height));
        let x0 = (xmin - margin).floor().clamp(0.0, w);
        let y0 = (ymin - margin).floor().clamp(0.0, h);
        let x1 = (xmax + margin).ceil().clamp(0.0, w);
        let y1 = (ymax + margin).ceil().clamp(0.0, h);
        (x1 > x0 && y1 > y0).then_some(PixelRegion {
            x: x0 as u32,
            y: y0 as u32,
            width: (x1 - x0) as u32,
            height: (y1 - y0) as u32,
        })
    }

    /// Whether the region is non-empty and lies inside a `width × height` image.
    pub fn fits(&self, width: u32, height: u32) -> bool {
        self.width > 0
            && self.height > 0
            && u64::from(self.x) + u64::from(self.width) <= u64::from(width)
            && u64::from(self.y) + u64::from(self.height) <= u64::from(height)
    }
}

impl ImageFrame {
    /// A copy of `region` of this frame (same camera, sequence and capture time); `None`
    /// when the region does not fit the frame or the frame is inconsistent.
    pub fn crop(&self, region: &PixelRegion) -> Option<ImageFrame> {
        if !self.is_consistent() || !region.fits(self.width, self.height) {
            return None;
        }
        let bpp = self.format.bytes_per_pixel();
        let row = self.width as usize * bpp;
        let mut data = Vec::with_capacity(region.width as usize * region.height as usize * bpp);
        for y in region.y..region.y + region.height {
            let start = y as usize * row + region.x as usize * bpp;
            data.extend_from_slice(self.data.get(start..start + region.width as usize * bpp)?);
        }
        Some(ImageFrame {
            camera: self.camera.clone(),
            sequence: self.sequence,
            capture_time: self.capture_time,
            width: region.width,
            height: region.height,
            format: self.format,
            data,
        })
    }
}

/// Now on `CLOCK_MONOTONIC` (the clock V4L2 stamps buffers with).
pub fn monotonic_now() -> Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime only writes into the timespec we pass.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    if rc != 0 {
        return Duration::ZERO;
    }
    Duration::new(
        ts.tv_sec.max(0) as u64,
        ts.tv_nsec.clamp(0, 999_999_999) as u32,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn consistency_and_pixel_access() {
        let mut f = ImageFrame::new_rgb8("c", 4, 3);
        assert!(f.is_consistent());
        f.data[(2 * 4 + 1) * 3] = 200;
        assert_eq!(f.rgb(1, 2), Some([200, 0, 0]));
        assert_eq!(f.rgb(4, 0), None);
        f.data.pop();
        assert!(!f.is_consistent());
    }

    #[test]
    fn regions_cover_a_box_with_whole_pixels_inside_the_image() {
        let r = PixelRegion::covering(10.2, 20.7, 30.1, 40.0, 5.0, 640, 480).expect("inside");
        assert_eq!((r.x, r.y, r.width, r.height), (5, 15, 31, 30));
        // Cut at the border.
        let r = PixelRegion::covering(-20.0, 470.0, 15.5, 500.0, 2.0, 640, 480).expect("part");
        assert_eq!((r.x, r.y, r.width, r.height), (0, 468, 18, 12));
        assert!(r.fits(640, 480));
        // Outside, empty or not finite: none.
        assert_eq!(
            PixelRegion::covering(700.0, 0.0, 800.0, 9.0, 1.0, 640, 480),
            None
        );
        assert_eq!(
            PixelRegion::covering(5.0, 5.0, 5.0, 9.0, 0.0, 640, 480),
            None
        );
        assert_eq!(
            PixelRegion::covering(f64::NAN, 0.0, 9.0, 9.0, 1.0, 640, 480),
            None
        );
        assert!(
            !PixelRegion {
                x: 630,
                y: 0,
                width: 11,
                height: 1
            }
            .fits(640, 480)
        );
        assert!(PixelRegion::whole(640, 480).fits(640, 480));
    }

    #[test]
    fn a_crop_copies_the_region_and_keeps_the_stamp() {
        let mut f = ImageFrame::new_rgb8("top", 5, 4);
        for (i, v) in f.data.iter_mut().enumerate() {
            *v = i as u8;
        }
        f.sequence = 7;
        let r = PixelRegion {
            x: 1,
            y: 2,
            width: 3,
            height: 2,
        };
        let c = f.crop(&r).expect("fits");
        assert_eq!(
            (c.width, c.height, c.sequence, c.camera.as_str()),
            (3, 2, 7, "top")
        );
        for y in 0..2 {
            for x in 0..3 {
                assert_eq!(c.rgb(x, y), f.rgb(x + 1, y + 2));
            }
        }
        assert!(c.is_consistent());
        assert_eq!(
            f.crop(&PixelRegion {
                x: 3,
                y: 0,
                width: 3,
                height: 1
            }),
            None
        );
    }

    #[test]
    fn monotonic_clock_moves_forward() {
        let a = monotonic_now();
        let b = monotonic_now();
        assert!(b >= a && a > Duration::ZERO);
    }
}
