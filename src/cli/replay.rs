//! `graspd replay FILE`: the summary of a recording (`graspd run --record`, `graspd sim
//! --record`): its duration, per topic the schema, message count and rate, then the task
//! events in order. `--json` prints the same as one JSON object.
//!
//! A recording cut off by a kill (no footer) or damaged is summarized up to the first
//! record that cannot be read, with a warning on stderr naming the byte offset and why;
//! `--json` says `"complete": false` and `"stopped": {"offset", "reason"}`. The exit status
//! is non-zero only when nothing before that record is readable.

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
    let size = file.metadata().map(|m| m.len()).ok();
    let summary = record::summarize(file, TASK_EVENTS)
        .with_context(|| format!("reading the recording {}", args.file.display()))?;
    if let Some(stop) = &summary.stopped {
        let of = size.map_or_else(String::new, |n| format!(" of {n}"));
        let what = format!(
            "{}: reading stopped at byte {}{of}: {}",
            args.file.display(),
            stop.offset,
            stop.reason
        );
        if summary.messages() == 0 {
            anyhow::bail!("{what}; nothing readable before it");
        }
        eprintln!(
            "warning: {what}; the summary below covers the {} intact chunks ({} messages) before it",
            summary.chunks,
            summary.messages()
        );
    }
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
                "messages": summary.messages(),
                "complete": summary.stopped.is_none(),
                "stopped": summary.stopped.as_ref().map(|s| serde_json::json!({
                    "offset": s.offset, "reason": s.reason,
                })),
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
        summary.messages(),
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
