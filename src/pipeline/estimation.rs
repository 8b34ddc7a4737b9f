//! The estimation thread: one tracker per object class (paper B §4, SPEC §4), and the
//! choice of the target handed to the planner.
//!
//! Each detection batch updates the tracker of every class it measured, at the batch's
//! capture time (latency compensation: the filter state is for the instant the frames
//! were exposed), and reports a miss to the trackers of the other classes. Measurements
//! use the `[tracking]` measurement variance `r`.
//!
//! Target: the current target stays while its estimate is fresh (age ≤
//! `pipeline.stale_after_s`); otherwise the class with the newest fresh estimate, ties in
//! [`ObjectClass::ALL`] order; with no fresh estimate the last target's (stale) estimate
//! is still published so that the planner's guard knows where the stale target was. The
//! acceleration of the published [`ObjectTrack`] is the tracker's model's,
//! `a ≈ (v(t + h) − v(t))/h` with `h` = 0.1 s of its own prediction.
//!
//! The track goes to the planner through a wait-free handoff; times are host monotonic
//! seconds (the planner maps them to robot time).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use super::channel::DropOldestReceiver;
use super::inference::DetectionBatch;
use super::status::{Shared, TrackerSummary};
use super::tap::{PREDICTION_S, TrackSample, TrackTap, TrackView};
use crate::control::clock;
use crate::control::handoff::HandoffWriter;
use crate::estimate::{FilterKind, Observation, Tracker, TrackingConfig, build_tracker};
use crate::object::ObjectClass;
use crate::plan::task::ObjectTrack;

/// Prediction step used to read the model's acceleration (s).
const ACCEL_STEP_S: f64 = 0.1;

/// One tracker per allowed class and the current target.
pub struct ClassTrackers {
    trackers: Vec<(ObjectClass, Box<dyn Tracker>)>,
    target: Option<ObjectClass>,
    filter: &'static str,
}

impl ClassTrackers {
    /// A `kind` tracker for each class in `classes` (allocated here, once).
    pub fn new(kind: FilterKind, config: &TrackingConfig, classes: &[ObjectClass]) -> Self {
        let trackers: Vec<(ObjectClass, Box<dyn Tracker>)> = classes
            .iter()
            .map(|&c| (c, build_tracker(kind, config)))
            .collect();
        ClassTrackers {
            filter: trackers.first().map_or(kind.name(), |(_, t)| t.name()),
            trackers,
            target: None,
        }
    }

    /// The tracker of `class`, if it is tracked.
    pub fn tracker_of(&self, class: ObjectClass) -> Option<&dyn Tracker> {
        self.trackers
            .iter()
            .find(|(c, _)| *c == class)
            .map(|(_, t)| t.as_ref())
    }

    /// Updates with one batch: measured classes are corrected, the others miss a frame.
    /// Returns the number of rejected measurements.
    pub fn apply(&mut self, batch: &DetectionBatch) -> u64 {
        let mut rejected = 0;
        for (class, tracker) in &mut self.trackers {
            match batch.measurements.iter().find(|m| m.class == *class) {
                Some(m) => {
                    let obs = Observation {
                        position: m.position,
                        covariance: None,
                    };
                    if let Err(e) = tracker.update(batch.t, &obs) {
                        tracing::debug!("{} tracker rejected a measurement: {e}", class.name());
                        rejected += 1;
                    }
                }
                None => tracker.miss(batch.t),
            }
        }
        rejected
    }

    fn track_of(tracker: &dyn Tracker, class: ObjectClass) -> Option<ObjectTrack> {
        let e = tracker.estimate()?;
        let ahead = tracker.predict(e.t + ACCEL_STEP_S)?;
        let acceleration = (ahead.velocity - e.velocity) / ACCEL_STEP_S;
        Some(ObjectTrack {
            class,
            t: e.t,
            position: e.position,
            velocity: e.velocity,
            acceleration: if acceleration.iter().all(|v| v.is_finite()) {
                acceleration
            } else {
                nalgebra::Vector3::zeros()
            },
        })
    }

    /// Chooses the target at host time `now_s` (see the module doc).
    pub fn select(&mut self, now_s: f64, stale_after_s: f64) -> Option<ObjectTrack> {
        let tracks: Vec<ObjectTrack> = self
            .trackers
            .iter()
            .filter_map(|(c, t)| Self::track_of(t.as_ref(), *c))
            .collect();
        let fresh = |t: &ObjectTrack| t.age(now_s) <= stale_after_s;
        let current = self
            .target
            .and_then(|c| tracks.iter().find(|t| t.class == c).copied());
        if let Some(t) = current
            && fresh(&t)
        {
            return Some(t);
        }
        let newest = tracks
            .iter()
            .filter(|t| fresh(t))
            .fold(None::<ObjectTrack>, |best, t| match best {
                Some(b) if b.t >= t.t => Some(b),
                _ => Some(*t),
            });
        match newest {
            Some(t) => {
                self.target = Some(t.class);
                Some(t)
            }
            None => current,
        }
    }

    /// Per class `batch` measures and its tracker has an estimate: the measurement minus
    /// the tracker's prediction at the batch's time (call before [`apply`](Self::apply)).
    pub fn innovations(
        &self,
        batch: &DetectionBatch,
    ) -> Vec<(ObjectClass, nalgebra::Vector3<f64>)> {
        self.trackers
            .iter()
            .filter_map(|(class, tracker)| {
                let m = batch.measurements.iter().find(|m| m.class == *class)?;
                let predicted = tracker.predict(batch.t)?;
                Some((*class, m.position - predicted.position))
            })
            .collect()
    }

    /// Every class with an estimate, with its prediction [`PREDICTION_S`] ahead.
    pub fn views(&self) -> Vec<TrackView> {
        self.trackers
            .iter()
            .filter_map(|(class, tracker)| {
                let e = tracker.estimate()?;
                Some(TrackView {
                    class: *class,
                    position: e.position,
                    velocity: e.velocity,
                    predicted: tracker.predict(e.t + PREDICTION_S).map(|p| p.position),
                    covariance: tracker.position_covariance(),
                })
            })
            .collect()
    }

    /// The trackers' state for the status line.
    pub fn summary(&self, target: Option<ObjectTrack>) -> TrackerSummary {
        let mut tracked = [false; 3];
        let (mut accepted, mut rejected) = (0, 0);
        for (c, t) in &self.trackers {
            tracked[c.index()] = t.estimate().is_some();
            let s = t.stats();
            accepted += s.accepted;
            rejected += s.rejected();
        }
        TrackerSummary {
            filter: self.filter,
            target,
            tracked,
            accepted,
            rejected,
        }
    }
}

/// How long the thread waits for a batch before re-publishing (target ageing).
const POLL: Duration = Duration::from_millis(20);

/// The estimation thread's body: runs until `stop` or the inference side is gone.
pub fn run_estimation(
    mut trackers: ClassTrackers,
    batches: DropOldestReceiver<DetectionBatch>,
    mut out: HandoffWriter<Option<ObjectTrack>>,
    stale_after_s: f64,
    shared: Arc<Shared>,
    stop: Arc<AtomicBool>,
    tap: TrackTap,
) {
    while !stop.load(Ordering::Relaxed) {
        match batches.recv_timeout(POLL) {
            Ok(Some(batch)) => {
                shared.batches.fetch_add(1, Ordering::Relaxed);
                let innovations = if tap.is_on() {
                    trackers.innovations(&batch)
                } else {
                    Vec::new()
                };
                trackers.apply(&batch);
                if tap.is_on() {
                    tap.offer(TrackSample {
                        t: batch.t,
                        innovations,
                        tracks: trackers.views(),
                        target: trackers.target,
                    });
                }
            }
            Ok(None) => {}
            Err(_) => break,
        }
        let now = clock::now_ns() as f64 * 1e-9;
        let target = trackers.select(now, stale_after_s);
        out.write(target);
        shared.set_tracker(trackers.summary(target));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::inference::Measurement;
    use nalgebra::Vector3;

    fn batch(t: f64, seen: &[(ObjectClass, [f64; 3])]) -> DetectionBatch {
        DetectionBatch {
            t,
            measurements: seen
                .iter()
                .map(|(c, p)| Measurement {
                    class: *c,
                    position: Vector3::from(*p),
                })
                .collect(),
        }
    }

    fn trackers() -> ClassTrackers {
        ClassTrackers::new(
            FilterKind::Kf,
            &TrackingConfig::default(),
            &ObjectClass::ALL,
        )
    }

    #[test]
    fn keeps_a_fresh_target_and_switches_when_it_goes_stale() {
        let mut t = trackers();
        assert_eq!(t.select(0.0, 0.5), None);
        for k in 0..10 {
            let tk = f64::from(k) * 0.033;
            t.apply(&batch(
                tk,
                &[
                    (ObjectClass::Orange, [0.7, 0.3, 0.04]),
                    (ObjectClass::Bottle, [0.78, 0.5, 0.1]),
                ],
            ));
        }
        let first = t.select(0.3, 0.5).expect("a target");
        assert_eq!(first.class, ObjectClass::Orange, "ties go in class order");
        assert!((first.position - Vector3::new(0.7, 0.3, 0.04)).norm() < 0.01);
        // Only the bottle is seen from now on: the orange stays the target while fresh.
        for k in 10..20 {
            t.apply(&batch(
                f64::from(k) * 0.033,
                &[(ObjectClass::Bottle, [0.78, 0.5, 0.1])],
            ));
        }
        let now = 19.0 * 0.033;
        assert_eq!(
            t.select(now, 0.5).map(|x| x.class),
            Some(ObjectClass::Orange)
        );
        // Once the orange's estimate is older than 0.5 s, the bottle takes over.
        assert_eq!(
            t.select(9.0 * 0.033 + 0.6, 0.5).map(|x| x.class),
            Some(ObjectClass::Bottle)
        );
        let s = t.summary(None);
        assert_eq!(s.filter, "kf");
        assert!(s.tracked[ObjectClass::Bottle.index()]);
        assert!(!s.tracked[ObjectClass::Bowl.index()]);
        assert_eq!(s.accepted, 30);
    }

    #[test]
    fn a_stale_target_is_still_published_when_nothing_is_fresh() {
        let mut t = trackers();
        t.apply(&batch(1.0, &[(ObjectClass::Bowl, [0.45, 0.25, 0.1])]));
        t.apply(&batch(1.033, &[(ObjectClass::Bowl, [0.45, 0.25, 0.1])]));
        let fresh = t.select(1.05, 0.5).expect("fresh");
        let stale = t.select(5.0, 0.5).expect("stale but known");
        assert_eq!(fresh.t, stale.t);
        assert!(stale.age(5.0) > 0.5);
    }

    #[test]
    fn rejects_non_finite_measurements() {
        let mut t = trackers();
        let rejected = t.apply(&batch(1.0, &[(ObjectClass::Orange, [f64::NAN, 0.0, 0.0])]));
        assert_eq!(rejected, 1);
        assert_eq!(t.select(1.0, 0.5), None);
    }
}
