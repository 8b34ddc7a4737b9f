//! One file per subcommand; each has an `Args` struct (clap) and a `run` function.

pub mod check_config;
pub mod model;
pub mod track;
pub mod track_gen;
mod track_plot;
