//! `graspd check-config FILE`: validate and print the effective configuration.

use std::path::PathBuf;

use anyhow::Result;
use graspd::config::Config;

/// Arguments of `graspd check-config`.
#[derive(clap::Args)]
pub struct CheckConfigArgs {
    /// The TOML file to check.
    pub file: PathBuf,
}

/// Validates `args.file`; prints the effective config (every default filled in) on stdout.
pub fn run(args: &CheckConfigArgs) -> Result<()> {
    let config = Config::load(&args.file)?;
    println!(
        "# effective configuration of {} (valid)",
        args.file.display()
    );
    print!("{}", config.to_toml_string());
    Ok(())
}
