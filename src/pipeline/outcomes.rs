//! What a run achieved and what went wrong, for the summary `graspd run` prints at its
//! end: objects placed, tasks aborted and why, and every fault event counted by kind
//! with its first message (the event log itself keeps only the newest events).

use std::collections::BTreeMap;

use super::status::EventKind;

/// Distinct reasons kept per kind (further ones are counted, not kept).
const REASONS_KEPT: usize = 8;

/// Counts with the first few distinct reasons.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tally {
    /// How many.
    pub count: u64,
    /// Distinct reasons in order of first appearance, with their counts.
    pub reasons: Vec<(String, u64)>,
}

impl Tally {
    /// Counts one occurrence of `reason`.
    pub fn add(&mut self, reason: &str) {
        self.count += 1;
        if let Some(r) = self.reasons.iter_mut().find(|(r, _)| r == reason) {
            r.1 += 1;
        } else if self.reasons.len() < REASONS_KEPT {
            self.reasons.push((reason.to_string(), 1));
        }
    }

    /// `reason ×n; reason` (the first few).
    pub fn describe(&self) -> String {
        self.reasons
            .iter()
            .map(|(r, n)| {
                if *n > 1 {
                    format!("{r} ×{n}")
                } else {
                    r.clone()
                }
            })
            .collect::<Vec<_>>()
            .join("; ")
    }
}

/// The run's outcomes so far.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunOutcomes {
    /// Tasks that ended with the object placed.
    pub placed: u64,
    /// Tasks that gave up, and why.
    pub aborted: Tally,
    /// Fault events by kind.
    pub faults: BTreeMap<String, Tally>,
    /// Recoveries from a fault on request.
    pub recoveries: u64,
}

impl RunOutcomes {
    /// Counts a fault event (and recoveries).
    pub fn record_event(&mut self, kind: EventKind, message: &str) {
        if kind == EventKind::Recovered {
            self.recoveries += 1;
        }
        if kind.is_fault() {
            self.faults
                .entry(format!("{kind:?}"))
                .or_default()
                .add(message);
        }
    }

    /// One line of words: objects placed, aborts, faults.
    pub fn describe(&self) -> String {
        let mut line = format!(
            "{} object{} placed",
            self.placed,
            if self.placed == 1 { "" } else { "s" }
        );
        if self.aborted.count > 0 {
            line.push_str(&format!(
                ", {} task{} aborted ({})",
                self.aborted.count,
                if self.aborted.count == 1 { "" } else { "s" },
                self.aborted.describe()
            ));
        }
        if self.faults.is_empty() {
            line.push_str("; no faults");
        } else {
            let faults: Vec<String> = self
                .faults
                .iter()
                .map(|(kind, t)| format!("{kind} ×{}: {}", t.count, t.describe()))
                .collect();
            line.push_str(&format!("; faults: {}", faults.join(" | ")));
        }
        if self.recoveries > 0 {
            line.push_str(&format!("; {} recovered on request", self.recoveries));
        }
        line
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_tasks_and_faults_with_their_reasons() {
        let mut o = RunOutcomes::default();
        assert_eq!(o.describe(), "0 objects placed; no faults");
        o.placed = 2;
        o.aborted.add("the hand closed without the orange");
        o.aborted.add("the hand closed without the orange");
        o.record_event(EventKind::LoopFault, "driver error `injected`");
        o.record_event(EventKind::TaskStep, "task: waiting → step 1");
        o.record_event(EventKind::Recovered, "recovered");
        let text = o.describe();
        assert!(
            text.starts_with("2 objects placed, 2 tasks aborted ("),
            "{text}"
        );
        assert!(
            text.contains("the hand closed without the orange ×2"),
            "{text}"
        );
        assert!(
            text.contains("LoopFault ×1: driver error `injected`"),
            "{text}"
        );
        assert!(text.contains("1 recovered on request"), "{text}");
        assert!(!text.contains("TaskStep"), "{text}");
    }
}
