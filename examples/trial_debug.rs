//! Prints single trials with their grasp offsets (a debugging aid for the planners):
//! `cargo run --release --example trial_debug -- conveyor 0.06 pf 20`.
use graspd::config::Config;
use graspd::estimate::FilterKind;
use graspd::experiment::trial::{Scenario, TrialSpec, run_trial};
use graspd::model::PandaModel;
use graspd::object::ObjectClass;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let scenario = if args.get(1).map(String::as_str) == Some("static") {
        Scenario::Static
    } else {
        Scenario::Conveyor
    };
    let speed: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0.06);
    let filter = if args.get(3).map(String::as_str) == Some("kf") {
        FilterKind::Kf
    } else {
        FilterKind::Pf
    };
    let n: u64 = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(10);
    let class = match args.get(5).map(String::as_str) {
        Some("orange") => ObjectClass::Orange,
        Some("bottle") => ObjectClass::Bottle,
        _ => ObjectClass::Bowl,
    };
    let config = match std::env::var_os("GRASPD_CONFIG") {
        Some(p) => Config::load(std::path::Path::new(&p))?,
        None => Config::embedded_sim()?,
    };
    let model = PandaModel::embedded()?;
    for seed in 1..=n {
        let spec = TrialSpec {
            scenario,
            class,
            speed,
            filter,
            seed,
            fidelity: Default::default(),
        };
        let r = run_trial(&config, &model, &spec, false, false)?;
        println!(
            "seed {seed:3} success {} track {:?} filtered {} est {:?} offset {:?} abort {:?} stop {:?}",
            r.success,
            r.tracking_error_at_grasp_m.map(|v| (v * 1000.0).round()),
            r.follow_filtered,
            r.estimate_error_m.map(|o| o.map(|v| (v * 1000.0).round())),
            r.grasp_offset_m.map(|o| o.map(|v| (v * 1000.0).round())),
            r.abort,
            r.safety_stop
        );
    }
    Ok(())
}
