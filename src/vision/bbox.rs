//! Axis-aligned boxes in pixel coordinates (the image spans `[0, width] × [0, height]`).

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// A box `[xmin, ymin, xmax, ymax]` in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BoundingBox {
    /// Left edge (px).
    pub xmin: f64,
    /// Top edge (px).
    pub ymin: f64,
    /// Right edge (px).
    pub xmax: f64,
    /// Bottom edge (px).
    pub ymax: f64,
}

impl BoundingBox {
    /// A box from its edges.
    pub const fn new(xmin: f64, ymin: f64, xmax: f64, ymax: f64) -> Self {
        BoundingBox {
            xmin,
            ymin,
            xmax,
            ymax,
        }
    }

    /// A box from its centre and size.
    pub fn from_centre(cx: f64, cy: f64, w: f64, h: f64) -> Self {
        BoundingBox::new(cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0)
    }

    /// Centre `(x, y)` (px): the point localization measures.
    pub fn centre(&self) -> (f64, f64) {
        ((self.xmin + self.xmax) / 2.0, (self.ymin + self.ymax) / 2.0)
    }

    /// Width (px).
    pub fn width(&self) -> f64 {
        self.xmax - self.xmin
    }

    /// Height (px).
    pub fn height(&self) -> f64 {
        self.ymax - self.ymin
    }

    /// Area (px²); 0 for a degenerate box.
    pub fn area(&self) -> f64 {
        self.width().max(0.0) * self.height().max(0.0)
    }

    /// Finite edges with `xmax > xmin` and `ymax > ymin`.
    pub fn is_valid(&self) -> bool {
        [self.xmin, self.ymin, self.xmax, self.ymax]
            .iter()
            .all(|v| v.is_finite())
            && self.xmax > self.xmin
            && self.ymax > self.ymin
    }

    /// Intersection over union with another box (0 when either is degenerate).
    pub fn iou(&self, other: &BoundingBox) -> f64 {
        let w = (self.xmax.min(other.xmax) - self.xmin.max(other.xmin)).max(0.0);
        let h = (self.ymax.min(other.ymax) - self.ymin.max(other.ymin)).max(0.0);
        let inter = w * h;
        let union = self.area() + other.area() - inter;
        if union > 0.0 && inter.is_finite() {
            inter / union
        } else {
            0.0
        }
    }

    /// The box clipped to `[0, width] × [0, height]`.
    pub fn clipped(&self, width: f64, height: f64) -> BoundingBox {
        BoundingBox::new(
            self.xmin.clamp(0.0, width),
            self.ymin.clamp(0.0, height),
            self.xmax.clamp(0.0, width),
            self.ymax.clamp(0.0, height),
        )
    }
}

impl fmt::Display for BoundingBox {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{},{},{},{}", self.xmin, self.ymin, self.xmax, self.ymax)
    }
}

/// Why `XMIN,YMIN,XMAX,YMAX` text is not a box.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "`{text}` is not a box: {why}; write XMIN,YMIN,XMAX,YMAX in pixels with XMAX > XMIN and YMAX > YMIN"
)]
pub struct ParseBoxError {
    /// The text given.
    pub text: String,
    /// What is wrong.
    pub why: String,
}

impl FromStr for BoundingBox {
    type Err = ParseBoxError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = |why: String| ParseBoxError {
            text: s.to_string(),
            why,
        };
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        if parts.len() != 4 {
            return Err(err(format!("{} numbers instead of 4", parts.len())));
        }
        let mut v = [0.0; 4];
        for (slot, p) in v.iter_mut().zip(&parts) {
            *slot = p.parse::<f64>().map_err(|e| err(format!("`{p}`: {e}")))?;
        }
        let b = BoundingBox::new(v[0], v[1], v[2], v[3]);
        if !b.is_valid() {
            return Err(err("degenerate or not finite".into()));
        }
        Ok(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_rejects() {
        let b: BoundingBox = "1, 2,30,40.5".parse().expect("valid");
        assert_eq!(b, BoundingBox::new(1.0, 2.0, 30.0, 40.5));
        assert!("1,2,3".parse::<BoundingBox>().is_err());
        assert!("1,2,0,40".parse::<BoundingBox>().is_err());
        assert!("1,2,nan,40".parse::<BoundingBox>().is_err());
        assert!("a,2,3,4".parse::<BoundingBox>().is_err());
    }

    #[test]
    fn iou_of_known_boxes() {
        let a = BoundingBox::new(0.0, 0.0, 10.0, 10.0);
        let b = BoundingBox::new(5.0, 0.0, 15.0, 10.0);
        assert!((a.iou(&b) - 50.0 / 150.0).abs() < 1e-12);
        assert_eq!(a.iou(&BoundingBox::new(20.0, 20.0, 30.0, 30.0)), 0.0);
        assert_eq!(a.iou(&BoundingBox::new(3.0, 3.0, 3.0, 9.0)), 0.0);
        assert!((a.iou(&a) - 1.0).abs() < 1e-12);
    }
}
