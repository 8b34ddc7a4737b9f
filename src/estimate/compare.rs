//! Replaying a track through a filter, and paper B Table 2's error measures.
//!
//! For a filter run over the rows `k` of a track, with `p̂_k` the filtered position at `t_k`
//! and `p̃_k` the prediction made at `t_k` for `t_k + Δt`:
//!
//! - filter MSE `= (1/2K) Σ_k |p̂_k - r(t_k)|²` (m²),
//! - prediction MSE `= (1/2K') Σ_k |p̃_k - r(t_k + Δt)|²` (m²),
//!
//! over the x and y axes (the `1/2` makes it a per-axis mean, like an MSE over both
//! directions' samples), where the reference `r` is the ground truth (`true_x`, `true_y`) when
//! the track has it and the measurements otherwise (as paper B's Table 2 did), linearly
//! interpolated between rows for `t_k + Δt`. Rows before `t_0 + warm-up` and predictions
//! past the last row are left out.

use serde::Serialize;

use super::track_file::{Track, TrackRow};
use super::tracker::{Observation, TrackerStats};
use super::{FilterKind, TrackingConfig, build_tracker};

/// Paper B Table 2 (MSE, m²): `(filter, filter error, prediction error)`.
pub const PAPER_B_TABLE2: [(FilterKind, Option<f64>, Option<f64>); 7] = [
    (FilterKind::Pf, Some(7.1537e-6), Some(1.1356e-4)),
    (FilterKind::Kf, Some(7.2296e-6), Some(1.8455e-4)),
    (FilterKind::Fir, Some(4.9e-3), None),
    (FilterKind::Avg, Some(8.1293e-6), None),
    (FilterKind::Median, Some(1.0993e-5), None),
    (FilterKind::LinFit, Some(6.9699e-6), None),
    (FilterKind::KfLf, None, Some(3.3175e-4)),
];

/// Paper B's `(filter error, prediction error)` of a filter.
pub fn paper_b(kind: FilterKind) -> (Option<f64>, Option<f64>) {
    PAPER_B_TABLE2
        .iter()
        .find(|(k, _, _)| *k == kind)
        .map_or((None, None), |(_, f, p)| (*f, *p))
}

/// One output row: `t, x, y, pred_x, pred_y` (s, m).
pub type OutputRow = [f64; 5];

/// A filter's run over a track.
#[derive(Debug, Clone)]
pub struct FilterRun {
    /// The filter.
    pub kind: FilterKind,
    /// Input row index of each output row.
    pub input_index: Vec<usize>,
    /// `t, x, y, pred_x, pred_y` for every row at which the tracker had an estimate.
    pub rows: Vec<OutputRow>,
    /// The tracker's counters at the end.
    pub stats: TrackerStats,
}

/// Runs `kind` over `track`: every row is a measurement (`z` = 0 when the file has none);
/// the output at row `k` is the state at `t_k` and the prediction for `t_k + horizon`.
pub fn run_filter(
    kind: FilterKind,
    config: &TrackingConfig,
    track: &Track,
    horizon: f64,
) -> FilterRun {
    let mut tracker = build_tracker(kind, config);
    let mut input_index = Vec::with_capacity(track.rows.len());
    let mut rows = Vec::with_capacity(track.rows.len());
    for (i, r) in track.rows.iter().enumerate() {
        // A rejected measurement is counted by the tracker; the row still gets the prediction.
        let _ = tracker.update(r.t, &Observation::at(r.x, r.y, r.z.unwrap_or(0.0)));
        if let (Some(now), Some(ahead)) = (tracker.predict(r.t), tracker.predict(r.t + horizon)) {
            input_index.push(i);
            rows.push([
                r.t,
                now.position.x,
                now.position.y,
                ahead.position.x,
                ahead.position.y,
            ]);
        }
    }
    FilterRun {
        kind,
        input_index,
        rows,
        stats: tracker.stats(),
    }
}

/// Scores of one filter on one track.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Scores {
    /// The filter.
    pub filter: FilterKind,
    /// Filter MSE (m²); `None` without samples.
    pub filter_mse: Option<f64>,
    /// Prediction MSE (m²); `None` without samples.
    pub prediction_mse: Option<f64>,
    /// Samples in the filter MSE.
    pub filter_samples: usize,
    /// Samples in the prediction MSE.
    pub prediction_samples: usize,
    /// Measurements the tracker rejected.
    pub rejected: u64,
    /// Times the tracker (re-)initialized.
    pub initializations: u64,
}

fn reference(r: &TrackRow) -> (f64, f64) {
    r.truth.unwrap_or((r.x, r.y))
}

/// The reference position at `t` by linear interpolation between rows; `None` outside them.
pub fn reference_at(track: &Track, t: f64) -> Option<(f64, f64)> {
    let rows = &track.rows;
    let first = rows.first()?;
    let last = rows.last()?;
    if !(t >= first.t && t <= last.t) {
        return None;
    }
    let j = rows.partition_point(|r| r.t < t);
    let b = &rows[j.min(rows.len() - 1)];
    if b.t == t || j == 0 {
        return Some(reference(b));
    }
    let a = &rows[j - 1];
    let f = (t - a.t) / (b.t - a.t);
    let (ax, ay) = reference(a);
    let (bx, by) = reference(b);
    Some((ax + f * (bx - ax), ay + f * (by - ay)))
}

/// Scores a run (module doc).
pub fn score(track: &Track, run: &FilterRun, horizon: f64, warmup_s: f64) -> Scores {
    let t_start = track.rows.first().map_or(0.0, |r| r.t) + warmup_s;
    let (mut fsum, mut fn_) = (0.0, 0usize);
    let (mut psum, mut pn) = (0.0, 0usize);
    for (row, &i) in run.rows.iter().zip(&run.input_index) {
        let [t, x, y, px, py] = *row;
        if t < t_start {
            continue;
        }
        let (rx, ry) = reference(&track.rows[i]);
        fsum += (x - rx).powi(2) + (y - ry).powi(2);
        fn_ += 1;
        if let Some((rx, ry)) = reference_at(track, t + horizon) {
            psum += (px - rx).powi(2) + (py - ry).powi(2);
            pn += 1;
        }
    }
    let mse = |sum: f64, n: usize| (n > 0).then(|| sum / (2.0 * n as f64));
    Scores {
        filter: run.kind,
        filter_mse: mse(fsum, fn_),
        prediction_mse: mse(psum, pn),
        filter_samples: fn_,
        prediction_samples: pn,
        rejected: run.stats.rejected(),
        initializations: run.stats.initializations,
    }
}

/// Every filter of [`FilterKind::ALL`] run over `track` and scored, with their runs.
pub fn compare_all(
    track: &Track,
    config: &TrackingConfig,
    horizon: f64,
) -> Vec<(Scores, FilterRun)> {
    FilterKind::ALL
        .iter()
        .map(|&kind| {
            let run = run_filter(kind, config, track, horizon);
            (score(track, &run, horizon, config.compare_warmup_s), run)
        })
        .collect()
}

fn sci(v: Option<f64>) -> String {
    v.map_or("-".to_string(), |v| format!("{v:.4e}"))
}

/// The Table 2-style text table, with paper B's numbers beside ours.
pub fn format_table(scores: &[Scores], reference_is_truth: bool, horizon: f64) -> String {
    let mut out = format!(
        "MSE (m², mean over x and y) vs {}; prediction {horizon} s ahead\n",
        if reference_is_truth {
            "ground truth"
        } else {
            "measurements"
        }
    );
    out.push_str(&format!(
        "{:<8} {:>12} {:>12} {:>12} {:>12} {:>9}\n",
        "filter", "filter", "paper B", "prediction", "paper B", "rejected"
    ));
    for s in scores {
        let (pf, pp) = paper_b(s.filter);
        out.push_str(&format!(
            "{:<8} {:>12} {:>12} {:>12} {:>12} {:>9}\n",
            s.filter.name(),
            sci(s.filter_mse),
            sci(pf),
            sci(s.prediction_mse),
            sci(pp),
            s.rejected
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::track_file::parse_track;

    #[test]
    fn interpolates_the_reference_and_scores_known_errors() {
        let track = parse_track(
            "t,x,y,true_x,true_y\n0,9,9,0,0\n1,9,9,1,2\n2,9,9,2,4\n",
            "t.csv",
        )
        .unwrap();
        assert_eq!(reference_at(&track, 0.5), Some((0.5, 1.0)));
        assert_eq!(reference_at(&track, 2.0), Some((2.0, 4.0)));
        assert_eq!(reference_at(&track, 2.1), None);
        let run = FilterRun {
            kind: FilterKind::Kf,
            input_index: vec![0, 1, 2],
            // filtered off by (0.1, 0) everywhere; predictions 1 s ahead off by (0, 0.2)
            rows: vec![
                [0.0, 0.1, 0.0, 1.0, 2.2],
                [1.0, 1.1, 2.0, 2.0, 4.2],
                [2.0, 2.1, 4.0, 0.0, 0.0],
            ],
            stats: TrackerStats::default(),
        };
        let s = score(&track, &run, 1.0, 0.0);
        assert!((s.filter_mse.unwrap() - 0.01 / 2.0).abs() < 1e-15);
        assert!((s.prediction_mse.unwrap() - 0.04 / 2.0).abs() < 1e-15);
        assert_eq!((s.filter_samples, s.prediction_samples), (3, 2));
        let s = score(&track, &run, 1.0, 1.5);
        assert_eq!((s.filter_samples, s.prediction_samples), (1, 0));
        assert_eq!(s.prediction_mse, None);
    }

    #[test]
    fn without_truth_the_measurements_are_the_reference() {
        let track = parse_track("t,x,y\n0,1,1\n1,2,2\n", "m.csv").unwrap();
        assert_eq!(reference_at(&track, 0.25), Some((1.25, 1.25)));
    }

    #[test]
    fn table_lists_every_filter_with_the_papers_numbers() {
        let scores: Vec<Scores> = FilterKind::ALL
            .iter()
            .map(|&f| Scores {
                filter: f,
                filter_mse: Some(1e-6),
                prediction_mse: None,
                filter_samples: 1,
                prediction_samples: 0,
                rejected: 0,
                initializations: 1,
            })
            .collect();
        let t = format_table(&scores, true, 1.0);
        for f in FilterKind::ALL {
            assert!(t.contains(&format!("\n{:<8}", f.name())), "{t}");
        }
        assert!(t.contains("7.1537e-6") && t.contains("3.3175e-4"), "{t}");
    }
}
