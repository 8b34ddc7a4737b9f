//! `graspd dmp --demo DEMO.csv --out OUT.csv [--start X,Y,Z,QX,QY,QZ,QW]
//! [--goal X,Y,Z,QX,QY,QZ,QW] [--difference] [--duration S] [--dt S] [--plot OUT.svg]
//! [--config FILE]`: learn a Cartesian DMP from a demonstration and write a rollout.
//!
//! No `--start`: start at the demo's start. No `--goal` and no `--difference`: the
//! demo's goal. `--difference` (needs `--start`): paper A eq. 24, goal = start + the
//! demonstrated displacement. Output: the demonstration CSV layout. Stdout: one
//! line of JSON `{"samples": N, "duration_s": S, "goal_error_m": E, "rmse_to_demo_m": R}`
//! (the last only when start and goal are the demo's); stderr: the same errors for
//! the orientation (rad).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use graspd::config::Config;
use graspd::motion::demo::{self, QUATERNION_NORM_TOLERANCE};
use graspd::motion::{CartesianDmp, CartesianTrajectory, Demonstration, Goal, Pose, RolloutSpec};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use plotters::prelude::*;
use serde::Serialize;

/// Arguments of `graspd dmp`.
#[derive(clap::Args)]
pub struct DmpArgs {
    /// Demonstration CSV (`t,x,y,z,qx,qy,qz,qw`).
    #[arg(long, value_name = "DEMO.csv")]
    pub demo: PathBuf,
    /// Where to write the rollout (same columns as the demonstration).
    #[arg(long, value_name = "OUT.csv")]
    pub out: PathBuf,
    /// Start pose `X,Y,Z,QX,QY,QZ,QW` (m, unit quaternion; base frame). Default: the demo's start.
    #[arg(long, value_name = "X,Y,Z,QX,QY,QZ,QW", allow_hyphen_values = true)]
    pub start: Option<String>,
    /// Goal pose `X,Y,Z,QX,QY,QZ,QW`. Default: the demo's goal.
    #[arg(long, value_name = "X,Y,Z,QX,QY,QZ,QW", allow_hyphen_values = true)]
    pub goal: Option<String>,
    /// Difference-based DMP (paper A eq. 24): goal = start + the demonstrated displacement
    /// (orientation: the demonstrated relative rotation applied to the start). Needs --start.
    #[arg(long)]
    pub difference: bool,
    /// Rollout duration (s). Default: the demo's.
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    pub duration: Option<f64>,
    /// Output sample interval (s). Default: the demo's mean sample interval.
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    pub dt: Option<f64>,
    /// Also draw x, y, z and the orientation of demo and rollout over time (SVG).
    #[arg(long, value_name = "OUT.svg")]
    pub plot: Option<PathBuf>,
    /// Config file for `[motion]` (default: the embedded config/sim.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

/// The stdout summary; field order is the contract's.
#[derive(Serialize)]
struct Summary {
    samples: usize,
    duration_s: f64,
    goal_error_m: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    rmse_to_demo_m: Option<f64>,
}

/// Parses `X,Y,Z,QX,QY,QZ,QW`.
pub(crate) fn parse_pose(flag: &str, text: &str) -> Result<Pose> {
    let fields: Vec<&str> = text.split(',').map(str::trim).collect();
    if fields.len() != 7 {
        bail!(
            "{flag} `{text}` has {} values; expected 7: X,Y,Z,QX,QY,QZ,QW (m, unit quaternion)",
            fields.len()
        );
    }
    let mut v = [0.0; 7];
    for (i, (f, name)) in fields
        .iter()
        .zip(["X", "Y", "Z", "QX", "QY", "QZ", "QW"])
        .enumerate()
    {
        let x: f64 = f
            .parse()
            .with_context(|| format!("{flag}: {name} is `{f}`, not a number"))?;
        if !x.is_finite() {
            bail!("{flag}: {name} is {x}; values must be finite");
        }
        v[i] = x;
    }
    let q = Quaternion::new(v[6], v[3], v[4], v[5]);
    let norm = q.norm();
    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        bail!(
            "{flag}: quaternion (QX,QY,QZ,QW) has norm {norm}; must be 1 within {QUATERNION_NORM_TOLERANCE}"
        );
    }
    Ok(Pose::new(
        Vector3::new(v[0], v[1], v[2]),
        UnitQuaternion::from_quaternion(q),
    ))
}

fn fmt_pose(p: &Pose) -> String {
    let q = p.orientation.quaternion();
    format!(
        "{},{},{},{},{},{},{}",
        p.position.x, p.position.y, p.position.z, q.i, q.j, q.k, q.w
    )
}

/// Position (m) and orientation (rad) RMSE of the rollout against the demo, in
/// normalised time (the rollout may be slower or faster).
fn rmse_to_demo(demo: &Demonstration, traj: &CartesianTrajectory) -> (f64, f64) {
    let t0 = demo.samples()[0].t;
    let scale = traj.duration() / demo.duration();
    let (mut sp, mut sq) = (0.0, 0.0);
    for s in demo.samples() {
        let (p, q) = traj.sample((s.t - t0) * scale);
        sp += (p - s.pose.position).norm_squared();
        sq += q.angle_to(&s.pose.orientation).powi(2);
    }
    let n = demo.samples().len() as f64;
    ((sp / n).sqrt(), (sq / n).sqrt())
}

/// Runs `graspd dmp`.
pub fn run(args: &DmpArgs) -> Result<()> {
    let config = match &args.config {
        Some(path) => Config::load(path)?,
        None => Config::embedded_sim()?,
    };
    if args.difference && args.start.is_none() {
        bail!(
            "--difference needs --start (the arm's current pose): its goal is start + the demonstrated displacement"
        );
    }
    if args.difference && args.goal.is_some() {
        bail!(
            "--difference and --goal exclude each other: --difference makes the goal from --start"
        );
    }
    let demo = Demonstration::load(&args.demo)?;
    let start = match &args.start {
        Some(text) => parse_pose("--start", text)?,
        None => demo.start(),
    };
    let goal = match (&args.goal, args.difference) {
        (Some(text), _) => Goal::Explicit(parse_pose("--goal", text)?),
        (None, true) => Goal::Difference,
        (None, false) => Goal::Demo,
    };
    let dmp = CartesianDmp::learn(&demo, &config.motion)
        .with_context(|| format!("learning from {}", args.demo.display()))?;
    let dt = args.dt.unwrap_or(demo.mean_interval());
    let traj = dmp.rollout(&RolloutSpec {
        start,
        goal,
        duration_s: args.duration,
        dt_s: dt,
    })?;

    let goal_pose = traj.goal();
    let last = traj.final_pose();
    let goal_error_m = (last.position - goal_pose.position).norm();
    let goal_error_rad = last.orientation.angle_to(&goal_pose.orientation);
    let own_start_and_goal = args.start.is_none() && args.goal.is_none() && !args.difference;
    let rmse = own_start_and_goal.then(|| rmse_to_demo(&demo, &traj));

    let mode = match goal {
        Goal::Demo => "demo goal",
        Goal::Explicit(_) => "explicit goal",
        Goal::Difference => "difference (paper A eq. 24)",
    };
    let m = &config.motion;
    let metadata = vec![
        format!("generated by graspd dmp from {}", args.demo.display()),
        format!("mode: {mode}"),
        format!("start: {}", fmt_pose(&start)),
        format!("goal: {}", fmt_pose(&goal_pose)),
        format!("duration_s: {}, dt_s: {dt}", traj.duration()),
        format!(
            "dmp: kernels {}, alpha {}, beta {}, alpha_x {}",
            m.kernels, m.alpha, m.beta, m.alpha_x
        ),
    ];
    write_rollout(&args.out, &metadata, &traj)?;
    if let Some(plot) = &args.plot {
        draw_plot(plot, &demo, &traj)
            .with_context(|| format!("cannot draw the plot {}", plot.display()))?;
    }

    let summary = Summary {
        samples: traj.len(),
        duration_s: traj.duration(),
        goal_error_m,
        rmse_to_demo_m: rmse.map(|r| r.0),
    };
    println!("{}", serde_json::to_string(&summary)?);
    match rmse {
        Some((_, r)) => {
            eprintln!("orientation: goal error {goal_error_rad:.3e} rad, rmse to demo {r:.3e} rad")
        }
        None => eprintln!("orientation: goal error {goal_error_rad:.3e} rad"),
    }
    Ok(())
}

fn write_rollout(path: &Path, metadata: &[String], traj: &CartesianTrajectory) -> Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    demo::write_csv(&mut w, metadata, traj.iter())
        .and_then(|()| w.flush())
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Points per drawn series at most (keeps the SVG small).
const PLOT_POINTS: usize = 1000;

/// Quaternion components with the sign kept continuous (q and −q are one rotation).
fn continuous_quaternions(qs: impl Iterator<Item = UnitQuaternion<f64>>) -> Vec<[f64; 4]> {
    let mut out: Vec<[f64; 4]> = Vec::new();
    for q in qs {
        let mut c = [q.i, q.j, q.k, q.w];
        if let Some(prev) = out.last() {
            let dot: f64 = prev.iter().zip(&c).map(|(a, b)| a * b).sum();
            if dot < 0.0 {
                c.iter_mut().for_each(|v| *v = -*v);
            }
        }
        out.push(c);
    }
    out
}

/// One panel: several `(name, colour, demo series, rollout series)`.
type Lines = Vec<(&'static str, RGBColor, Vec<(f64, f64)>, Vec<(f64, f64)>)>;

fn draw_plot(path: &Path, demo: &Demonstration, traj: &CartesianTrajectory) -> Result<()> {
    let t0 = demo.samples()[0].t;
    let step = |n: usize| n.div_ceil(PLOT_POINTS).max(1);
    let ds = step(demo.samples().len());
    let rs = step(traj.len());
    let demo_t: Vec<f64> = demo
        .samples()
        .iter()
        .step_by(ds)
        .map(|s| s.t - t0)
        .collect();
    let roll_t: Vec<f64> = (0..traj.len())
        .step_by(rs)
        .map(|k| traj.time_of(k))
        .collect();
    let demo_p: Vec<Vector3<f64>> = demo
        .samples()
        .iter()
        .step_by(ds)
        .map(|s| s.pose.position)
        .collect();
    let roll_p: Vec<Vector3<f64>> = traj
        .poses()
        .iter()
        .step_by(rs)
        .map(|p| p.position)
        .collect();
    let mut all_q = continuous_quaternions(
        demo.samples()
            .iter()
            .step_by(ds)
            .map(|s| s.pose.orientation)
            .chain(traj.poses().iter().step_by(rs).map(|p| p.orientation)),
    );
    let roll_q = all_q.split_off(demo_t.len());
    let demo_q = all_q;

    let zip = |t: &[f64], v: &mut dyn Iterator<Item = f64>| -> Vec<(f64, f64)> {
        t.iter().copied().zip(v).collect()
    };
    let colours = [RED, GREEN, BLUE, MAGENTA];
    let mut panels: Vec<(String, Lines)> = Vec::new();
    for (i, name) in ["x", "y", "z"].into_iter().enumerate() {
        panels.push((
            format!("{name} (m)"),
            vec![(
                name,
                colours[i],
                zip(&demo_t, &mut demo_p.iter().map(|p| p[i])),
                zip(&roll_t, &mut roll_p.iter().map(|p| p[i])),
            )],
        ));
    }
    let mut qlines: Lines = Vec::new();
    for (i, name) in ["qx", "qy", "qz", "qw"].into_iter().enumerate() {
        qlines.push((
            name,
            colours[i],
            zip(&demo_t, &mut demo_q.iter().map(|q| q[i])),
            zip(&roll_t, &mut roll_q.iter().map(|q| q[i])),
        ));
    }
    panels.push(("orientation (quaternion)".to_string(), qlines));

    let t_max = demo.duration().max(traj.duration());
    let root = SVGBackend::new(path, (900, 1100)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(
        "Demonstration (dashed) and DMP rollout (solid)",
        ("sans-serif", 22),
    )?;
    for (area, (label, lines)) in root.split_evenly((panels.len(), 1)).iter().zip(&panels) {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for (_, _, d, r) in lines {
            for &(_, v) in d.iter().chain(r) {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
        if !(lo.is_finite() && hi.is_finite()) {
            (lo, hi) = (-1.0, 1.0);
        }
        let pad = ((hi - lo) * 0.08).max(1e-3);
        let mut chart = ChartBuilder::on(area)
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..t_max, (lo - pad)..(hi + pad))?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_desc(label.as_str())
            .light_line_style(WHITE.mix(0.0))
            .draw()?;
        for (name, colour, d, r) in lines {
            let colour = *colour;
            chart.draw_series(DashedLineSeries::new(
                d.iter().copied(),
                6,
                4,
                colour.mix(0.5).stroke_width(3),
            ))?;
            chart
                .draw_series(LineSeries::new(r.iter().copied(), colour.stroke_width(1)))?
                .label(*name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
    }
    root.present()?;
    Ok(())
}
