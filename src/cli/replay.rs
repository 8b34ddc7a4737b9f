//! `graspd replay FILE`: the summary of a recording (`graspd run --record`, `graspd sim
//! --record`): its duration, per topic the schema, message count and rate, then the task
//! events in order. `--json` prints the same as one JSON object.

use std::path::PathBuf;

use anyhow::{Context, Result};
use graspd::record::{self, topics::TASK_EVENTS};

/// Arguments of `graspd replay`.
#[derive(clap::Args)]
pub struct ReplayArgs {
    /// The MCAP file.
    pub file: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Reads and summarizes the recording.
pub fn run(args: &ReplayArgs) -> Result<()> {
    let file = std::fs::File::open(&args.file)
        .with_context(|| format!("opening the recording {}", args.file.display()))?;
    let summary = record::summarize(file, TASK_EVENTS)
        .with_context(|| format!("reading the recording {}", args.file.display()))?;
    let start = summary.span_ns.map_or(0, |(a, _)| a);
    let events: Vec<(f64, serde_json::Value)> = summary
        .events
        .iter()
        .map(|(t, text)| {
            let value =
                serde_json::from_str(text).unwrap_or(serde_json::Value::String(text.clone()));
            (t.saturating_sub(start) as f64 * 1e-9, value)
        })
        .collect();
    if args.json {
        let topics: Vec<serde_json::Value> = summary
            .topics
            .values()
            .map(|t| {
                serde_json::json!({
                    "topic": t.topic, "schema": t.schema, "encoding": t.encoding,
                    "messages": t.count, "rate_hz": t.rate_hz(),
                })
            })
            .collect();
        let events: Vec<serde_json::Value> = events
            .iter()
            .map(|(t, e)| serde_json::json!({"t_s": t, "event": e}))
            .collect();
        println!(
            "{}",
            serde_json::json!({
                "file": args.file.display().to_string(),
                "duration_s": summary.duration_s(),
                "chunks": summary.chunks,
                "messages": summary.topics.values().map(|t| t.count).sum::<u64>(),
                "topics": topics,
                "events": events,
            })
        );
        return Ok(());
    }
    println!(
        "{}: {:.2} s, {} messages on {} topics, {} chunks",
        args.file.display(),
        summary.duration_s(),
        summary.topics.values().map(|t| t.count).sum::<u64>(),
        summary.topics.len(),
        summary.chunks
    );
    println!(
        "{:<32} {:<28} {:>9} {:>9}",
        "topic", "schema", "messages", "rate Hz"
    );
    for t in summary.topics.values() {
        println!(
            "{:<32} {:<28} {:>9} {:>9.1}",
            t.topic,
            t.schema,
            t.count,
            t.rate_hz()
        );
    }
    println!("task events ({}):", events.len());
    for (t, e) in &events {
        let field = |k: &str| e.get(k).and_then(|v| v.as_str()).unwrap_or("");
        println!(
            "  {t:8.3} s  {:<10} {:<15} {}",
            field("stage"),
            field("kind"),
            field("message")
        );
    }
    Ok(())
}
