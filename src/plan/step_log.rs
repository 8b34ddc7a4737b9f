//! The bookkeeping both task plans share ([`super::pick_place::PickPlace`],
//! [`super::conveyor::ConveyorGrasp`]): the current step and when it began, the record of
//! the steps done, and why the plan aborted.

/// One finished step of a plan and its timing.
#[derive(Debug, Clone, PartialEq)]
pub struct StepRecord {
    /// Step name.
    pub name: &'static str,
    /// Robot time it started (s).
    pub start_s: f64,
    /// Robot time it ended (s).
    pub end_s: f64,
}

/// A plan's step: its name for logs and reports.
pub trait PlanStep: Copy + PartialEq {
    /// The step's name (`TaskStatus::Running` carries it).
    fn name(self) -> &'static str;
}

/// The current step, when it began, the steps done and the abort reason.
#[derive(Debug, Clone)]
pub struct StepLog<S> {
    /// The current step.
    pub step: S,
    /// When it began (s).
    pub since: f64,
    records: Vec<StepRecord>,
    abort_reason: String,
}

impl<S: PlanStep> StepLog<S> {
    /// A plan starting in `first` at time 0.
    pub fn new(first: S) -> Self {
        StepLog {
            step: first,
            since: 0.0,
            records: Vec::new(),
            abort_reason: String::new(),
        }
    }

    /// Ends the current step at `now` (recorded) and begins `step`.
    pub fn enter(&mut self, step: S, now: f64) {
        self.records.push(StepRecord {
            name: self.step.name(),
            start_s: self.since,
            end_s: now,
        });
        tracing::debug!(
            step = self.step.name(),
            took_s = now - self.since,
            "step done"
        );
        self.restart(step, now);
    }

    /// Begins `step` at `now` without recording the current one.
    pub fn restart(&mut self, step: S, now: f64) {
        self.step = step;
        self.since = now;
    }

    /// Keeps why the plan aborted (what [`Self::abort_reason`] returns).
    pub fn set_abort_reason(&mut self, why: &str) {
        self.abort_reason = why.to_string();
    }

    /// Why the plan aborted (empty until it did).
    pub fn abort_reason(&self) -> &str {
        &self.abort_reason
    }

    /// The steps done so far with their timing.
    pub fn records(&self) -> &[StepRecord] {
        &self.records
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Clone, Copy, PartialEq)]
    enum Demo {
        A,
        B,
    }

    impl PlanStep for Demo {
        fn name(self) -> &'static str {
            match self {
                Demo::A => "a",
                Demo::B => "b",
            }
        }
    }

    #[test]
    fn steps_are_recorded_with_their_timing_and_restarts_are_not() {
        let mut log = StepLog::new(Demo::A);
        log.enter(Demo::B, 1.5);
        assert_eq!((log.step, log.since), (Demo::B, 1.5));
        log.restart(Demo::B, 2.0);
        log.enter(Demo::A, 3.0);
        assert_eq!(
            log.records(),
            [
                StepRecord {
                    name: "a",
                    start_s: 0.0,
                    end_s: 1.5
                },
                StepRecord {
                    name: "b",
                    start_s: 2.0,
                    end_s: 3.0
                },
            ]
        );
        assert_eq!(log.abort_reason(), "");
        log.set_abort_reason("why");
        assert_eq!(log.abort_reason(), "why");
    }
}
