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
    /// An image name that cannot be written as the first column.
    #[error(
        "{}:{line}: image name `{image}` is empty, has spaces around it or holds a comma or a \
         line break; name the image file plainly",
        file.display()
    )]
    BadImageName {
        /// The file.
        file: PathBuf,
        /// Line number (1-based) the row would have.
        line: usize,
        /// The name.
        image: String,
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
        out.push_str(&format_pose_row(image, q));
    }
    out
}

/// One row `image,q1,...,q7` with its newline (full `f64` precision: `f64`'s `Debug`
/// prints the shortest text that parses back to the same value, with an exponent for
/// tiny and huge values instead of dozens of zeros).
pub fn format_pose_row(image: &str, q: &JointVector) -> String {
    let mut out = String::from(image);
    for v in q.iter() {
        out.push_str(&format!(",{v:?}"));
    }
    out.push('\n');
    out
}

/// Writes a poses file row by row, as the poses are taken: the header when the file is
/// created, then every [`PosesWriter::append`] is written, flushed and synced to disk
/// before it returns, so the file read by [`read_poses`] is valid after every row even if
/// the process dies later.
#[derive(Debug)]
pub struct PosesWriter {
    path: PathBuf,
    file: std::fs::File,
    rows: usize,
}

impl PosesWriter {
    /// Creates the file (it must not exist yet: a recording is never overwritten) and
    /// writes the header.
    pub fn create(path: &Path) -> Result<Self, PosesFileError> {
        let io = |source| PosesFileError::Io {
            file: path.to_path_buf(),
            source,
        };
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(io)?;
        let mut w = PosesWriter {
            path: path.to_path_buf(),
            file,
            rows: 0,
        };
        w.write_synced(&format!("{POSES_HEADER}\n"))?;
        Ok(w)
    }

    /// Appends the row of `image` (a file name without commas or line breaks) with the
    /// joint angles `q` (rad, finite).
    pub fn append(&mut self, image: &str, q: &JointVector) -> Result<(), PosesFileError> {
        let line = self.rows + 2;
        if image.trim().is_empty() || image.contains([',', '\n', '\r']) || image.trim() != image {
            return Err(PosesFileError::BadImageName {
                file: self.path.clone(),
                line,
                image: image.to_string(),
            });
        }
        if let Some(joint) = q.iter().position(|v| !v.is_finite()) {
            return Err(PosesFileError::Number {
                file: self.path.clone(),
                line,
                joint: joint + 1,
                text: q[joint].to_string(),
            });
        }
        self.write_synced(&format_pose_row(image, q))?;
        self.rows += 1;
        Ok(())
    }

    /// Rows written so far.
    pub fn rows(&self) -> usize {
        self.rows
    }

    fn write_synced(&mut self, text: &str) -> Result<(), PosesFileError> {
        use std::io::Write as _;
        let io = |source| PosesFileError::Io {
            file: self.path.clone(),
            source,
        };
        self.file.write_all(text.as_bytes()).map_err(io)?;
        self.file.flush().map_err(io)?;
        self.file.sync_data().map_err(io)
    }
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
    fn the_writer_leaves_a_readable_file_after_every_row() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("POSES.csv");
        let mut w = PosesWriter::create(&path).expect("create");
        let limits = JointLimits::panda();
        let q1 = JointVector::from([0.1, -0.5, 0.2, -2.0, 0.3, 1.5, 0.7]);
        let q2 = JointVector::from([-0.1, 0.5, -0.2, -1.0, -0.3, 2.5, 1.0 / 3.0]);
        w.append("pose_000.png", &q1).expect("row 1");
        let rows = read_poses(&path, &limits).expect("valid after one row");
        assert_eq!((rows.len(), rows[0].q), (1, q1));
        w.append("pose_001.png", &q2).expect("row 2");
        let rows = read_poses(&path, &limits).expect("valid after two rows");
        assert_eq!(rows[1].q, q2, "full precision");
        assert_eq!(w.rows(), 2);
        // Same text as the whole-file writer.
        let text = std::fs::read_to_string(&path).expect("read");
        assert_eq!(
            text,
            format_poses([("pose_000.png", &q1), ("pose_001.png", &q2)])
        );
        // Bad rows are refused and leave the file as it was.
        let e = w.append("a,b.png", &q1).unwrap_err();
        assert!(
            matches!(e, PosesFileError::BadImageName { line: 4, .. }),
            "{e}"
        );
        let mut nan = q1;
        nan[3] = f64::NAN;
        let e = w.append("c.png", &nan).unwrap_err();
        assert!(matches!(e, PosesFileError::Number { joint: 4, .. }), "{e}");
        assert_eq!(std::fs::read_to_string(&path).expect("read"), text);
        // An existing file is never overwritten.
        let e = PosesWriter::create(&path).unwrap_err();
        assert!(matches!(e, PosesFileError::Io { .. }), "{e}");
        assert!(e.to_string().contains("POSES.csv"), "{e}");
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
