//! Checkerboard calibration target: geometry, colours and the board frame.
//!
//! A board is given by its **inner corners** `cols × rows` (the points where four squares
//! meet, the points a detector finds; OpenCV's `patternSize` and ROS's `--size` count the
//! same) and the side of one square `s` (m). It has `(cols + 1) × (rows + 1)` squares.
//!
//! Board frame: origin at the first inner corner, `x` along the `cols` direction, `y` along
//! the `rows` direction, `z = x × y` out of the printed side (towards a camera that sees
//! the board). Inner corner `k = j·cols + i` (`i < cols`, `j < rows`) is at
//! `(i·s, j·s, 0)`. Square `(a, b)`, `a ∈ [−1, cols − 1]`, `b ∈ [−1, rows − 1]`, covers
//! `[a·s, (a+1)·s] × [b·s, (b+1)·s]` and is black when `a + b` is even: the square in
//! the `+x, +y` quadrant of corner 0 and the outer corner square diagonally behind it are
//! black. A white margin surrounds the squares.
//!
//! Paper B (§5.7) used "a 9 × 7 checkerboard … with a grid size of 24.5 mm" for Zhang's
//! method. We read 9 × 7 as **squares** (how boards are sold and described; the ROS
//! calibrator's tutorial calls its 9 × 7-square board `--size 8x6`), so the default board
//! is 8 × 6 inner corners of 24.5 mm. Everything in graspd that takes a board size
//! (`--board COLSxROWS`) counts inner corners.
//!
//! Orientation: a board whose `cols + rows` is odd (one even, one odd count) looks
//! different after a half turn, so its corner 0 is found unambiguously from the colours.
//! When `cols + rows` is even (paper B's board) a half turn maps the board onto itself;
//! the detector then orders the corners by a documented image rule and says so
//! ([`Checkerboard::is_half_turn_symmetric`]). Square boards (`cols == rows`) have a
//! quarter-turn ambiguity as well and are refused.

use nalgebra::{Vector2, Vector3};

/// Why a board description is not usable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BoardError {
    /// Too few inner corners in a direction.
    #[error(
        "checkerboard {cols}x{rows} inner corners: need at least 2 in each direction \
         (a board of C x R squares has (C-1)x(R-1) inner corners)"
    )]
    TooSmall {
        /// Inner corners along x.
        cols: u32,
        /// Inner corners along y.
        rows: u32,
    },
    /// More corners than the detector handles.
    #[error("checkerboard {cols}x{rows} inner corners: at most 64 in each direction")]
    TooLarge {
        /// Inner corners along x.
        cols: u32,
        /// Inner corners along y.
        rows: u32,
    },
    /// Equal counts: the board's orientation cannot be told after a quarter turn.
    #[error(
        "checkerboard {cols}x{rows} inner corners: a square board has no defined \
         orientation; use a board with different counts (e.g. 8x6 or 9x6)"
    )]
    Square {
        /// Inner corners along x.
        cols: u32,
        /// Inner corners along y.
        rows: u32,
    },
    /// The square size is not a positive length.
    #[error("checkerboard square size {0} m: must be a finite length > 0 (e.g. 0.0245)")]
    SquareSize(f64),
    /// A `COLSxROWS` text did not parse.
    #[error("checkerboard size `{0}`: write inner corners as COLSxROWS, e.g. 8x6")]
    Parse(String),
}

/// A checkerboard target (see the module docs for the frame and the colours).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Checkerboard {
    cols: u32,
    rows: u32,
    square_m: f64,
    margin_m: f64,
}

/// Paper B's board: 9 × 7 squares = 8 × 6 inner corners, 24.5 mm squares.
impl Default for Checkerboard {
    fn default() -> Self {
        Checkerboard {
            cols: 8,
            rows: 6,
            square_m: 0.0245,
            margin_m: 0.0245,
        }
    }
}

impl Checkerboard {
    /// A board of `cols × rows` inner corners with squares of `square_m` (m); the white
    /// margin around the squares is one square wide.
    pub fn new(cols: u32, rows: u32, square_m: f64) -> Result<Self, BoardError> {
        if cols < 2 || rows < 2 {
            return Err(BoardError::TooSmall { cols, rows });
        }
        if cols > 64 || rows > 64 {
            return Err(BoardError::TooLarge { cols, rows });
        }
        if cols == rows {
            return Err(BoardError::Square { cols, rows });
        }
        if !(square_m.is_finite() && square_m > 0.0) {
            return Err(BoardError::SquareSize(square_m));
        }
        Ok(Checkerboard {
            cols,
            rows,
            square_m,
            margin_m: square_m,
        })
    }

    /// Parses `COLSxROWS` (inner corners, e.g. `8x6`) with squares of `square_m`.
    pub fn parse(size: &str, square_m: f64) -> Result<Self, BoardError> {
        let parse_err = || BoardError::Parse(size.to_string());
        let (c, r) = size
            .trim()
            .split_once(['x', 'X', '×'])
            .ok_or_else(parse_err)?;
        let cols = c.trim().parse::<u32>().map_err(|_| parse_err())?;
        let rows = r.trim().parse::<u32>().map_err(|_| parse_err())?;
        Checkerboard::new(cols, rows, square_m)
    }

    /// The same board with another white margin (m) around the squares.
    pub fn with_margin(mut self, margin_m: f64) -> Self {
        if margin_m.is_finite() && margin_m >= 0.0 {
            self.margin_m = margin_m;
        }
        self
    }

    /// Inner corners along x.
    pub fn cols(&self) -> u32 {
        self.cols
    }

    /// Inner corners along y.
    pub fn rows(&self) -> u32 {
        self.rows
    }

    /// Side of a square (m).
    pub fn square_m(&self) -> f64 {
        self.square_m
    }

    /// Width of the white margin around the squares (m).
    pub fn margin_m(&self) -> f64 {
        self.margin_m
    }

    /// Number of inner corners, `cols · rows`.
    pub fn corner_count(&self) -> usize {
        self.cols as usize * self.rows as usize
    }

    /// Whether a half turn about z maps the board onto itself (`cols + rows` even); then
    /// the detector cannot tell corner 0 from the last corner by the colours.
    pub fn is_half_turn_symmetric(&self) -> bool {
        (self.cols + self.rows).is_multiple_of(2)
    }

    /// `COLSxROWS`, e.g. `8x6`.
    pub fn size_text(&self) -> String {
        format!("{}x{}", self.cols, self.rows)
    }

    /// Inner corner `k` on the board plane (m): `(i·s, j·s)` with `k = j·cols + i`.
    pub fn corner_xy(&self, k: usize) -> Vector2<f64> {
        let cols = self.cols as usize;
        Vector2::new(
            (k % cols) as f64 * self.square_m,
            (k / cols) as f64 * self.square_m,
        )
    }

    /// All inner corners on the board plane (m), in corner order.
    pub fn corners_xy(&self) -> Vec<Vector2<f64>> {
        (0..self.corner_count())
            .map(|k| self.corner_xy(k))
            .collect()
    }

    /// All inner corners in the board frame (m, `z = 0`), in corner order.
    pub fn corners_3d(&self) -> Vec<Vector3<f64>> {
        self.corners_xy()
            .into_iter()
            .map(|p| Vector3::new(p.x, p.y, 0.0))
            .collect()
    }

    /// The rectangle covered by the squares (m): `([x_min, y_min], [x_max, y_max])`.
    pub fn squares_extent(&self) -> ([f64; 2], [f64; 2]) {
        let s = self.square_m;
        (
            [-s, -s],
            [f64::from(self.cols) * s, f64::from(self.rows) * s],
        )
    }

    /// The rectangle covered by the squares and the margin (m).
    pub fn outer_extent(&self) -> ([f64; 2], [f64; 2]) {
        let ([x0, y0], [x1, y1]) = self.squares_extent();
        let m = self.margin_m;
        ([x0 - m, y0 - m], [x1 + m, y1 + m])
    }

    /// The centre of the squares on the board plane (m).
    pub fn centre_xy(&self) -> Vector2<f64> {
        let ([x0, y0], [x1, y1]) = self.squares_extent();
        Vector2::new((x0 + x1) / 2.0, (y0 + y1) / 2.0)
    }

    /// What is printed at board point `(x, y)` (m).
    pub fn colour_at(&self, x: f64, y: f64) -> BoardColour {
        let ([x0, y0], [x1, y1]) = self.squares_extent();
        if x >= x0 && x < x1 && y >= y0 && y < y1 {
            let a = (x / self.square_m).floor() as i64;
            let b = (y / self.square_m).floor() as i64;
            if (a + b).rem_euclid(2) == 0 {
                BoardColour::Black
            } else {
                BoardColour::White
            }
        } else {
            let ([ox0, oy0], [ox1, oy1]) = self.outer_extent();
            if x >= ox0 && x < ox1 && y >= oy0 && y < oy1 {
                BoardColour::White
            } else {
                BoardColour::Off
            }
        }
    }
}

/// What a board point is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoardColour {
    /// A black square.
    Black,
    /// A white square or the margin.
    White,
    /// Outside the board.
    Off,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_paper_b_board_as_inner_corners() {
        let b = Checkerboard::default();
        assert_eq!((b.cols(), b.rows(), b.corner_count()), (8, 6, 48));
        assert_eq!(b.square_m(), 0.0245);
        assert!(b.is_half_turn_symmetric());
        assert!(
            !Checkerboard::new(9, 6, 0.02)
                .unwrap()
                .is_half_turn_symmetric()
        );
    }

    #[test]
    fn corner_order_runs_along_x_then_y() {
        let b = Checkerboard::new(4, 3, 0.1).unwrap();
        assert_eq!(b.corner_xy(0), Vector2::new(0.0, 0.0));
        assert!((b.corner_xy(3) - Vector2::new(0.3, 0.0)).norm() < 1e-12);
        assert!((b.corner_xy(4) - Vector2::new(0.0, 0.1)).norm() < 1e-12);
        assert!((b.corner_xy(11) - Vector2::new(0.3, 0.2)).norm() < 1e-12);
    }

    #[test]
    fn colours_follow_the_documented_parity() {
        let b = Checkerboard::new(4, 3, 0.1).unwrap();
        // Square (0, 0) in the +x+y quadrant of corner 0, and (-1, -1) behind it: black.
        assert_eq!(b.colour_at(0.05, 0.05), BoardColour::Black);
        assert_eq!(b.colour_at(-0.05, -0.05), BoardColour::Black);
        assert_eq!(b.colour_at(0.15, 0.05), BoardColour::White);
        assert_eq!(b.colour_at(-0.05, 0.05), BoardColour::White);
        // Margin and outside.
        assert_eq!(b.colour_at(-0.15, 0.0), BoardColour::White);
        assert_eq!(b.colour_at(-0.25, 0.0), BoardColour::Off);
        assert_eq!(b.colour_at(0.45, 0.35), BoardColour::White);
    }

    #[test]
    fn parses_and_refuses_bad_sizes() {
        let b = Checkerboard::parse("9x6", 0.03).unwrap();
        assert_eq!((b.cols(), b.rows()), (9, 6));
        assert!(matches!(
            Checkerboard::parse("9-6", 0.03),
            Err(BoardError::Parse(_))
        ));
        assert!(matches!(
            Checkerboard::parse("7x7", 0.03),
            Err(BoardError::Square { .. })
        ));
        assert!(matches!(
            Checkerboard::parse("1x7", 0.03),
            Err(BoardError::TooSmall { .. })
        ));
        assert!(matches!(
            Checkerboard::new(8, 6, -1.0),
            Err(BoardError::SquareSize(_))
        ));
    }
}
