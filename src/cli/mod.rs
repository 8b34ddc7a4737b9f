//! One file per subcommand; each has an `Args` struct (clap) and a `run` function.

pub mod check_config;
pub mod localize;
pub mod model;
