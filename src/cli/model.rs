//! `graspd model --q … [--qd …] [--frame …]`: one JSON object with the model's terms.
//! (Implementation in progress.)

use anyhow::Result;

/// Arguments of `graspd model`.
#[derive(clap::Args)]
pub struct ModelArgs {
    /// Joint positions Q1,...,Q7 (rad).
    #[arg(long, allow_hyphen_values = true)]
    pub q: String,
}

/// Prints the model terms as JSON.
pub fn run(_args: &ModelArgs) -> Result<()> {
    anyhow::bail!("not implemented yet")
}
