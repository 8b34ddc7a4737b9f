//! `graspd sim --scenario static|conveyor|all`: batch trials, tables like the papers'.

use std::io::Write;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use graspd::config::Config;
use graspd::estimate::FilterKind;
use graspd::experiment::batch::{ResultRow, aggregate, run_batch, specs};
use graspd::experiment::trial::Fidelity;
use graspd::model::PandaModel;
use graspd::object::ObjectClass;
use graspd::vision::DetectError;

use super::sim::{FidelityArg, ScenarioArg, SimArgs};

/// Paper B Table 5: grasp success (%) with PF and KF at 2, 6, 10, 14 cm/s.
const PAPER_B_PF: [(f64, f64); 4] = [(0.02, 98.2), (0.06, 95.4), (0.10, 91.6), (0.14, 88.6)];
const PAPER_B_KF: [(f64, f64); 4] = [(0.02, 92.4), (0.06, 90.6), (0.10, 86.6), (0.14, 84.0)];

fn class(name: &str) -> Result<ObjectClass> {
    ObjectClass::ALL
        .into_iter()
        .find(|c| c.name() == name.trim())
        .ok_or_else(|| {
            anyhow::anyhow!("--objects: unknown object `{name}`; known: orange, bottle, bowl")
        })
}

fn filter(name: &str) -> Result<FilterKind> {
    FilterKind::NAMED
        .into_iter()
        .find(|f| f.name() == name.trim())
        .ok_or_else(|| {
            anyhow::anyhow!(
                "--filters: unknown filter `{name}`; known: pf, pf-paper, kf, kf-lf, fir, avg, median, linfit"
            )
        })
}

fn paper_rate(row: &ResultRow) -> Option<f64> {
    let table = match row.filter.as_str() {
        "pf" => &PAPER_B_PF,
        "kf" => &PAPER_B_KF,
        _ => return None,
    };
    table
        .iter()
        .find(|(v, _)| (v - row.speed).abs() < 1e-9)
        .map(|(_, r)| *r)
}

fn print_rows(rows: &[ResultRow]) {
    println!(
        "{:<9} {:<7} {:>7} {:<8} {:<8} {:>6} {:>9} {:>8} {:>10} {:>9} {:>8}",
        "scenario",
        "object",
        "speed",
        "filter",
        "fidelity",
        "trials",
        "successes",
        "rate %",
        "grasp err",
        "cycle s",
        "paper %"
    );
    for r in rows {
        let paper = paper_rate(r).map_or("-".to_string(), |p| format!("{p:.1}"));
        let speed = if r.scenario == "static" {
            "-".to_string()
        } else {
            format!("{:.2}", r.speed)
        };
        println!(
            "{:<9} {:<7} {:>7} {:<8} {:<8} {:>6} {:>9} {:>8.1} {:>8.1}mm {:>9.2} {:>8}",
            r.scenario,
            r.object,
            speed,
            r.filter,
            r.fidelity,
            r.trials,
            r.successes,
            100.0 * r.success_rate,
            r.mean_grasp_error_m * 1e3,
            r.mean_cycle_time_s,
            paper
        );
        if let Some(f) = &r.top_failure {
            println!("          most frequent failure: {f}");
        }
    }
}

/// `--fidelity render` runs the configured detector in every trial: start it once here
/// so that a missing model or runtime stops the batch before any trial, with the fix.
fn check_detector(config: &Config) -> Result<()> {
    match graspd::vision::detect::from_config(&config.detector) {
        Ok(_) => Ok(()),
        Err(e @ DetectError::ModelMissing { .. }) => bail!(
            "--fidelity render runs the configured detector: {e} (the repository ships \
             models/sim_detector.onnx: run graspd from the repository root, or give its \
             absolute path as detector.yolo.model in a --config file; --fidelity model needs no detector)"
        ),
        Err(e) => bail!("--fidelity render runs the configured detector, which cannot start: {e}"),
    }
}

/// Runs the batch and prints the table (or JSON).
pub fn run(args: &SimArgs, config: &Config, model: &PandaModel) -> Result<()> {
    if args.trials == 0 || args.trials > 100_000 {
        bail!("--trials {} is not allowed: give 1 to 100000", args.trials);
    }
    if let Some(v) = args
        .speeds
        .iter()
        .find(|v| !(v.is_finite() && **v > 0.0 && **v <= 1.0))
    {
        bail!("--speeds: {v} m/s is not allowed; give belt speeds above 0 and at most 1 m/s");
    }
    let filters = args
        .filters
        .iter()
        .map(|f| filter(f))
        .collect::<Result<Vec<_>>>()?;
    let chosen = args
        .objects
        .as_ref()
        .map(|o| o.iter().map(|n| class(n)).collect::<Result<Vec<_>>>())
        .transpose()?;
    let (mut statics, mut movers) = (Vec::new(), Vec::new());
    if matches!(args.scenario, ScenarioArg::Static | ScenarioArg::All) {
        statics = chosen
            .clone()
            .unwrap_or(vec![ObjectClass::Orange, ObjectClass::Bottle]);
        if let Some(c) = statics.iter().find(|c| **c == ObjectClass::Bowl) {
            bail!(
                "--objects: the static plan (paper A) is for the orange and the bottle, not the {}",
                c.name()
            );
        }
    }
    if matches!(args.scenario, ScenarioArg::Conveyor | ScenarioArg::All) {
        movers = match (&chosen, args.scenario) {
            (Some(c), ScenarioArg::Conveyor) => c.clone(),
            _ => vec![ObjectClass::Bowl],
        };
        if let Some(c) = movers.iter().find(|c| **c != ObjectClass::Bowl) {
            bail!(
                "--objects: the conveyor plan grasps from the top; use the bowl (paper B), not the {}",
                c.name()
            );
        }
    }
    let fidelity = match args.fidelity {
        FidelityArg::Model => Fidelity::Model,
        FidelityArg::Render => Fidelity::Render,
    };
    let specs = specs(
        &statics,
        &movers,
        &args.speeds,
        &filters,
        args.trials,
        args.seed,
        fidelity,
    );
    if fidelity == Fidelity::Render {
        check_detector(config)?;
    }
    // Contact physics decides every grasp: without MuJoCo there is no simulation (no
    // fallback), so say so before any trial starts.
    graspd::sim::physics::engine::open()
        .map_err(|e| anyhow::anyhow!("contact physics (MuJoCo) is unavailable: {e}"))?;
    if let Some(path) = &args.record {
        record_trial(path, args.trial, config, model, &specs, args.realtime)?;
    }
    let workers = std::thread::available_parallelism().map_or(1, |n| n.get());
    let started = Instant::now();
    let quiet = args.json;
    let progress = |done: usize, total: usize| {
        if !quiet && (done == total || done.is_multiple_of((total / 50).max(1))) {
            let width = 30;
            let filled = done * width / total.max(1);
            eprint!(
                "\r[{}{}] {done}/{total} trials",
                "#".repeat(filled),
                " ".repeat(width - filled)
            );
            if done == total {
                eprintln!();
            }
            let _ = std::io::stderr().flush();
        }
    };
    if let Some(dir) = &args.trace {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("--trace: cannot create {}", dir.display()))?;
    }
    let results = run_batch(
        config,
        model,
        &specs,
        workers,
        args.realtime,
        args.trace.as_deref(),
        &progress,
    )?;
    let elapsed = started.elapsed().as_secs_f64();
    let rows = aggregate(&specs, &results);
    if args.json {
        let results_json: Vec<_> = rows
            .iter()
            .map(|r| {
                serde_json::json!({
                    "scenario": r.scenario, "object": r.object, "speed": r.speed, "filter": r.filter, "fidelity": r.fidelity,
                    "trials": r.trials, "successes": r.successes, "success_rate": r.success_rate,
                    "failures": r.failures.iter().map(|(f, n)| (f.name(), *n)).collect::<std::collections::BTreeMap<_, _>>(),
                })
            })
            .collect();
        println!(
            "{}",
            serde_json::json!({ "results": results_json, "elapsed_s": elapsed })
        );
    } else {
        print_rows(&rows);
        println!(
            "{} trials in {elapsed:.1} s on {workers} threads",
            specs.len()
        );
    }
    if let Some(dir) = &args.plot {
        super::sim_plot::write(dir, &results, &rows)?;
        if !args.json {
            println!("plots written to {}", dir.display());
        }
    }
    Ok(())
}

/// `--record FILE --trial N`: runs trial `n` of `specs` once more with a recorder (a
/// trial is deterministic for its seed: the batch's trial `n` is the same run).
fn record_trial(
    path: &std::path::Path,
    n: usize,
    config: &Config,
    model: &PandaModel,
    specs: &[graspd::experiment::trial::TrialSpec],
    realtime: bool,
) -> Result<()> {
    use graspd::experiment::trial::{Recording, run_trial_observed};
    use graspd::experiment::trial_recording::TrialRecorder;
    let Some(spec) = specs.get(n) else {
        bail!(
            "--trial {n}: the batch has {} trials (0 to {})",
            specs.len(),
            specs.len().saturating_sub(1)
        );
    };
    let file = std::fs::File::create(path)
        .with_context(|| format!("--record: cannot create {}", path.display()))?;
    let mut recorder = TrialRecorder::new(
        std::io::BufWriter::new(file),
        model.clone(),
        config.cameras.clone(),
    )
    .with_context(|| format!("--record: writing {}", path.display()))?;
    let result = run_trial_observed(
        config,
        model,
        spec,
        Recording::default(),
        realtime,
        &mut recorder,
    )?;
    let outcome = match (&result.failure, result.success) {
        (_, true) => "success".to_string(),
        (Some(f), false) => format!("failure: {}", f.name()),
        (None, false) => "failure".to_string(),
    };
    recorder.event(
        result.sim_time_s,
        "trial",
        "TrialEnd",
        &format!(
            "trial {n} ({} {}, {:.2} m/s, seed {}): {outcome}",
            spec.scenario.name(),
            spec.class.name(),
            spec.speed,
            spec.seed
        ),
    );
    let messages = recorder
        .finish()
        .with_context(|| format!("--record: writing {}", path.display()))?;
    eprintln!(
        "recorded trial {n} ({} {}, seed {}: {outcome}) to {}: {messages} messages",
        spec.scenario.name(),
        spec.class.name(),
        spec.seed,
        path.display()
    );
    Ok(())
}
