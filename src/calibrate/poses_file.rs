//! The arm poses of an eye-to-hand calibration: `POSES.csv`.
//!
//! One header line `image,q1,q2,q3,q4,q5,q6,q7`, then one row per image: the image file
//! name inside the image folder and the seven joint angles (rad) as the robot reported them
//! when the image was taken. Empty lines and lines starting with `#` are skipped. Every
//! problem is reported with the file and its line number; joint angles outside the Panda's
//! limits (by more than [`LIMIT_TOLERANCE_RAD`]) are refused because they mean the angles
//! are in degrees or belong to another robot.

use std::path::{Path, PathBuf};

use crate::model::{DOF, JointLimits, JointVector};

/// The header of a poses file.
pub const POSES_HEADER: &str = "image,q1,q2,q3,q4,q5,q6,q7";

/// How far (rad) a reported joint angle may lie outside the documented limits.
pub const LIMIT_TOLERANCE_RAD: f64 = 0.02;

/// Why a poses file could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PosesFileError {
    /// The file could not be read or written.
    #[error("{}: {source}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The first line is not the header.
    #[error("{}:1: the header is `{found}`; it must be `{POSES_HEADER}`", file.display())]
    Header {
        /// The file.
        file: PathBuf,
        /// What the first line holds.
        found: String,
    },
    /// A row has the wrong number of columns.
    #[error("{}:{line}: {found} columns; a row is `image,q1,...,q7` (8 columns)", file.display())]
    Columns {
        /// The file.
        file: PathBuf,
        /// Line number (1-based).
        line: usize,
        /// Columns found.
        found: usize,
    },
    /// A joint angle is not a number, or not finite.
    #[error("{}:{line}: q{joint} = `{text}` is not a finite number (rad)", file.display())]
    Number {
        /// The file.
        file: PathBuf,
        /// Line number (1-based).
        line: usize,
        /// Joint (1-based).
        joint: usize,
        /// The text.
        text: String,
    },
    /// A joint angle lies outside the robot's limits.
    #[error(
        "{}:{line}: q{joint} = {value} rad is outside the Panda's limits [{min}, {max}] rad; \
         the columns hold joint angles in radians as the robot reports them",
        file.display()
    )]
    OutsideLimits {
        /// The file.
        file: PathBuf,
        /// Line number (1-based).
        line: usize,
        /// Joint (1-based).
        joint: usize,
        /// The angle.
        value: f64,
        /// Lower limit.
        min: f64,
        /// Upper limit.
        max: f64,
    },
    /// The image column is empty.
    #[error("{}:{line}: the image column is empty; name the image file inside the image folder", file.display())]
    EmptyImage {
        /// The file.
        file: PathBuf,
        /// Line number (1-based).
        line: usize,
    },
    /// The same image appears twice.
    #[error("{}:{line}: image `{image}` is already listed on line {first}", file.display())]
    DuplicateImage {
        /// The file.
        file: PathBuf,
        /// Line number (1-based).
        line: usize,
        /// The image.
        image: String,
        /// Where it first appeared.
        first: usize,
    },
    /// No rows.
    #[error("{}: no poses after the header; add one row per image", file.display())]
    Empty {
        /// The file.
        file: PathBuf,
    },
}

/// One row of a poses file.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseRow {
    /// Line number in the file (1-based), for messages about this row.
    pub line: usize,
    /// Image file name inside the image folder.
    pub image: String,
    /// Joint angles (rad).
    pub q: JointVector,
}

/// Reads a poses file.
pub fn read_poses(path: &Path, limits: &JointLimits) -> Result<Vec<PoseRow>, PosesFileError> {
    let text = std::fs::read_to_string(path).map_err(|source| PosesFileError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    parse_poses(&text, path, limits)
}

/// Parses the text of a poses file; `file` names it in errors.
pub fn parse_poses(
    text: &str,
    file: &Path,
    limits: &JointLimits,
) -> Result<Vec<PoseRow>, PosesFileError> {
    let file_buf = || file.to_path_buf();
    let mut lines = text.lines().enumerate();
    let header = lines.next().map(|(_, l)| l.trim()).unwrap_or("");
    let normalized: String = header
        .split(',')
        .map(str::trim)
        .collect::<Vec<_>>()
        .join(",");
    if normalized != POSES_HEADER {
        return Err(PosesFileError::Header {
            file: file_buf(),
            found: header.to_string(),
        });
    }
    let mut rows: Vec<PoseRow> = Vec::new();
    for (index, raw) in lines {
        let line = index + 1;
        let trimmed = raw.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let cols: Vec<&str> = trimmed.split(',').map(str::trim).collect();
        if cols.len() != DOF + 1 {
            return Err(PosesFileError::Columns {
                file: file_buf(),
                line,
                found: cols.len(),
            });
        }
        let image = cols[0].to_string();
        if image.is_empty() {
            return Err(PosesFileError::EmptyImage {
                file: file_buf(),
                line,
            });
        }
        if let Some(first) = rows.iter().find(|r| r.image == image) {
            return Err(PosesFileError::DuplicateImage {
                file: file_buf(),
                line,
                image,
                first: first.line,
            });
        }
        let mut q = JointVector::zeros();
        for (j, text) in cols[1..].iter().enumerate() {
            let value = text
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| PosesFileError::Number {
                    file: file_buf(),
                    line,
                    joint: j + 1,
                    text: (*text).to_string(),
                })?;
            let (min, max) = (limits.q_min[j], limits.q_max[j]);
            if value < min - LIMIT_TOLERANCE_RAD || value > max + LIMIT_TOLERANCE_RAD {
                return Err(PosesFileError::OutsideLimits {
                    file: file_buf(),
                    line,
                    joint: j + 1,
                    value,
                    min,
                    max,
                });
            }
            q[j] = value;
        }
        rows.push(PoseRow { line, image, q });
    }
    if rows.is_empty() {
        return Err(PosesFileError::Empty { file: file_buf() });
    }
    Ok(rows)
}

/// The text of a poses file (header and one row per pose, full `f64` precision).
pub fn format_poses<'a>(rows: impl IntoIterator<Item = (&'a str, &'a JointVector)>) -> String {
    let mut out = String::from(POSES_HEADER);
    out.push('\n');
    for (image, q) in rows {
        out.push_str(image);
        for v in q.iter() {
            out.push(',');
            out.push_str(&v.to_string());
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Vec<PoseRow>, PosesFileError> {
        parse_poses(text, Path::new("POSES.csv"), &JointLimits::panda())
    }

    #[test]
    fn round_trips_rows() {
        let q1 = JointVector::from([0.1, -0.5, 0.2, -2.0, 0.3, 1.5, 0.7]);
        let q2 = JointVector::from([-0.1, 0.5, -0.2, -1.0, -0.3, 2.5, -0.7]);
        let text = format_poses([("a.png", &q1), ("b.png", &q2)]);
        let rows = parse(&text).expect("valid");
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].image, "a.png");
        assert_eq!(rows[0].q, q1);
        assert_eq!(rows[1].q, q2);
        assert_eq!(rows[1].line, 3);
    }

    #[test]
    fn skips_comments_and_blank_lines_and_accepts_spaces() {
        let text = "image, q1, q2, q3, q4, q5, q6, q7\n# arm at rest\n\n x.png , 0,0,0,-1,0,1,0\n";
        let rows = parse(text).expect("valid");
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].image, "x.png");
        assert_eq!(rows[0].line, 4);
    }

    #[test]
    fn names_the_line_of_a_bad_row() {
        let good = "a.png,0,0,0,-1,0,1,0\n";
        let err = |text: &str| parse(&format!("{POSES_HEADER}\n{good}{text}")).unwrap_err();

        let e = err("b.png,0,0,0,-1,0,1\n");
        assert!(
            matches!(
                e,
                PosesFileError::Columns {
                    line: 3,
                    found: 7,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().starts_with("POSES.csv:3:"), "{e}");

        let e = err("b.png,0,0,0,-1,NaN,1,0\n");
        assert!(
            matches!(
                e,
                PosesFileError::Number {
                    line: 3,
                    joint: 5,
                    ..
                }
            ),
            "{e}"
        );
        let e = err("b.png,0,x,0,-1,0,1,0\n");
        assert!(matches!(e, PosesFileError::Number { joint: 2, .. }), "{e}");
        let e = err("b.png,0,0,0,-90,0,1,0\n");
        assert!(
            matches!(e, PosesFileError::OutsideLimits { joint: 4, .. }),
            "{e}"
        );
        assert!(e.to_string().contains("radians"), "{e}");
        let e = err(",0,0,0,-1,0,1,0\n");
        assert!(
            matches!(e, PosesFileError::EmptyImage { line: 3, .. }),
            "{e}"
        );
        let e = err("a.png,0,0,0,-1,0,1,0\n");
        assert!(
            matches!(
                e,
                PosesFileError::DuplicateImage {
                    line: 3,
                    first: 2,
                    ..
                }
            ),
            "{e}"
        );
    }

    #[test]
    fn refuses_a_bad_header_and_an_empty_file() {
        let e = parse("img,q1,q2,q3,q4,q5,q6,q7\n").unwrap_err();
        assert!(matches!(e, PosesFileError::Header { .. }), "{e}");
        let e = parse("").unwrap_err();
        assert!(matches!(e, PosesFileError::Header { .. }), "{e}");
        let e = parse(&format!("{POSES_HEADER}\n# nothing\n")).unwrap_err();
        assert!(matches!(e, PosesFileError::Empty { .. }), "{e}");
    }
}
