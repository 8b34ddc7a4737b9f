//! One file per subcommand; each has an `Args` struct (clap) and a `run` function.

pub mod calibrate;
pub mod calibrate_extrinsics;
pub mod calibrate_record;
pub mod check_config;
pub mod common;
pub mod ctl;
pub mod detect;
pub mod dmp;
pub mod doctor;
pub mod localize;
pub mod model;
pub mod render;
pub mod replay;
pub mod run;
mod run_control;
mod run_outcome;
pub mod sim;
mod sim_batch;
pub mod sim_fit_boxes;
mod sim_plot;
pub mod teach;
pub mod track;
pub mod track_gen;
mod track_plot;
