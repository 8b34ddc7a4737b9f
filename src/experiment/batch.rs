//! Batch simulation: many [`run_trial`]s in parallel on the available cores (each
//! trial single-threaded and deterministic for its seed), aggregated into the rows of
//! the papers' tables (per scenario × object × belt speed × filter).

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use serde::Serialize;

use super::trial::{
    Fidelity, Recording, Scenario, TrialError, TrialResult, TrialSpec, run_trial_recorded,
};
use crate::config::Config;
use crate::estimate::FilterKind;
use crate::experiment::failure::FailureReason;
use crate::experiment::trace;
use crate::model::PandaModel;

/// One row of the results.
#[derive(Debug, Clone, Serialize)]
pub struct ResultRow {
    /// `static` or `conveyor`.
    pub scenario: String,
    /// Object class.
    pub object: String,
    /// Belt speed (m/s).
    pub speed: f64,
    /// Tracking filter.
    pub filter: String,
    /// Where the boxes came from: `model` or `render`.
    pub fidelity: String,
    /// Trials run.
    pub trials: usize,
    /// Successful trials.
    pub successes: usize,
    /// successes / trials.
    pub success_rate: f64,
    /// Mean distance TCP → object centre when the hand closed (m).
    pub mean_grasp_error_m: f64,
    /// Mean time to the release over successful trials (s).
    pub mean_cycle_time_s: f64,
    /// Failed trials per reason (`experiment::failure`).
    pub failures: BTreeMap<FailureReason, usize>,
    /// The most frequent failure reason with one example of its message, if any failed.
    pub top_failure: Option<String>,
}

/// Runs every spec on `workers` threads; calls `progress(done, total)` as trials finish.
/// With `trace_dir`, each trial's per-frame trace is written there as it finishes
/// (`trial_NNNN.csv`, N its index in `specs`). Returns the results in spec order.
pub fn run_batch(
    config: &Config,
    model: &PandaModel,
    specs: &[TrialSpec],
    workers: usize,
    realtime: bool,
    trace_dir: Option<&Path>,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Vec<TrialResult>, TrialError> {
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<TrialResult>>> = Mutex::new(vec![None; specs.len()]);
    let first_error: Mutex<Option<TrialError>> = Mutex::new(None);
    let workers = if realtime { 1 } else { workers.max(1) };
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= specs.len() {
                        break;
                    }
                    let recording = Recording {
                        profile: i == 0,
                        trace: trace_dir.is_some(),
                    };
                    let outcome = run_trial_recorded(config, model, &specs[i], recording, realtime)
                        .and_then(|mut r| {
                            if let Some(dir) = trace_dir {
                                trace::write_trial(dir, i, &r.trace)?;
                                r.trace = Vec::new();
                            }
                            Ok(r)
                        });
                    match outcome {
                        Ok(r) => {
                            if let Ok(mut v) = results.lock() {
                                v[i] = Some(r);
                            }
                        }
                        Err(e) => {
                            if let Ok(mut f) = first_error.lock() {
                                f.get_or_insert(e);
                            }
                            next.store(specs.len(), Ordering::Relaxed);
                        }
                    }
                    progress(done.fetch_add(1, Ordering::Relaxed) + 1, specs.len());
                }
            });
        }
    });
    if let Some(e) = first_error.into_inner().ok().flatten() {
        return Err(e);
    }
    let results = results.into_inner().unwrap_or_default();
    Ok(results.into_iter().flatten().collect())
}

/// Aggregates results into rows, one per scenario × object × speed × filter × fidelity.
pub fn aggregate(specs: &[TrialSpec], results: &[TrialResult]) -> Vec<ResultRow> {
    type Key = (Scenario, &'static str, u64, &'static str, Fidelity);
    let mut groups: BTreeMap<Key, Vec<&TrialResult>> = BTreeMap::new();
    for (s, r) in specs.iter().zip(results) {
        let filter = if s.scenario == Scenario::Static {
            "-"
        } else {
            s.filter.name()
        };
        let key = (
            s.scenario,
            s.class.name(),
            (s.speed * 1e6).round() as u64,
            filter,
            s.fidelity,
        );
        groups.entry(key).or_default().push(r);
    }
    groups
        .into_iter()
        .map(|((scenario, object, speed, filter, fidelity), rs)| {
            let successes = rs.iter().filter(|r| r.success).count();
            let errors: Vec<f64> = rs.iter().filter_map(|r| r.grasp_error_m).collect();
            let cycles: Vec<f64> = rs
                .iter()
                .filter(|r| r.success)
                .filter_map(|r| r.cycle_time_s)
                .collect();
            let mean = |v: &[f64]| {
                if v.is_empty() {
                    f64::NAN
                } else {
                    v.iter().sum::<f64>() / v.len() as f64
                }
            };
            let mut failures: BTreeMap<FailureReason, usize> = BTreeMap::new();
            for f in rs.iter().filter(|r| !r.success).filter_map(|r| r.failure) {
                *failures.entry(f).or_default() += 1;
            }
            let top_failure = failures.iter().max_by_key(|(_, n)| **n).map(|(f, n)| {
                let example = rs
                    .iter()
                    .filter(|r| r.failure == Some(*f))
                    .find_map(|r| r.abort.clone().or(r.safety_stop.clone()));
                match example {
                    Some(e) => format!("{f} ({n}x; e.g. {e})"),
                    None => format!("{f} ({n}x)"),
                }
            });
            ResultRow {
                scenario: scenario.name().into(),
                object: object.into(),
                speed: speed as f64 / 1e6,
                filter: filter.into(),
                fidelity: fidelity.name().into(),
                trials: rs.len(),
                successes,
                success_rate: successes as f64 / rs.len().max(1) as f64,
                mean_grasp_error_m: mean(&errors),
                mean_cycle_time_s: mean(&cycles),
                failures,
                top_failure,
            }
        })
        .collect()
}

/// The specs of a batch: static trials per object, conveyor trials per object × speed
/// × filter; seeds `seed, seed+1, …` per group so groups are comparable (and so are
/// batches of either fidelity).
pub fn specs(
    static_objects: &[crate::object::ObjectClass],
    conveyor_objects: &[crate::object::ObjectClass],
    speeds: &[f64],
    filters: &[FilterKind],
    trials: usize,
    seed: u64,
    fidelity: Fidelity,
) -> Vec<TrialSpec> {
    let mut out = Vec::new();
    for &class in static_objects {
        for k in 0..trials {
            out.push(TrialSpec {
                scenario: Scenario::Static,
                class,
                speed: 0.0,
                filter: FilterKind::Kf,
                seed: seed + k as u64,
                fidelity,
            });
        }
    }
    for &class in conveyor_objects {
        for &speed in speeds {
            for &filter in filters {
                for k in 0..trials {
                    out.push(TrialSpec {
                        scenario: Scenario::Conveyor,
                        class,
                        speed,
                        filter,
                        seed: seed + k as u64,
                        fidelity,
                    });
                }
            }
        }
    }
    out
}
