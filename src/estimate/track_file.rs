//! The CSV track files of `graspd track` and `graspd track-gen`.
//!
//! Input: a header line naming the columns, then one row per frame. Required columns
//! `t` (capture time, s, strictly increasing), `x`, `y` (m, base frame); optional `z` (m) and
//! the pair `true_x`, `true_y` (the ground truth of a generated track, m); other columns
//! are ignored. Every value must be a finite number. Errors name the file, the line and
//! the column.
//!
//! Output of `graspd track`: `t,x,y,pred_x,pred_y` (s, m). Numbers are written in Rust's
//! shortest round-trip form.
//!
//! The format is plain numbers separated by commas, without quoting: parsed here in a few
//! lines instead of pulling in a CSV crate.

use std::fmt::Write as _;
use std::path::Path;

/// One frame of a track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackRow {
    /// Capture time (s).
    pub t: f64,
    /// Measured x (m).
    pub x: f64,
    /// Measured y (m).
    pub y: f64,
    /// Measured z (m), when the file has a `z` column.
    pub z: Option<f64>,
    /// Ground truth `(true_x, true_y)` (m), when the file has both columns.
    pub truth: Option<(f64, f64)>,
}

/// A whole track file.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// The rows, time strictly increasing, at least one.
    pub rows: Vec<TrackRow>,
    /// The file had a `z` column.
    pub has_z: bool,
    /// The file had `true_x` and `true_y` columns.
    pub has_truth: bool,
}

/// Why a track file was refused.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TrackFileError {
    /// Reading or writing failed.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// No header (and no rows).
    #[error("{file}: the file is empty; expected a header line such as `t,x,y` and data rows")]
    Empty {
        /// The file.
        file: String,
    },
    /// The first line holds numbers, not column names.
    #[error(
        "{file}:{line}: the first line is data, not a header; add a header line naming the columns, e.g. `t,x,y`"
    )]
    MissingHeader {
        /// The file.
        file: String,
        /// Its line.
        line: usize,
    },
    /// Required columns are absent from the header.
    #[error(
        "{file}:{line}: missing column(s) {missing}; the header must name t, x and y (found: {found})"
    )]
    MissingColumns {
        /// The file.
        file: String,
        /// The header's line.
        line: usize,
        /// The absent names, comma-separated.
        missing: String,
        /// The header as written.
        found: String,
    },
    /// A column is named twice.
    #[error("{file}:{line}: column `{column}` appears twice in the header")]
    DuplicateColumn {
        /// The file.
        file: String,
        /// The header's line.
        line: usize,
        /// The name.
        column: String,
    },
    /// Only one of `true_x`, `true_y`.
    #[error(
        "{file}:{line}: column `{present}` without `{missing}`; give both ground-truth columns or neither"
    )]
    HalfTruth {
        /// The file.
        file: String,
        /// The header's line.
        line: usize,
        /// The column present.
        present: &'static str,
        /// The column missing.
        missing: &'static str,
    },
    /// A row has fewer fields than the header needs.
    #[error("{file}:{line}: row {row} has {found} field(s); the header has {expected}")]
    FieldCount {
        /// The file.
        file: String,
        /// 1-based line in the file.
        line: usize,
        /// 1-based data row.
        row: usize,
        /// Fields in the header.
        expected: usize,
        /// Fields in the row.
        found: usize,
    },
    /// A field is not a number.
    #[error("{file}:{line}: row {row}, column `{column}`: `{text}` is not a number")]
    NotANumber {
        /// The file.
        file: String,
        /// 1-based line.
        line: usize,
        /// 1-based data row.
        row: usize,
        /// The column.
        column: String,
        /// The text found.
        text: String,
    },
    /// A field is NaN or infinite.
    #[error("{file}:{line}: row {row}, column `{column}`: {value} is not a finite number")]
    NonFinite {
        /// The file.
        file: String,
        /// 1-based line.
        line: usize,
        /// 1-based data row.
        row: usize,
        /// The column.
        column: String,
        /// The value.
        value: f64,
    },
    /// Time does not increase.
    #[error(
        "{file}:{line}: row {row}: t = {t} s is not after the previous row's t = {previous} s; rows must be sorted by strictly increasing time"
    )]
    TimeNotIncreasing {
        /// The file.
        file: String,
        /// 1-based line.
        line: usize,
        /// 1-based data row.
        row: usize,
        /// This row's time.
        t: f64,
        /// The previous row's time.
        previous: f64,
    },
    /// A header but no data.
    #[error("{file}: the header has no data rows after it")]
    NoRows {
        /// The file.
        file: String,
    },
}

fn split(line: &str) -> impl Iterator<Item = &str> {
    line.split(',').map(str::trim)
}

/// Parses track text; `file` names it in errors.
pub fn parse_track(text: &str, file: &str) -> Result<Track, TrackFileError> {
    let file_s = || file.to_string();
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim_end_matches('\r')))
        .filter(|(_, l)| !l.trim().is_empty());
    let (header_line, header) = lines
        .next()
        .ok_or_else(|| TrackFileError::Empty { file: file_s() })?;
    let names: Vec<&str> = split(header).collect();
    if names.iter().all(|n| n.parse::<f64>().is_ok()) {
        return Err(TrackFileError::MissingHeader {
            file: file_s(),
            line: header_line,
        });
    }
    for (i, n) in names.iter().enumerate() {
        if !n.is_empty() && names[..i].contains(n) {
            return Err(TrackFileError::DuplicateColumn {
                file: file_s(),
                line: header_line,
                column: n.to_string(),
            });
        }
    }
    let col = |name: &str| names.iter().position(|n| *n == name);
    let (ct, cx, cy) = (col("t"), col("x"), col("y"));
    let missing: Vec<&str> = [("t", ct), ("x", cx), ("y", cy)]
        .iter()
        .filter(|(_, c)| c.is_none())
        .map(|(n, _)| *n)
        .collect();
    let (Some(ct), Some(cx), Some(cy)) = (ct, cx, cy) else {
        return Err(TrackFileError::MissingColumns {
            file: file_s(),
            line: header_line,
            missing: missing.join(", "),
            found: header.trim().to_string(),
        });
    };
    let cz = col("z");
    let truth = match (col("true_x"), col("true_y")) {
        (Some(a), Some(b)) => Some((a, b)),
        (None, None) => None,
        (Some(_), None) => {
            return Err(TrackFileError::HalfTruth {
                file: file_s(),
                line: header_line,
                present: "true_x",
                missing: "true_y",
            });
        }
        (None, Some(_)) => {
            return Err(TrackFileError::HalfTruth {
                file: file_s(),
                line: header_line,
                present: "true_y",
                missing: "true_x",
            });
        }
    };
    let needed = [
        Some(ct),
        Some(cx),
        Some(cy),
        cz,
        truth.map(|t| t.0),
        truth.map(|t| t.1),
    ]
    .into_iter()
    .flatten()
    .max()
    .unwrap_or(0)
        + 1;

    let mut rows = Vec::new();
    let mut fields: Vec<&str> = Vec::with_capacity(names.len());
    for (row0, (line, text)) in lines.enumerate() {
        let row = row0 + 1;
        fields.clear();
        fields.extend(split(text));
        if fields.len() < needed {
            return Err(TrackFileError::FieldCount {
                file: file_s(),
                line,
                row,
                expected: names.len(),
                found: fields.len(),
            });
        }
        let num = |c: usize| -> Result<f64, TrackFileError> {
            let s = fields[c];
            let v: f64 = s.parse().map_err(|_| TrackFileError::NotANumber {
                file: file_s(),
                line,
                row,
                column: names[c].to_string(),
                text: s.to_string(),
            })?;
            if !v.is_finite() {
                return Err(TrackFileError::NonFinite {
                    file: file_s(),
                    line,
                    row,
                    column: names[c].to_string(),
                    value: v,
                });
            }
            Ok(v)
        };
        let r = TrackRow {
            t: num(ct)?,
            x: num(cx)?,
            y: num(cy)?,
            z: cz.map(num).transpose()?,
            truth: match truth {
                Some((a, b)) => Some((num(a)?, num(b)?)),
                None => None,
            },
        };
        if let Some(prev) = rows.last().map(|p: &TrackRow| p.t)
            && r.t <= prev
        {
            return Err(TrackFileError::TimeNotIncreasing {
                file: file_s(),
                line,
                row,
                t: r.t,
                previous: prev,
            });
        }
        rows.push(r);
    }
    if rows.is_empty() {
        return Err(TrackFileError::NoRows { file: file_s() });
    }
    Ok(Track {
        rows,
        has_z: cz.is_some(),
        has_truth: truth.is_some(),
    })
}

/// Reads and validates a track file.
pub fn read_track(path: &Path) -> Result<Track, TrackFileError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| TrackFileError::Io {
        file: file.clone(),
        source,
    })?;
    parse_track(&text, &file)
}

/// Formats a CSV with `header` and rows of numbers.
pub fn format_csv<const N: usize>(header: [&str; N], rows: &[[f64; N]]) -> String {
    let mut out = String::with_capacity(32 * N * (rows.len() + 1));
    out.push_str(&header.join(","));
    out.push('\n');
    for r in rows {
        for (i, v) in r.iter().enumerate() {
            if i > 0 {
                out.push(',');
            }
            let _ = write!(out, "{v}");
        }
        out.push('\n');
    }
    out
}

/// Writes a CSV with `header` and rows of numbers to `path`.
pub fn write_csv<const N: usize>(
    path: &Path,
    header: [&str; N],
    rows: &[[f64; N]],
) -> Result<(), TrackFileError> {
    std::fs::write(path, format_csv(header, rows)).map_err(|source| TrackFileError::Io {
        file: path.display().to_string(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str) -> String {
        parse_track(text, "in.csv").expect_err(text).to_string()
    }

    #[test]
    fn reads_required_optional_and_extra_columns() {
        let t = parse_track(
            "frame, t ,x,y,z,true_y,true_x\r\n0,0.0,0.1,0.2,0.3,0.21,0.11\n\n1,0.1,0.15,0.2,0.3,0.2,0.1\n",
            "a.csv",
        )
        .unwrap();
        assert!(t.has_z && t.has_truth);
        assert_eq!(t.rows.len(), 2);
        assert_eq!(t.rows[0].z, Some(0.3));
        assert_eq!(t.rows[0].truth, Some((0.11, 0.21)));
        let t = parse_track("t,x,y\n1,2,3\n", "b.csv").unwrap();
        assert!(!t.has_z && !t.has_truth);
        assert_eq!(
            t.rows[0],
            TrackRow {
                t: 1.0,
                x: 2.0,
                y: 3.0,
                z: None,
                truth: None
            }
        );
    }

    #[test]
    fn errors_name_file_line_and_column() {
        assert!(err("").contains("in.csv: the file is empty"));
        assert!(err("\n  \n").contains("empty"));
        assert!(err("0,1,2\n").contains("in.csv:1: the first line is data"));
        let e = err("t,y,w\n0,1,2\n");
        assert!(e.contains("missing column(s) x"), "{e}");
        let e = err("time,val\n0,1\n");
        assert!(e.contains("missing column(s) t, x, y"), "{e}");
        assert!(err("t,x,y,true_x\n0,1,2,3\n").contains("`true_x` without `true_y`"));
        assert!(err("t,x,x,y\n").contains("`x` appears twice"));
        assert!(err("t,x,y\n").contains("no data rows"));
        let e = err("t,x,y\n0,1,2\n0.1,NaN,2\n");
        assert!(
            e.contains("in.csv:3: row 2, column `x`: NaN is not a finite number"),
            "{e}"
        );
        let e = err("t,x,y\n0,1,inf\n");
        assert!(e.contains("in.csv:2: row 1, column `y`: inf"), "{e}");
        let e = err("t,x,y\n0,1,2\n0.1,abc,2\n");
        assert!(
            e.contains("in.csv:3: row 2, column `x`: `abc` is not a number"),
            "{e}"
        );
        let e = err("t,x,y\n0,1,2\n0.2,1,2\n0.1,1,2\n");
        assert!(e.contains("in.csv:4: row 3: t = 0.1 s is not after"), "{e}");
        let e = err("t,x,y\n0,1,2\n0,1,2\n");
        assert!(e.contains("row 2: t = 0 s is not after"), "{e}");
        let e = err("t,x,y\n0,1\n");
        assert!(
            e.contains("in.csv:2: row 1 has 2 field(s); the header has 3"),
            "{e}"
        );
    }

    proptest::proptest! {
        #[test]
        fn arbitrary_text_never_panics(text in "[tx,y0-9.\\-eNaninf \n\r]{0,200}") {
            let _ = parse_track(&text, "p.csv");
        }

        #[test]
        fn valid_tracks_round_trip(rows in proptest::collection::vec((-10.0f64..10.0, -10.0f64..10.0), 1..50)) {
            let table: Vec<[f64; 3]> =
                rows.iter().enumerate().map(|(k, &(x, y))| [k as f64 * 0.1, x, y]).collect();
            let t = parse_track(&format_csv(["t", "x", "y"], &table), "r.csv").unwrap();
            proptest::prop_assert_eq!(t.rows.len(), table.len());
            for (r, e) in t.rows.iter().zip(&table) {
                proptest::prop_assert_eq!([r.t, r.x, r.y], *e);
            }
        }
    }

    #[test]
    fn written_numbers_read_back_exactly() {
        let rows = [[0.1, 1.0 / 3.0, -2e-7], [0.2, 0.5, 1e-3]];
        let text = format_csv(["t", "x", "y"], &rows);
        let t = parse_track(&text, "w.csv").unwrap();
        assert_eq!(t.rows[0].x, 1.0 / 3.0);
        assert_eq!(t.rows[0].y, -2e-7);
        assert_eq!(t.rows[1].t, 0.2);
    }
}
