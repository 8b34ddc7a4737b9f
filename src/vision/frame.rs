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
    fn monotonic_clock_moves_forward() {
        let a = monotonic_now();
        let b = monotonic_now();
        assert!(b >= a && a > Duration::ZERO);
    }
}
