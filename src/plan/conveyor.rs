//! Grasping a moving object (paper B §5.8, SPEC §5): meet it where it will be.
//!
//! **Meeting point.** With the tracker's prediction `x̂(t)` and the arm's motion-time
//! model `T(d) = max(T_min, 1.875 d / v_max)` (a minimum-jerk segment of length `d`),
//! iterate `t_m ← now + T(|x̂(t_m) + h − p_arm|) + T_descend` (a fixed point: where will
//! the object be when the arm can get there). The meeting point must lie in
//! `[tasks] reach_min..reach_max`; a plan that fails is retried on the next estimates,
//! and the task aborts (the arm stays clear) once planning has failed for
//! [`PLAN_RETRY_S`] and the object itself is outside that box.
//! **Gait.** `T_descend` and the approach's `v_max` are the plan's gait
//! ([`Gait::ladder`]): the nominal `[tasks] descend_s`, `approach_speed` first, then
//! quicker ones in even steps down to `descend_min_s` and up to `approach_speed_max`;
//! the gentlest whose meeting lies in reach and whose object is still in reach when the
//! hand has closed wins (failing that, the one in reach that meets earliest). A bowl on a
//! 20 cm/s belt is past the waiting pose when it is first planned, and the nominal
//! approach (0.27 m/s on average) cannot catch it in reach.
//! **Speed along the belt.** With the belt's direction known (`[tasks] belt_direction`)
//! the plan's speed along it is the least-squares slope of the track's own estimates
//! over the confidence window once they span [`MIN_URGENT_AGE_S`]
//! ([`history_velocity`]); the filter's velocity before that and across the belt. A
//! filter started on wrong boxes kept a velocity state 25 % above the slope of its own
//! positions for seconds, and every meeting point looked out of reach.
//! The arm starts only when the estimate is confident: the track's constant-velocity
//! motion explains its own estimates of the last `[tasks] confirm_window_s` within
//! `confirm_tolerance_m` ([`explains_history`]: a young track, or one a disturbance is
//! pushing, is not yet believed), unless waiting that long would lose the meeting point
//! (it would leave the reachable box); and always when two successive estimates agree —
//! the older one's prediction at the newer one's time within [`TRACK_AGREEMENT_M`] of
//! it — and both give a plan:
//! one estimate pulled away by an outlier detection must not send the arm to a wrong
//! place. (Comparing the meeting points, or the velocities, would be too strict: a 1 cm/s
//! velocity difference moves a meeting 2 s ahead by 2 cm; the Kalman filter's velocity
//! jumps by more than that from frame to frame, and waiting for it to settle let objects
//! pass out of reach in the batch trials. The descent corrects a velocity error from the
//! live track anyway.)
//!
//! **Approach.** A segment to the hover point `g(t_m − T_descend/2) + h` (`g` the grasp
//! point on the predicted object, h = `hover_m` above), then the descent: the target
//! follows the track, `p(t) = g(t) + (h + δ_z)(1 − s(τ)) ẑ + δ_xy (1 − τ)²` with `s` the
//! minimum-jerk profile over `T_descend` and `δ` the hover point's offset from the live
//! grasp point at the descent's start (continuity; about `v T_descend / 2`): the hand
//! starts at rest, its horizontal speed rises evenly to the object's, and it is over the
//! grasp point before it is low.
//! The hand starts closing when it arrives at the grasp point (fully open until then; see
//! [`ConveyorGrasp::new`]) and keeps following the object until closed.
//!
//! **Through the occlusion.** From the approach on, the arm and then the hand hide the
//! object from the top camera (the planned occlusion), so estimates stop or the tracker
//! even declares the object lost. The approach and the descent follow the track held at
//! the last estimate, predicted with the belt's motion model ([`BeltModel`]: the velocity
//! along the belt kept, the one across it dying out over `[tasks] cross_belt_s`, the
//! height held — the tracker's acceleration, extrapolated over seconds, would dominate
//! and mislead), until the planned occlusion ends
//! ([`BLIND_MARGIN_S`] after the meeting time: the hand has closed). A newer estimate
//! corrects the held track's position when it lies within [`REACQUIRE_GATE_M`] of the
//! prediction (and its velocity when it agrees with the planned one, else it comes from
//! a re-initialized track, or from the cut boxes of a bowl the hand is covering, whose
//! centres drift away from the hand); one further away means the object left its path
//! ([`occluded_track_with`]).
//!
//! **Abort.** The track lost (no estimate after the planned occlusion, or the object off
//! its predicted path) stops the approach or the descent: the arm rises `hover_m` and the
//! task aborts; nothing moves toward a lost target.
//! After the grasp: lift, carry to above the place location, lower the object onto it
//! ([`Move::set_down`]: the last `touchdown_m` at most at `touchdown_speed`, the release
//! starting once the table holds the object up), open, return.

use nalgebra::{UnitQuaternion, Vector3};

use super::TasksConfig;
use super::grasp_point::{grasp_offset, levelling_orientation, top_grasp_orientation};
use super::hand_wait::{closing_stuck, opening_stuck};
use super::moves::Move;
use super::pick_place::MoveRunner;
use super::segment::Segment;
use super::step_log::{PlanStep, StepLog, StepRecord};
use super::task::{
    CurrentMotion, ObjectTrack, PlannerAction, PlannerInput, TaskPlanner, TaskStatus,
    retreat_upward,
};
use crate::control::{CartesianTarget, ControlCommand, TrajectoryPoint};
use crate::object::ObjectClass;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Step {
    GoWait,
    WaitTrack,
    Approach,
    Descend,
    Lift,
    Carry,
    Lower,
    Release,
    Return,
    Done,
    Aborted,
}

impl PlanStep for Step {
    fn name(self) -> &'static str {
        match self {
            Step::GoWait => "go to the waiting pose",
            Step::WaitTrack => "wait for track",
            Step::Approach => "approach meeting point",
            Step::Descend => "descend with the object, grasp",
            Step::Lift => "lift",
            Step::Carry => "carry to place",
            Step::Lower => "lower to place",
            Step::Release => "release",
            Step::Return => "return",
            Step::Done => "done",
            Step::Aborted => "aborted",
        }
    }
}

/// Planning is retried on fresh estimates for this long before the task gives up (s).
pub const PLAN_RETRY_S: f64 = 1.0;
/// Estimated object speeds above this (m/s) are not believed: the track is too young.
pub const MAX_OBJECT_SPEED: f64 = 0.5;
/// Two successive estimates agree when the older one, predicted to the newer one's
/// time, is this close to it (m).
pub const TRACK_AGREEMENT_M: f64 = 0.02;
/// The planned occlusion ends this long after the meeting time (s): the hand's closing
/// (`[gripper] closing_time_s` = 0.8 s in the shipped configs) plus 0.2 s.
pub const BLIND_MARGIN_S: f64 = 1.0;
/// A newer estimate during the planned occlusion further than this from the held track's
/// prediction (m, belt plane) means the object left its path: half the bowl's 15 cm
/// diameter, beyond which the open fingers (±3 cm about the wall) cannot take it anyway.
pub const REACQUIRE_GATE_M: f64 = 0.075;
/// During the planned occlusion a newer estimate's velocity replaces the held one only
/// when within this (m/s) of it; a larger jump comes from a re-initialized track.
pub const VELOCITY_AGREEMENT_MPS: f64 = 0.02;
/// The youngest track (s, from its first estimate the plan kept) a plan may start on by
/// agreement alone, when waiting for confidence would lose the meeting: a filter's young
/// velocity can be half the belt's speed off, and then any plan later looks out of reach
/// (seed 11 of `graspd sim --scenario conveyor --speeds 0.10 --seed 1`: a 0.27 s old
/// track at 19 cm/s against 10). Independent of `confirm_window_s`, so that a longer
/// confidence window does not hold a fast object until it is out of reach.
pub const MIN_URGENT_AGE_S: f64 = 0.5;
/// Estimates kept for the confidence test (30 fps × `confirm_window_s` ≤ 2 s, and more).
const HISTORY_LEN: usize = 80;
/// Gaits from the nominal to the quickest ([`Gait::ladder`]): the nominal and three
/// quicker ones in even steps.
pub const GAIT_STEPS: usize = 4;

/// How quickly the arm goes for one meeting: the approach's peak speed and the descent's
/// duration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gait {
    /// Peak speed of the approach segment to the hover point (m/s).
    pub approach_speed: f64,
    /// Duration of the descent from the hover point onto the object (s).
    pub descend_s: f64,
}

impl Gait {
    /// `[tasks] approach_speed`, `descend_s`.
    pub fn nominal(tasks: &TasksConfig) -> Self {
        Gait {
            approach_speed: tasks.approach_speed,
            descend_s: tasks.descend_s,
        }
    }

    /// The gaits a plan tries, gentlest first: from the nominal in [`GAIT_STEPS`] even steps
    /// to `approach_speed_max` and `descend_min_s`; the nominal alone when those equal it.
    pub fn ladder(tasks: &TasksConfig) -> impl Iterator<Item = Gait> {
        let nominal = Gait::nominal(tasks);
        let quickest = Gait {
            approach_speed: tasks.approach_speed_max,
            descend_s: tasks.descend_min_s,
        };
        let steps = if quickest == nominal { 1 } else { GAIT_STEPS };
        (0..steps).map(move |k| {
            if k == 0 {
                return nominal;
            }
            let f = k as f64 / (steps - 1) as f64;
            Gait {
                approach_speed: nominal.approach_speed
                    + f * (quickest.approach_speed - nominal.approach_speed),
                descend_s: nominal.descend_s + f * (quickest.descend_s - nominal.descend_s),
            }
        })
    }
}

/// The belt's motion model over seconds: constant velocity in the belt plane, the height
/// of the estimate held (the belt is horizontal).
pub fn belt_predict(track: &ObjectTrack, t: f64) -> Vector3<f64> {
    let dt = t - track.t;
    Vector3::new(
        track.position.x + track.velocity.x * dt,
        track.position.y + track.velocity.y * dt,
        track.position.z,
    )
}

/// The belt's motion model with the belt's direction known (`[tasks] belt_direction`,
/// `cross_belt_s`): ahead in time the velocity along the belt is kept and the one across
/// it dies out exponentially over `cross_s` (objects ride the belt; a push across it, or
/// a young track's error, does not last); the height is held. Back in time, and with no
/// direction known, it is [`belt_predict`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeltModel {
    /// Unit direction of travel in the belt plane, if known.
    pub along: Option<Vector3<f64>>,
    /// Time over which a velocity across the belt dies out (s); 0 = not extrapolated.
    pub cross_s: f64,
}

impl BeltModel {
    /// The model of `[tasks]`.
    pub fn of(tasks: &TasksConfig) -> Self {
        let [x, y] = tasks.belt_direction;
        BeltModel {
            along: Vector3::new(x, y, 0.0).try_normalize(1e-6),
            cross_s: tasks.cross_belt_s.max(0.0),
        }
    }

    /// Where the object of `track` is at `t`.
    pub fn predict(&self, track: &ObjectTrack, t: f64) -> Vector3<f64> {
        let dt = t - track.t;
        let Some(u) = self.along.filter(|_| dt > 0.0) else {
            return belt_predict(track, t);
        };
        let v = Vector3::new(track.velocity.x, track.velocity.y, 0.0);
        let along = u * v.dot(&u);
        let across = v - along;
        let fade = if self.cross_s > 0.0 {
            self.cross_s * (1.0 - (-dt / self.cross_s).exp())
        } else {
            0.0
        };
        track.position + along * dt + across * fade
    }
}

fn horizontal(d: &Vector3<f64>) -> f64 {
    d.x.hypot(d.y)
}

/// Whether `track`'s constant-velocity motion ([`belt_predict`]) explains the estimates
/// `(t, position)` of `history` from the last `window_s` before the track's time, each
/// within `tolerance_m` in the belt plane, and the history reaches back past the window's
/// start (the track is at least that old). `window_s` ≤ 0 turns the test off.
pub fn explains_history(
    track: &ObjectTrack,
    history: impl IntoIterator<Item = (f64, Vector3<f64>)>,
    window_s: f64,
    tolerance_m: f64,
) -> bool {
    if window_s <= 0.0 {
        return true;
    }
    let start = track.t - window_s;
    let (mut covered, mut inside) = (false, 0usize);
    for (t, p) in history {
        if t > track.t {
            continue;
        }
        if t <= start {
            covered = true;
            continue;
        }
        inside += 1;
        if horizontal(&(belt_predict(track, t) - p)) > tolerance_m {
            return false;
        }
    }
    covered && inside >= 2
}

/// The least-squares velocity in the belt plane of the estimates `(t, position)` of
/// `history` from the last `window_s` up to `track`'s time, when they span at least
/// `min_span_s` (at least 3 of them); `None` otherwise. On a belt the object moves at a
/// constant velocity between pushes, and a filter's velocity state can stay off the slope
/// of its own position estimates for seconds after a wrong start (seed 38 of `graspd sim
/// --scenario conveyor --speeds 0.14 --filters pf --seed 1`: 0.17 m/s for 3 s while its
/// positions moved at 0.136 m/s, every meeting point then past the reach).
pub fn history_velocity(
    track: &ObjectTrack,
    history: impl IntoIterator<Item = (f64, Vector3<f64>)>,
    window_s: f64,
    min_span_s: f64,
) -> Option<Vector3<f64>> {
    let start = track.t - window_s;
    let (mut n, mut st, mut stt) = (0.0, 0.0, 0.0);
    let (mut sp, mut stp) = (Vector3::zeros(), Vector3::zeros());
    let (mut t_min, mut t_max) = (f64::INFINITY, f64::NEG_INFINITY);
    for (t, p) in history {
        if t > track.t || t < start || !p.iter().all(|v| v.is_finite()) {
            continue;
        }
        // Times relative to the track's, for a well-conditioned sum.
        let u = t - track.t;
        n += 1.0;
        st += u;
        stt += u * u;
        sp += p;
        stp += p * u;
        t_min = t_min.min(t);
        t_max = t_max.max(t);
    }
    let den = n * stt - st * st;
    if n < 3.0 || t_max - t_min < min_span_s || den <= 0.0 {
        return None;
    }
    let v = (stp * n - sp * st) / den;
    Some(Vector3::new(v.x, v.y, 0.0)).filter(|v| v.iter().all(|c| c.is_finite()))
}

/// The track the approach and the descent follow during the planned occlusion (which
/// ends at `blind_until`), from the `held` one and the newest `live` one, if any (see
/// the module doc): [`occluded_track_with`] without a belt direction, a live velocity
/// compared with the held one. `Err` = the track is lost: the reason, for the abort.
/// (The plan uses [`occluded_track_with`]; this plain form serves the tests.)
#[cfg(test)]
pub(crate) fn occluded_track(
    held: &ObjectTrack,
    live: Option<&ObjectTrack>,
    now: f64,
    blind_until: f64,
    stale_s: f64,
) -> Result<ObjectTrack, String> {
    let plain = BeltModel {
        along: None,
        cross_s: 0.0,
    };
    occluded_track_with(
        held,
        &held.velocity,
        live,
        now,
        blind_until,
        stale_s,
        &plain,
    )
}

/// The track the approach and the descent follow during the planned occlusion (which
/// ends at `blind_until`), from the `held` one and the newest `live` one, if any (see
/// the module doc), predicted with `belt`. A live velocity is taken only within
/// [`VELOCITY_AGREEMENT_MPS`] of `planned`, the velocity of the estimate the approach
/// was planned on (compared with the held one instead, a run of small steps could walk
/// it anywhere: the boxes of an object the hand is covering are cut, and their centres
/// drift away from the hand). `Err` = the track is lost: the reason, for the abort.
pub fn occluded_track_with(
    held: &ObjectTrack,
    planned: &Vector3<f64>,
    live: Option<&ObjectTrack>,
    now: f64,
    blind_until: f64,
    stale_s: f64,
    belt: &BeltModel,
) -> Result<ObjectTrack, String> {
    if let Some(l) = live.filter(|l| l.t > held.t) {
        let off = horizontal(&(belt.predict(held, l.t) - l.position));
        if !off.is_finite() || off > REACQUIRE_GATE_M {
            return Err(format!(
                "the object's track was lost: a new estimate lies {off:.3} m off its predicted path"
            ));
        }
        let velocity = if horizontal(&(l.velocity - planned)) <= VELOCITY_AGREEMENT_MPS {
            l.velocity
        } else {
            held.velocity
        };
        return Ok(ObjectTrack {
            velocity,
            acceleration: Vector3::zeros(),
            ..*l
        });
    }
    if now <= blind_until || held.age(now) <= stale_s {
        Ok(*held)
    } else {
        Err(format!(
            "the object's track was lost: no estimate for {:.2} s, past the planned occlusion",
            held.age(now)
        ))
    }
}

fn min_jerk(tau: f64) -> f64 {
    let u = tau.clamp(0.0, 1.0);
    u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
}

/// The conveyor plan for one object.
#[derive(Debug)]
pub struct ConveyorGrasp {
    tasks: TasksConfig,
    class: ObjectClass,
    place: Vector3<f64>,
    steps: StepLog<Step>,
    runner: MoveRunner,
    pose: Option<(Vector3<f64>, UnitQuaternion<f64>)>,
    home: Option<(Vector3<f64>, UnitQuaternion<f64>)>,
    /// Where the arm is (the loop's last published pose).
    arm: Option<(Vector3<f64>, UnitQuaternion<f64>)>,
    detections: u32,
    last_t: f64,
    meet_t: f64,
    descend_from: Vector3<f64>,
    offset: Vector3<f64>,
    /// The TCP's grasp point minus the object's centre (the bowl's rim offset).
    hold: Vector3<f64>,
    /// The grasp offset chosen when the approach starts, kept to the grasp: the side of the
    /// bowl the hand takes does not flip when the centre crosses the line the choice turns
    /// on ([`grasp_offset`]: the rim nearer the base) during the descent.
    rim: Option<Vector3<f64>>,
    close_sent: bool,
    open_sent: bool,
    wait_started: bool,
    plan_failing_since: Option<f64>,
    /// The estimate of the last plan not yet confirmed by a newer one.
    candidate: Option<ObjectTrack>,
    /// The newest estimates `(t, position)`, oldest first, for the confidence test.
    history: std::collections::VecDeque<(f64, Vector3<f64>)>,
    /// The track the approach and descent follow (see [`occluded_track_with`]).
    held: Option<ObjectTrack>,
    /// The velocity of the estimate the approach was planned on.
    planned_velocity: Vector3<f64>,
    /// The prediction over seconds (`[tasks] belt_direction`, `cross_belt_s`).
    belt: BeltModel,
    /// How quickly the planned approach and descent go ([`Gait::ladder`]).
    gait: Gait,
    /// When the planned occlusion ends (s).
    blind_until: f64,
    /// The meeting point planned (m) and its time (s), for reports.
    pub planned_meeting: Option<(Vector3<f64>, f64)>,
}

impl ConveyorGrasp {
    /// The plan for an object of `class`, placed at `place` (the object's centre when it
    /// stands there).
    ///
    /// The hand starts closing when it reaches the meeting point, fully open until then,
    /// and follows the object while it closes. (Paper B closes a closing time earlier, so
    /// that the fingers meet the object on arrival; with contact physics the narrowing
    /// fingers then land on the bowl's rim, or on the orange, whenever the estimate is off
    /// by more than the few mm between the closing pads and the wall: open pads straddle
    /// the wall within ±3 cm.)
    pub fn new(tasks: &TasksConfig, class: ObjectClass, place: Vector3<f64>) -> Self {
        ConveyorGrasp {
            tasks: tasks.clone(),
            class,
            place,
            steps: StepLog::new(Step::GoWait),
            runner: MoveRunner::default(),
            pose: None,
            home: None,
            arm: None,
            detections: 0,
            last_t: f64::NEG_INFINITY,
            meet_t: 0.0,
            descend_from: Vector3::zeros(),
            offset: Vector3::zeros(),
            hold: Vector3::zeros(),
            rim: None,
            close_sent: false,
            open_sent: false,
            wait_started: false,
            plan_failing_since: None,
            candidate: None,
            history: std::collections::VecDeque::with_capacity(HISTORY_LEN),
            held: None,
            planned_velocity: Vector3::zeros(),
            belt: BeltModel::of(tasks),
            gait: Gait::nominal(tasks),
            blind_until: f64::NEG_INFINITY,
            planned_meeting: None,
        }
    }

    /// The steps done so far with their timing.
    pub fn log(&self) -> &[StepRecord] {
        self.steps.records()
    }

    fn abort(&mut self, now: f64, why: String, actions: &mut Vec<PlannerAction>) -> TaskStatus {
        tracing::debug!(reason = %why, "conveyor task aborted");
        // Retreat: rise from where the arm is, away from the belt.
        if let Some(arm) = self.arm {
            actions.push(retreat_upward(
                arm,
                self.tasks.hover_m,
                self.tasks.reach_max[2],
            ));
        }
        self.steps.set_abort_reason(&why);
        self.steps.enter(Step::Aborted, now);
        TaskStatus::Aborted(why)
    }

    fn segment(&self, to: Vector3<f64>) -> Segment {
        self.segment_at(to, self.tasks.segment_speed)
    }

    fn segment_at(&self, to: Vector3<f64>, speed: f64) -> Segment {
        let (p0, q0) = self.pose.unwrap_or((to, UnitQuaternion::identity()));
        self.tasks.segment((p0, q0), (to, q0), speed)
    }

    /// Starts the move along `seg`; the plan's pose is its end.
    fn start_segment(&mut self, seg: Segment, now: f64) {
        self.pose = Some(seg.end());
        self.runner.start(Move::Segment(seg), now);
    }

    fn inside_reach(&self, p: &Vector3<f64>) -> bool {
        (0..3).all(|i| p[i] >= self.tasks.reach_min[i] && p[i] <= self.tasks.reach_max[i])
    }

    /// `go to the waiting pose`: the move there, turned to close along `conveyor_closing_axis`.
    fn go_wait(
        &mut self,
        input: &PlannerInput,
        now: f64,
        actions: &mut Vec<PlannerAction>,
    ) -> Option<TaskStatus> {
        if self.home.is_none() {
            return Some(TaskStatus::Waiting);
        }
        if !self.wait_started {
            // Turned on the way so that the fingers close along
            // `conveyor_closing_axis`.
            let (p0, q0) = self.pose.unwrap_or_else(|| input.loop_stats.pose());
            let [ax, ay] = self.tasks.conveyor_closing_axis;
            let q = top_grasp_orientation(&q0, &Vector3::new(ax, ay, 0.0));
            let wait = Vector3::from(self.tasks.conveyor_wait);
            let seg = self
                .tasks
                .segment((p0, q0), (wait, q), self.tasks.segment_speed);
            self.start_segment(seg, now);
            self.wait_started = true;
        }
        if self.runner.stream(now, 0.0, actions) {
            self.steps.enter(Step::WaitTrack, now);
        }
        None
    }

    /// `wait for the object`: plans the meeting point on each fresh estimate and starts the
    /// approach once a plan is confirmed and confident (or urgent).
    fn wait_track(
        &mut self,
        fresh: Option<ObjectTrack>,
        now: f64,
        actions: &mut Vec<PlannerAction>,
    ) -> Option<TaskStatus> {
        self.runner.stream(now, 0.0, actions);
        let Some(t) = fresh else {
            return Some(TaskStatus::Waiting);
        };
        if self.detections < self.tasks.min_detections || self.home.is_none() {
            return Some(TaskStatus::Waiting);
        }
        tracing::debug!(now, track_t = t.t, position = ?t.position, velocity = ?t.velocity, "planning the meeting point");
        // The speed along the belt planned with: the slope of the recent estimates
        // once they span `MIN_URGENT_AGE_S` ([`history_velocity`]), the filter's before
        // and across the belt (a push across it is the filter's to see, and dies out).
        let fitted = history_velocity(
            &t,
            self.history.iter().copied(),
            self.tasks.confirm_window_s.max(MIN_URGENT_AGE_S),
            MIN_URGENT_AGE_S,
        );
        let t = match (self.belt.along, fitted) {
            (Some(u), Some(v)) => ObjectTrack {
                velocity: t.velocity + u * (v - t.velocity).dot(&u),
                acceleration: Vector3::zeros(),
                ..t
            },
            _ => t,
        };
        // A plan that fails on one estimate (a young or disturbed track can show
        // an implausible velocity) is retried on the next ones; the task gives up
        // only when planning keeps failing for `PLAN_RETRY_S` and the object is no
        // longer inside the reachable box (a non-finite position is not inside it):
        // while it is, a young track's velocity may still settle.
        let plan = self.plan_meeting(&t, now);
        let (t_m, at, hover, gait) = match plan {
            Ok(p) => p,
            Err(why) => {
                self.candidate = None;
                let since = *self.plan_failing_since.get_or_insert(now);
                if now - since >= PLAN_RETRY_S && !self.inside_reach(&self.belt.predict(&t, now)) {
                    return Some(self.abort(now, why, actions));
                }
                return Some(TaskStatus::Waiting);
            }
        };
        self.plan_failing_since = None;
        let confirmed = self.candidate.is_some_and(|c| {
            c.t < t.t && (c.predict(t.t) - t.position).norm() <= TRACK_AGREEMENT_M
        });
        let confident = explains_history(
            &t,
            self.history.iter().copied(),
            self.tasks.confirm_window_s,
            self.tasks.confirm_tolerance_m,
        );
        // Waiting for confidence must not lose the meeting: if a plan made one
        // window later would leave the reachable box, go on the agreement alone;
        // but not on a young track, whose velocity is not yet
        // known ([`MIN_URGENT_AGE_S`]).
        let covered = self
            .history
            .front()
            .is_some_and(|(t0, _)| *t0 <= t.t - MIN_URGENT_AGE_S);
        // (At the nominal gait: a plan that would have to go quicker after the wait
        // goes now, gently, on the agreement.)
        let urgent = || {
            covered
                && self
                    .meeting(
                        &t,
                        now + self.tasks.confirm_window_s,
                        Gait::nominal(&self.tasks),
                    )
                    .is_none_or(|(_, at, hover)| {
                        !(self.inside_reach(&at) && self.inside_reach(&hover))
                    })
        };
        if confirmed && !confident && !urgent() {
            self.candidate = Some(t);
            return Some(TaskStatus::Waiting);
        }
        if !confirmed {
            // The first planned estimate of each frame is the one the next must match.
            if self.candidate.is_none_or(|c| c.t < t.t) {
                self.candidate = Some(t);
            }
            return Some(TaskStatus::Waiting);
        }
        tracing::debug!(
            now,
            confident,
            t_m,
            ?at,
            ?hover,
            ?gait,
            "the approach starts"
        );
        self.meet_t = t_m;
        self.gait = gait;
        let q = self.pose.map_or(UnitQuaternion::identity(), |x| x.1);
        self.rim = Some(grasp_offset(self.class, &q, &at));
        self.blind_until = t_m + BLIND_MARGIN_S;
        self.held = Some(t);
        self.planned_velocity = t.velocity;
        self.planned_meeting = Some((at, t_m));
        let seg = self.segment_at(hover, gait.approach_speed);
        self.start_segment(seg, now);
        self.steps.enter(Step::Approach, now);
        None
    }

    /// `descend`: follows the held track down through the planned occlusion, closes at the
    /// meeting time and lifts once the hand holds the object.
    fn descend(
        &mut self,
        input: &PlannerInput,
        track: Option<&ObjectTrack>,
        now: f64,
        actions: &mut Vec<PlannerAction>,
    ) -> Option<TaskStatus> {
        // From the hover point down the hand covers the object in the top camera's
        // view (issue 12: the arm occludes), so fresh estimates stop; the descent
        // follows the held track through the planned occlusion.
        let t = match self.follow_track(track, now) {
            Ok(t) => t,
            Err(why) => match self.held {
                // Closing on it or holding it: the hand decides now.
                Some(h) if input.gripper.holding || self.close_sent => h,
                _ => return Some(self.abort(now, format!("{why} (descent)"), actions)),
            },
        };
        let close_at = self.meet_t;
        if !self.close_sent && now >= close_at {
            actions.push(PlannerAction::CloseGripper);
            self.close_sent = true;
        }
        let point = self.descent_point(&t, now);
        self.pose = Some((point.target.position, point.target.orientation));
        actions.push(PlannerAction::Control(ControlCommand::Follow(point)));
        if self.close_sent && input.gripper.moving && now - close_at > self.tasks.hand_timeout_s {
            return Some(self.abort(
                now,
                closing_stuck(self.class, self.tasks.hand_timeout_s, &input.gripper),
                actions,
            ));
        }
        // Closed: stopped on the object (holding) or fully closed.
        if self.close_sent
            && now > close_at + 0.05
            && !input.gripper.moving
            && (input.gripper.holding || input.gripper.opening <= 0.0)
        {
            if !input.gripper.holding {
                return Some(self.abort(
                    now,
                    format!("the hand closed without the {}", self.class.name()),
                    actions,
                ));
            }
            let centre = self.belt.predict(&t, now);
            self.hold = self
                .rim
                .unwrap_or_else(|| grasp_offset(self.class, &point.target.orientation, &centre));
            let seg =
                self.segment(point.target.position + Vector3::new(0.0, 0.0, self.tasks.lift_m));
            self.start_segment(seg, now);
            self.steps.enter(Step::Lift, now);
        }
        None
    }

    /// `release`: opens the hand at the place and returns to the start pose once it is open.
    fn release(
        &mut self,
        input: &PlannerInput,
        now: f64,
        actions: &mut Vec<PlannerAction>,
    ) -> Option<TaskStatus> {
        if !self.open_sent {
            actions.push(PlannerAction::OpenGripper);
            self.open_sent = true;
        }
        self.runner.stream(now, 0.0, actions);
        if now - self.steps.since > self.tasks.hand_timeout_s {
            return Some(self.abort(
                now,
                opening_stuck(self.tasks.hand_timeout_s, &input.gripper),
                actions,
            ));
        }
        if now - self.steps.since > 0.05 && !input.gripper.moving && input.gripper.opening >= 1.0 {
            if let Some(home) = self.home {
                // Back to the start pose, its orientation too (the carry turned
                // the hand to level the bowl).
                let from = self.pose.unwrap_or(home);
                let seg = self.tasks.segment(from, home, self.tasks.segment_speed);
                self.start_segment(seg, now);
            }
            self.steps.enter(Step::Return, now);
        }
        None
    }

    /// The meeting time, point, hover point and gait for the estimate `t`, or why there is
    /// none (an implausible speed, no meeting within 6 s, a non-finite estimate, a point
    /// outside `tasks.reach_min/max`).
    ///
    /// The gentlest gait of [`Gait::ladder`] whose meeting and hover point lie in reach and
    /// whose object is still in reach when the hand has closed ([`BLIND_MARGIN_S`] after
    /// the meeting: the hand follows it while closing). Failing that, of the gaits whose
    /// meeting and hover point lie in reach the one that meets earliest (the close runs
    /// out of the box the least; the hand often holds the object sooner than the margin);
    /// the nominal gait's reason when none does.
    fn plan_meeting(
        &self,
        t: &ObjectTrack,
        now: f64,
    ) -> Result<(f64, Vector3<f64>, Vector3<f64>, Gait), String> {
        let mut earliest: Option<(f64, Vector3<f64>, Vector3<f64>, Gait)> = None;
        let mut nominal_failure = None;
        for gait in Gait::ladder(&self.tasks) {
            match self.plan_meeting_at(t, now, gait) {
                Ok((t_m, at, hover)) => {
                    if self.closes_in_reach(t, t_m) {
                        return Ok((t_m, at, hover, gait));
                    }
                    if earliest.is_none_or(|e| t_m < e.0) {
                        earliest = Some((t_m, at, hover, gait));
                    }
                }
                Err(why) => {
                    nominal_failure.get_or_insert(why);
                }
            }
        }
        match (earliest, nominal_failure) {
            (Some(plan), _) => Ok(plan),
            (None, Some(why)) => Err(why),
            (None, None) => Err("no gait to plan with".to_string()),
        }
    }

    /// Whether the object of `t` is still in reach when the hand, closing from the
    /// meeting at `t_m` on, has closed ([`BLIND_MARGIN_S`] later).
    fn closes_in_reach(&self, t: &ObjectTrack, t_m: f64) -> bool {
        self.inside_reach(&self.belt.predict(t, t_m + BLIND_MARGIN_S))
    }

    /// [`plan_meeting`](ConveyorGrasp::plan_meeting) at one gait.
    fn plan_meeting_at(
        &self,
        t: &ObjectTrack,
        now: f64,
        gait: Gait,
    ) -> Result<(f64, Vector3<f64>, Vector3<f64>), String> {
        if t.velocity.norm() > MAX_OBJECT_SPEED {
            Err(format!(
                "the object's estimated speed {:.2} m/s is implausible for a belt",
                t.velocity.norm()
            ))
        } else {
            match self.meeting(t, now, gait) {
                None => Err(
                    "no meeting point within 6 s: the object is faster than the arm".to_string(),
                ),
                Some((_, at, hover)) if !at.iter().chain(hover.iter()).all(|v| v.is_finite()) => {
                    Err("the object's estimate is not finite".to_string())
                }
                Some((t_m, at, hover)) => {
                    if self.inside_reach(&at) && self.inside_reach(&hover) {
                        Ok((t_m, at, hover))
                    } else {
                        Err(format!(
                            "meeting point ({:.3}, {:.3}, {:.3}) m at t = {t_m:.2} s is outside the reachable workspace",
                            at.x, at.y, at.z
                        ))
                    }
                }
            }
        }
    }

    /// Solves for the meeting time and point from the arm's pose: the earliest `t` with
    /// `now + T(d(t)) + T_descend ≤ t`, searched in 10 ms steps over the next 6 s (a
    /// plain fixed-point iteration diverges when the object is fast). The prediction
    /// here is constant-velocity: over seconds, the tracker's acceleration estimate
    /// would dominate and mislead.
    fn meeting(
        &self,
        track: &ObjectTrack,
        now: f64,
        gait: Gait,
    ) -> Option<(f64, Vector3<f64>, Vector3<f64>)> {
        let (p, _) = self.pose?;
        (1..=600).map(|k| now + 0.01 * k as f64).find_map(|t| {
            let hover = self.hover_point(track, t, gait.descend_s);
            let d = (hover - p).norm();
            let t_move = self
                .tasks
                .min_segment_s
                .max(1.875 * d / gait.approach_speed);
            (now + t_move + gait.descend_s <= t).then(|| (t, self.belt.predict(track, t), hover))
        })
    }

    /// The hover point of a meeting at `t_m`: `hover_m` above the grasp point of the
    /// object half a descent earlier, so that the descent (see [`descent_target`]) starts
    /// at rest and ends moving with the object without swinging back over it.
    ///
    /// [`descent_target`]: ConveyorGrasp::descent_target
    fn hover_point(&self, track: &ObjectTrack, t_m: f64, descend_s: f64) -> Vector3<f64> {
        self.grasp_target(track, t_m - 0.5 * descend_s) + Vector3::new(0.0, 0.0, self.tasks.hover_m)
    }

    /// Where the TCP grasps the object of `track` at time `t` (the bowl by its rim).
    fn grasp_target(&self, track: &ObjectTrack, t: f64) -> Vector3<f64> {
        let centre = self.belt.predict(track, t);
        let q = self.pose.map_or(UnitQuaternion::identity(), |x| x.1);
        centre
            + self
                .rim
                .unwrap_or_else(|| grasp_offset(self.class, &q, &centre))
    }

    /// The track to follow in the approach and the descent ([`occluded_track_with`]); updates
    /// the held one.
    fn follow_track(
        &mut self,
        live: Option<&ObjectTrack>,
        now: f64,
    ) -> Result<ObjectTrack, String> {
        let held = self
            .held
            .or(live.copied())
            .ok_or_else(|| "the object's track was lost: none held".to_string())?;
        let t = occluded_track_with(
            &held,
            &self.planned_velocity,
            live,
            now,
            self.blind_until,
            self.tasks.stale_s,
            &self.belt,
        )?;
        self.held = Some(t);
        Ok(t)
    }

    /// The descent's target at time `t` from the live track.
    ///
    /// `p(t) = g(t) + (δ_z + h)(1 − s(τ)) ẑ + δ_xy (1 − τ)²`: the height comes down along
    /// the minimum-jerk profile `s`, the horizontal offset `δ_xy` from the object's grasp
    /// point `g(t)` (about `v T_descend / 2` behind the hover point, see
    /// [`hover_point`](ConveyorGrasp::hover_point)) closes along `(1 − τ)²`: the hand's
    /// horizontal speed rises evenly from rest to the object's, it never moves back over
    /// the object, and it is above the grasp point well before it is low (a fade like the
    /// height's swept the open fingers through the rim of a fast bowl).
    fn descent_target(&self, track: &ObjectTrack, t: f64) -> Vector3<f64> {
        let tau = ((t - self.steps.since) / self.gait.descend_s).clamp(0.0, 1.0);
        let fade = 1.0 - min_jerk(tau);
        let close = (1.0 - tau) * (1.0 - tau);
        self.grasp_target(track, t)
            + Vector3::new(
                self.offset.x * close,
                self.offset.y * close,
                (self.tasks.hover_m + self.offset.z) * fade,
            )
    }

    fn descent_point(&self, track: &ObjectTrack, now: f64) -> TrajectoryPoint {
        let h = 0.002;
        let (p0, p, p1) = (
            self.descent_target(track, now - h),
            self.descent_target(track, now),
            self.descent_target(track, now + h),
        );
        let q = self.pose.map_or(UnitQuaternion::identity(), |x| x.1);
        TrajectoryPoint {
            target: CartesianTarget {
                position: p,
                orientation: q,
                gains: None,
            },
            linear_velocity: (p1 - p0) / (2.0 * h),
            angular_velocity: Vector3::zeros(),
            linear_acceleration: (p1 - 2.0 * p + p0) / (h * h),
            angular_acceleration: Vector3::zeros(),
            time_s: now,
        }
    }
}

impl TaskPlanner for ConveyorGrasp {
    fn current_motion(&self) -> Option<CurrentMotion<'_>> {
        self.runner.current()
    }

    fn meeting_point(&self) -> Option<Vector3<f64>> {
        if !matches!(self.steps.step, Step::Approach | Step::Descend) {
            return None;
        }
        self.planned_meeting.map(|(p, _)| p)
    }

    fn planned_occlusion_until(&self) -> Option<f64> {
        match self.steps.step {
            Step::Approach => Some(self.blind_until),
            // Closing on the object: the hand decides the grasp, however long it takes.
            Step::Descend if self.close_sent => Some(f64::INFINITY),
            Step::Descend => Some(self.blind_until),
            _ => None,
        }
    }

    fn step(&mut self, input: &PlannerInput, actions: &mut Vec<PlannerAction>) -> TaskStatus {
        let now = input.now_s;
        if input.loop_stats.ticks > 0 {
            self.arm = Some(input.loop_stats.pose());
        }
        if self.home.is_none() && input.loop_stats.ticks > 0 {
            let pose = input.loop_stats.pose();
            self.home = Some(pose);
            self.pose = Some(pose);
        }
        let track = input.object.filter(|t| t.class == self.class);
        if let Some(t) = &track
            && t.t > self.last_t
        {
            self.last_t = t.t;
            self.detections += 1;
            if self.history.len() == HISTORY_LEN {
                self.history.pop_front();
            }
            self.history.push_back((t.t, t.position));
        }
        let fresh = track.filter(|t| t.age(now) <= self.tasks.stale_s);
        match self.steps.step {
            Step::Done => return TaskStatus::Done,
            Step::Aborted => return TaskStatus::Aborted(self.steps.abort_reason().to_string()),
            Step::GoWait => {
                if let Some(status) = self.go_wait(input, now, actions) {
                    return status;
                }
            }
            Step::WaitTrack => {
                if let Some(status) = self.wait_track(fresh, now, actions) {
                    return status;
                }
            }
            Step::Approach => {
                let t = match self.follow_track(track.as_ref(), now) {
                    Ok(t) => t,
                    Err(why) => return self.abort(now, format!("{why} (approach)"), actions),
                };
                let close_at = self.meet_t;
                if !self.close_sent && now >= close_at {
                    actions.push(PlannerAction::CloseGripper);
                    self.close_sent = true;
                }
                if self.runner.stream(now, 0.0, actions) {
                    self.steps.enter(Step::Descend, now);
                    self.descend_from = self.pose.map_or(Vector3::zeros(), |p| p.0);
                    let live_hover =
                        self.grasp_target(&t, now) + Vector3::new(0.0, 0.0, self.tasks.hover_m);
                    self.offset = self.descend_from - live_hover;
                }
            }
            Step::Descend => {
                if let Some(status) = self.descend(input, track.as_ref(), now, actions) {
                    return status;
                }
            }
            Step::Lift => {
                if self.runner.stream(now, 0.0, actions) {
                    // Above the place location, then down onto it; on the way the hand
                    // turns so that a bowl hanging from its rim is level (the grip point
                    // stays at the TCP, so the level bowl's centre is `hold` below it).
                    let above = self.place + self.hold + Vector3::new(0.0, 0.0, self.tasks.hover_m);
                    let (p0, q0) = self.pose.unwrap_or((above, UnitQuaternion::identity()));
                    let q = levelling_orientation(
                        &q0,
                        &self.hold,
                        self.tasks.rim_grasp_tilt_deg.to_radians(),
                    );
                    let seg = self
                        .tasks
                        .segment((p0, q0), (above, q), self.tasks.segment_speed);
                    self.start_segment(seg, now);
                    self.steps.enter(Step::Carry, now);
                }
            }
            Step::Carry => {
                if self.runner.stream(now, 0.0, actions) {
                    let from = self
                        .pose
                        .unwrap_or((self.place, UnitQuaternion::identity()));
                    let lower = Move::set_down(from, (self.place + self.hold, from.1), &self.tasks);
                    self.pose = Some(lower.end());
                    self.runner.start(lower, now);
                    self.steps.enter(Step::Lower, now);
                }
            }
            Step::Lower => {
                let tcp_z = input.loop_stats.position[2];
                if self
                    .runner
                    .stream_set_down(now, self.tasks.settle_s, tcp_z, actions)
                {
                    self.steps.enter(Step::Release, now);
                }
            }
            Step::Release => {
                if let Some(status) = self.release(input, now, actions) {
                    return status;
                }
            }
            Step::Return => {
                if self.runner.stream(now, 0.0, actions) {
                    self.steps.enter(Step::Done, now);
                }
            }
        }
        match self.steps.step {
            Step::Done => TaskStatus::Done,
            Step::Aborted => TaskStatus::Aborted(self.steps.abort_reason().to_string()),
            s => TaskStatus::Running(s.name()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::LoopStats;
    use crate::gripper::GripperState;

    const FRAME_S: f64 = 1.0 / 30.0;

    /// The belt model without a known direction: constant velocity.
    const PLAIN: BeltModel = BeltModel {
        along: None,
        cross_s: 0.0,
    };

    /// A bowl on the belt at x = 0.5 m moving +y at 6 cm/s, seen at frame `k`.
    fn belt_track(k: u32) -> ObjectTrack {
        let t = 1.0 + k as f64 * FRAME_S;
        ObjectTrack {
            class: ObjectClass::Bowl,
            t,
            position: Vector3::new(0.5, -0.25 + 0.06 * (t - 1.0), 0.05),
            velocity: Vector3::new(0.0, 0.06, 0.0),
            acceleration: Vector3::zeros(),
        }
    }

    fn input(now: f64, wait: [f64; 3], object: Option<ObjectTrack>) -> PlannerInput {
        PlannerInput {
            now_s: now,
            loop_stats: LoopStats {
                ticks: 1,
                position: wait,
                orientation: [1.0, 0.0, 0.0, 0.0],
                ..LoopStats::default()
            },
            gripper: GripperState {
                opening: 1.0,
                moving: false,
                holding: false,
            },
            object,
        }
    }

    /// Runs the plan to the waiting pose (until the first track's time), then feeds
    /// `tracks` one per frame (stepping ten times per frame, as the planner thread does);
    /// returns the frame index at which the approach started, if it did.
    fn frame_of_approach(plan: &mut ConveyorGrasp, tracks: &[ObjectTrack]) -> Option<usize> {
        let wait = plan.tasks.conveyor_wait;
        let mut actions = Vec::new();
        let mut now = 0.0;
        let first = tracks.first().map_or(1.0, |t| t.t);
        while now < first {
            actions.clear();
            plan.step(&input(now, wait, None), &mut actions);
            now += 0.01;
        }
        assert_eq!(plan.steps.step, Step::WaitTrack, "reached the waiting pose");
        for (i, track) in tracks.iter().enumerate() {
            for sub in 0..10 {
                let now = track.t + 0.005 + sub as f64 * FRAME_S / 10.0;
                actions.clear();
                match plan.step(&input(now, wait, Some(*track)), &mut actions) {
                    TaskStatus::Running(name) if name == Step::Approach.name() => return Some(i),
                    TaskStatus::Waiting => {}
                    other => panic!("unexpected status {other:?} at frame {i}"),
                }
            }
        }
        None
    }

    /// The tasks with a 0.5 s confidence window (the frame counts below are of it).
    fn half_second_window() -> TasksConfig {
        TasksConfig {
            confirm_window_s: 0.5,
            ..TasksConfig::default()
        }
    }

    /// The tasks with the confidence test off: only the two-estimate agreement.
    fn agreement_only() -> TasksConfig {
        TasksConfig {
            confirm_window_s: 0.0,
            ..TasksConfig::default()
        }
    }

    #[test]
    fn the_gait_ladder_runs_evenly_from_the_nominal_to_the_quickest() {
        let nominal_only = TasksConfig {
            approach_speed_max: 0.5,
            descend_min_s: 1.1,
            ..TasksConfig::default()
        };
        let only = Gait::ladder(&nominal_only).collect::<Vec<_>>();
        assert_eq!(only, vec![Gait::nominal(&nominal_only)]);
        let tasks = TasksConfig {
            approach_speed: 0.5,
            approach_speed_max: 0.8,
            descend_s: 1.1,
            descend_min_s: 0.5,
            ..TasksConfig::default()
        };
        let ladder = Gait::ladder(&tasks).collect::<Vec<_>>();
        assert_eq!(ladder.len(), GAIT_STEPS);
        assert_eq!(ladder[0], Gait::nominal(&tasks));
        for (k, g) in ladder.iter().enumerate() {
            assert!(
                (g.approach_speed - (0.5 + 0.1 * k as f64)).abs() < 1e-12,
                "{g:?}"
            );
            assert!(
                (g.descend_s - (1.1 - 0.2 * k as f64)).abs() < 1e-12,
                "{g:?}"
            );
        }
    }

    /// The plan at its waiting pose (`[tasks] conveyor_wait`), at rest.
    fn waiting(tasks: &TasksConfig) -> ConveyorGrasp {
        let mut plan = ConveyorGrasp::new(tasks, ObjectClass::Bowl, Vector3::new(0.4, -0.3, 0.05));
        plan.pose = Some((
            Vector3::from(tasks.conveyor_wait),
            UnitQuaternion::identity(),
        ));
        plan
    }

    #[test]
    fn a_belt_too_fast_for_the_nominal_gait_is_met_at_a_quicker_one() {
        // 20 cm/s, already 10 cm past the waiting pose (y = 0.05) when it is planned:
        // the nominal approach (0.5 m/s peak, 0.27 m/s on average) cannot catch it up
        // within reach.
        let now = 1.3;
        let fast = ObjectTrack {
            class: ObjectClass::Bowl,
            t: now,
            position: Vector3::new(0.45, 0.15, 0.09),
            velocity: Vector3::new(0.0, 0.2, 0.0),
            acceleration: Vector3::zeros(),
        };
        let nominal = waiting(&TasksConfig {
            approach_speed_max: TasksConfig::default().approach_speed,
            descend_min_s: TasksConfig::default().descend_s,
            ..TasksConfig::default()
        });
        assert!(nominal.plan_meeting(&fast, now).is_err());
        let tasks = TasksConfig {
            approach_speed_max: 0.8,
            descend_min_s: 0.6,
            ..TasksConfig::default()
        };
        let quick = waiting(&tasks);
        let (t_m, at, hover, gait) = quick.plan_meeting(&fast, now).expect("a quicker gait");
        assert_ne!(gait, Gait::nominal(&tasks));
        assert!(Gait::ladder(&tasks).any(|g| g == gait));
        assert!(quick.inside_reach(&at) && quick.inside_reach(&hover));
        // The meeting is where the object is then, and the arm has the time to get there:
        // its approach (minimum jerk at the gait's peak speed) and descent.
        assert!((at - belt_predict(&fast, t_m)).norm() < 1e-9);
        let (p, _) = quick.pose.unwrap();
        let approach = tasks
            .min_segment_s
            .max(1.875 * (hover - p).norm() / gait.approach_speed);
        assert!(now + approach + gait.descend_s <= t_m + 1e-9);
        // Gentler gaits of the ladder than the one chosen find no meeting that lies in
        // reach and lets the hand close there.
        for g in Gait::ladder(&tasks).take_while(|g| *g != gait) {
            let closes_in_reach = quick
                .plan_meeting_at(&fast, now, g)
                .is_ok_and(|(t_m, _, _)| quick.closes_in_reach(&fast, t_m));
            assert!(!closes_in_reach, "{g:?} would have done");
        }
        // A slow bowl still coming is met at the nominal gait.
        let slow = ObjectTrack {
            position: Vector3::new(0.45, -0.1, 0.09),
            velocity: Vector3::new(0.0, 0.06, 0.0),
            ..fast
        };
        let (_, _, _, gait) = quick.plan_meeting(&slow, now).expect("a plan");
        assert_eq!(gait, Gait::nominal(&tasks));
    }

    #[test]
    fn the_approach_waits_for_a_second_estimate_that_confirms_the_plan() {
        let tasks = agreement_only();
        let mut plan = ConveyorGrasp::new(&tasks, ObjectClass::Bowl, Vector3::zeros());
        let tracks: Vec<_> = (0..20).map(belt_track).collect();
        let first_plan = tasks.min_detections as usize - 1;
        assert_eq!(frame_of_approach(&mut plan, &tracks), Some(first_plan + 1));
        let (at, _) = plan.planned_meeting.expect("planned");
        assert!(
            (at.x - 0.5).abs() < 1e-9 && (at.z - 0.05).abs() < 1e-9,
            "{at}"
        );
    }

    #[test]
    fn one_outlier_estimate_does_not_send_the_arm_to_its_point() {
        let tasks = agreement_only();
        let mut plan = ConveyorGrasp::new(&tasks, ObjectClass::Bowl, Vector3::zeros());
        let first_plan = tasks.min_detections as usize - 1;
        let mut tracks: Vec<_> = (0..20).map(belt_track).collect();
        // The estimate the first plan is made on jumped 8 cm across the belt.
        tracks[first_plan].position.x += 0.08;
        // It is neither confirmed nor does it confirm the next one: two more frames.
        assert_eq!(frame_of_approach(&mut plan, &tracks), Some(first_plan + 2));
        let (at, _) = plan.planned_meeting.expect("planned");
        assert!((at.x - 0.5).abs() < 1e-9, "planned on the outlier: {at}");
    }

    #[test]
    fn estimates_that_never_agree_never_start_the_approach() {
        let tasks = agreement_only();
        let mut plan = ConveyorGrasp::new(&tasks, ObjectClass::Bowl, Vector3::zeros());
        let tracks: Vec<_> = (0..20)
            .map(|k| {
                let mut t = belt_track(k);
                t.position.x += if k % 2 == 0 { 0.04 } else { -0.04 };
                t
            })
            .collect();
        assert_eq!(frame_of_approach(&mut plan, &tracks), None);
        assert!(plan.planned_meeting.is_none());
    }

    #[test]
    fn the_approach_waits_until_the_track_explains_its_recent_estimates() {
        let tasks = half_second_window();
        let mut plan = ConveyorGrasp::new(&tasks, ObjectClass::Bowl, Vector3::zeros());
        let tracks: Vec<_> = (0..40).map(belt_track).collect();
        // Frames of the confidence window (0.5 s at 30 fps = 15) must lie behind the track.
        let frame = frame_of_approach(&mut plan, &tracks).expect("approach");
        assert!((15..=16).contains(&frame), "approach at frame {frame}");
    }

    #[test]
    fn a_track_being_pushed_waits_for_the_push_to_pass() {
        let tasks = half_second_window();
        let mut plan = ConveyorGrasp::new(&tasks, ObjectClass::Bowl, Vector3::zeros());
        // From frame 5 to 30 the belt pushes the bowl 3 cm across (a smooth step); the
        // track reports the belt's velocity (the lagging filter has not seen the push).
        let push = |k: u32| 0.03 * min_jerk((k as f64 - 5.0) / 25.0);
        let tracks: Vec<_> = (0..80)
            .map(|k| {
                let mut t = belt_track(k);
                t.position.x += push(k);
                t
            })
            .collect();
        let frame = frame_of_approach(&mut plan, &tracks).expect("approach");
        assert!(frame >= 30, "started during the push, at frame {frame}");
        let (at, _) = plan.planned_meeting.expect("planned");
        assert!(
            (at.x - 0.53).abs() < 1e-6,
            "planned off the pushed track: {at}"
        );
    }

    #[test]
    fn a_fast_object_near_the_end_of_reach_goes_on_agreement_alone() {
        let tasks = half_second_window();
        let mut plan = ConveyorGrasp::new(&tasks, ObjectClass::Bowl, Vector3::zeros());
        // 14 cm/s, the estimates jittering 5 mm across the belt (never confident): once
        // the track is as old as the confidence window, a plan made one window later
        // would be out of reach.
        let tracks: Vec<_> = (0..40)
            .map(|k| {
                let mut t = belt_track(k);
                t.position.y = 0.0727 + 0.14 * (t.t - 1.0);
                t.position.x += if k % 2 == 0 { 0.005 } else { -0.005 };
                t.velocity.y = 0.14;
                t
            })
            .collect();
        let frame = frame_of_approach(&mut plan, &tracks).expect("approach");
        assert!((15..=16).contains(&frame), "approach at frame {frame}");
        let (at, _) = plan.planned_meeting.expect("planned");
        assert!(at.y <= tasks.reach_max[1], "{at}");
    }

    #[test]
    fn a_young_track_with_a_wild_velocity_waits_for_the_confidence_window() {
        let tasks = half_second_window();
        let mut plan = ConveyorGrasp::new(&tasks, ObjectClass::Bowl, Vector3::zeros());
        // The bowl moves at 10 cm/s; the young filter reports 30 cm/s for its first 12
        // frames (trial 11 of `graspd sim --scenario conveyor --speeds 0.10 --seed 1`: a
        // 0.27 s old track at 19 cm/s), so any plan a window later looks out of reach.
        let tracks: Vec<_> = (0..40)
            .map(|k| {
                let mut t = belt_track(k);
                t.position.y = 0.1 * (t.t - 1.0);
                t.velocity.y = if k < 12 { 0.3 } else { 0.1 };
                t
            })
            .collect();
        let frame = frame_of_approach(&mut plan, &tracks).expect("approach");
        assert!(frame >= 15, "went on the young track at frame {frame}");
        let (at, t_m) = plan.planned_meeting.expect("planned");
        let truth = 0.1 * (t_m - 1.0);
        assert!((at.y - truth).abs() < 1e-6, "{at} against y = {truth}");
    }

    #[test]
    fn the_belt_model_keeps_the_velocity_along_the_belt_and_lets_the_one_across_die_out() {
        let belt = BeltModel::of(&TasksConfig::default());
        let mut track = belt_track(0);
        track.velocity = Vector3::new(0.05, 0.1, 0.01);
        let p = belt.predict(&track, track.t + 2.0);
        assert!((p.y - (track.position.y + 0.2)).abs() < 1e-12, "{p}");
        // Across: at most v⊥ · cross_belt_s.
        let across = 0.05 * 0.3 * (1.0 - (-2.0f64 / 0.3).exp());
        assert!((p.x - (track.position.x + across)).abs() < 1e-12, "{p}");
        assert_eq!(p.z, track.position.z);
        // Back in time, and without a known direction: constant velocity.
        let back = belt.predict(&track, track.t - 0.5);
        assert_eq!(back, belt_predict(&track, track.t - 0.5));
        let off = BeltModel::of(&TasksConfig {
            belt_direction: [0.0, 0.0],
            ..TasksConfig::default()
        });
        assert_eq!(
            off.predict(&track, track.t + 2.0),
            belt_predict(&track, track.t + 2.0)
        );
        // Either sense of the direction is the same belt.
        let reversed = BeltModel::of(&TasksConfig {
            belt_direction: [0.0, -2.0],
            ..TasksConfig::default()
        });
        assert!((reversed.predict(&track, track.t + 2.0) - p).norm() < 1e-12);
    }

    #[test]
    fn small_velocity_steps_during_the_occlusion_do_not_walk_away_from_the_plan() {
        let planned = belt_track(0); // 6 cm/s along +y
        let mut held = planned;
        // Cut boxes: each estimate's velocity 1.5 cm/s beyond the previous one.
        for k in 1..=4u32 {
            let mut live = belt_track(k);
            live.position = belt_predict(&held, live.t);
            live.velocity.y = held.velocity.y + 0.015;
            held = occluded_track_with(
                &held,
                &planned.velocity,
                Some(&live),
                live.t,
                3.0,
                0.4,
                &PLAIN,
            )
            .expect("gated in");
        }
        assert!(
            (held.velocity.y - planned.velocity.y).abs() <= VELOCITY_AGREEMENT_MPS,
            "walked to {}",
            held.velocity.y
        );
    }

    #[test]
    fn the_history_velocity_is_the_slope_of_the_recent_estimates() {
        // Estimates moving at 0.136 m/s along y with ±3 mm alternating noise; the
        // filter's track claims 0.17 m/s.
        let history: Vec<_> = (0..40)
            .map(|k| {
                let t = 1.0 + k as f64 / 30.0;
                let noise = if k % 2 == 0 { 0.003 } else { -0.003 };
                (t, Vector3::new(0.5, 0.136 * t + noise, 0.09))
            })
            .collect();
        let now = ObjectTrack {
            t: history[39].0,
            velocity: Vector3::new(0.0, 0.17, 0.0),
            ..belt_track(0)
        };
        let v = history_velocity(&now, history.iter().copied(), 1.0, 0.5).unwrap();
        assert!((v.y - 0.136).abs() < 0.003, "{v}");
        assert!(v.x.abs() < 1e-9 && v.z == 0.0, "{v}");
        // Only the window counts: a different older motion does not bend the slope.
        let mut bent = history.clone();
        for (t, p) in bent.iter_mut().take(5) {
            p.y = 0.3 * *t;
        }
        let w = history_velocity(&now, bent.iter().copied(), 1.0, 0.5).unwrap();
        assert!((w.y - 0.136).abs() < 0.003, "{w}");
        // Too short a span, too few estimates, or estimates only after the track: none.
        assert!(history_velocity(&now, history[30..].iter().copied(), 1.0, 0.5).is_none());
        assert!(history_velocity(&now, history[..2].iter().copied(), 5.0, 0.0).is_none());
        let early = ObjectTrack { t: 0.5, ..now };
        assert!(history_velocity(&early, history.iter().copied(), 1.0, 0.5).is_none());
        // A non-finite estimate is left out.
        let mut nan = history.clone();
        nan[35].1.y = f64::NAN;
        let u = history_velocity(&now, nan.iter().copied(), 1.0, 0.5).unwrap();
        assert!((u.y - 0.136).abs() < 0.003, "{u}");
    }

    #[test]
    fn a_constant_velocity_track_explains_its_history_a_young_or_bent_one_does_not() {
        let history: Vec<_> = (0..20)
            .map(|k| (belt_track(k).t, belt_track(k).position))
            .collect();
        let now = belt_track(19);
        assert!(explains_history(&now, history.iter().copied(), 0.5, 0.004));
        // Too young: nothing before the window's start.
        assert!(!explains_history(
            &now,
            history[10..].iter().copied(),
            0.5,
            0.004
        ));
        // One estimate 5 mm off the line inside the window.
        let mut bent = history.clone();
        bent[15].1.x += 0.005;
        assert!(!explains_history(&now, bent.iter().copied(), 0.5, 0.004));
        // Outside the window it does not count.
        let mut old = history.clone();
        old[0].1.x += 0.05;
        assert!(explains_history(&now, old.iter().copied(), 0.5, 0.004));
        assert!(
            explains_history(&now, std::iter::empty(), 0.0, 0.004),
            "off"
        );
    }

    #[test]
    fn a_loss_during_the_planned_occlusion_is_predicted_through_not_declared() {
        let held = belt_track(0); // t = 1.0 s, 6 cm/s along +y
        let (blind_until, stale_s) = (3.0, 0.4);
        // No estimate (the tracker lost the object under the hand): the held track goes on.
        let t = occluded_track(&held, None, 2.9, blind_until, stale_s).expect("predicted");
        assert_eq!(t, held);
        assert!((belt_predict(&t, 2.9).y - (-0.25 + 0.06 * 1.9)).abs() < 1e-12);
        // After the planned occlusion the same silence is a loss.
        let lost = occluded_track(&held, None, 3.1, blind_until, stale_s).unwrap_err();
        assert!(lost.contains("track was lost"), "{lost}");
        // A fresh estimate within stale_s is fine after it, too.
        assert!(occluded_track(&held, None, 1.3, 0.0, stale_s).is_ok());
        // A re-initialized track (velocity near zero) corrects the position only.
        let mut reinit = belt_track(30);
        reinit.position.x += 0.01;
        reinit.velocity = Vector3::new(0.0, 0.005, 0.0);
        let t = occluded_track(&held, Some(&reinit), 2.1, blind_until, stale_s).expect("gated in");
        assert_eq!((t.t, t.position), (reinit.t, reinit.position));
        assert_eq!(t.velocity, held.velocity);
        // A continuing track's velocity is taken.
        let mut cont = belt_track(30);
        cont.velocity.y = 0.065;
        let t = occluded_track(&held, Some(&cont), 2.1, blind_until, stale_s).expect("gated in");
        assert_eq!(t.velocity, cont.velocity);
        // The object off its predicted path (pushed off the belt): lost, even in the window.
        let mut gone = belt_track(30);
        gone.position.x += 0.2;
        let lost = occluded_track(&held, Some(&gone), 2.1, blind_until, stale_s).unwrap_err();
        assert!(lost.contains("track was lost"), "{lost}");
        // (That it counts as `lost_track` in the batch tables is tested beside the
        // classification, `experiment::failure`.)
    }

    /// Steps `plan` from `from` to `to` (s) every 5 ms with `object` (the arm reported
    /// at the last commanded position); returns the statuses seen and whether the hand
    /// was told to close.
    fn run_without_estimates(
        plan: &mut ConveyorGrasp,
        from: f64,
        to: f64,
        object: impl Fn(f64) -> Option<ObjectTrack>,
    ) -> (Vec<TaskStatus>, bool) {
        let mut actions = Vec::new();
        let (mut seen, mut closed) = (Vec::new(), false);
        let mut arm = plan.tasks.conveyor_wait;
        let mut now = from;
        while now < to {
            actions.clear();
            let status = plan.step(&input(now, arm, object(now)), &mut actions);
            for a in &actions {
                match a {
                    PlannerAction::CloseGripper => closed = true,
                    PlannerAction::Control(ControlCommand::Follow(p)) => {
                        arm = p.target.position.into()
                    }
                    _ => {}
                }
            }
            if seen.last() != Some(&status) {
                seen.push(status);
            }
            now += 0.005;
        }
        (seen, closed)
    }

    #[test]
    fn the_approach_and_descent_go_on_while_the_hand_hides_the_object() {
        let tasks = agreement_only();
        let mut plan = ConveyorGrasp::new(&tasks, ObjectClass::Bowl, Vector3::zeros());
        let tracks: Vec<_> = (0..20).map(belt_track).collect();
        let frame = frame_of_approach(&mut plan, &tracks).expect("approach");
        let (_, meet_t) = plan.planned_meeting.expect("planned");
        // From the approach on the tracker has nothing (the arm and hand hide the bowl).
        let start = tracks[frame].t + FRAME_S;
        let (seen, closed) = run_without_estimates(&mut plan, start, meet_t + 0.5, |_| None);
        assert!(
            !seen.iter().any(|s| matches!(s, TaskStatus::Aborted(_))),
            "{seen:?}"
        );
        assert!(
            seen.contains(&TaskStatus::Running(Step::Descend.name())),
            "{seen:?}"
        );
        assert!(closed, "the hand closes at the meeting point");
    }

    #[test]
    fn a_hand_that_never_finishes_closing_ends_the_plan_after_the_timeout() {
        let tasks = agreement_only();
        let mut plan = ConveyorGrasp::new(&tasks, ObjectClass::Bowl, Vector3::zeros());
        let tracks: Vec<_> = (0..20).map(belt_track).collect();
        let frame = frame_of_approach(&mut plan, &tracks).expect("approach");
        let mut actions = Vec::new();
        let (mut arm, mut closed_at) = (tasks.conveyor_wait, None);
        let mut now = tracks[frame].t + FRAME_S;
        let status = loop {
            assert!(now < 30.0, "the plan waited for the hand");
            let mut i = input(now, arm, None);
            // After the close command the hand reports moving, at 60 %, for ever.
            if closed_at.is_some() {
                i.gripper.moving = true;
                i.gripper.opening = 0.6;
            }
            actions.clear();
            let status = plan.step(&i, &mut actions);
            for a in &actions {
                match a {
                    PlannerAction::CloseGripper => closed_at = closed_at.or(Some(now)),
                    PlannerAction::Control(ControlCommand::Follow(p)) => {
                        arm = p.target.position.into()
                    }
                    _ => {}
                }
            }
            if matches!(status, TaskStatus::Aborted(_) | TaskStatus::Done) {
                break status;
            }
            now += 0.005;
        };
        let TaskStatus::Aborted(why) = status else {
            panic!("{status:?}");
        };
        assert!(
            why.contains("did not finish closing") && why.contains("60 %"),
            "{why}"
        );
        let waited = now - closed_at.expect("the hand was told to close");
        assert!(
            (waited - tasks.hand_timeout_s).abs() < 0.01,
            "aborted {waited} s after the close"
        );
    }

    #[test]
    fn an_estimate_off_the_predicted_path_during_the_approach_aborts_as_lost() {
        let tasks = agreement_only();
        let mut plan = ConveyorGrasp::new(&tasks, ObjectClass::Bowl, Vector3::zeros());
        let tracks: Vec<_> = (0..20).map(belt_track).collect();
        let frame = frame_of_approach(&mut plan, &tracks).expect("approach");
        let start = tracks[frame].t + FRAME_S;
        let (seen, _) = run_without_estimates(&mut plan, start, start + 0.3, |now| {
            let mut t = belt_track(0);
            t.t = now - 0.05;
            t.position = Vector3::new(0.75, 0.3, 0.05);
            Some(t)
        });
        let Some(TaskStatus::Aborted(why)) = seen.last() else {
            panic!("not aborted: {seen:?}");
        };
        assert!(why.contains("track was lost"), "{why}");
    }

    #[test]
    fn the_bowl_is_carried_level_and_the_hand_returns_to_its_start_orientation() {
        let tasks = agreement_only();
        let place = Vector3::new(0.30, -0.40, 0.0425);
        let mut plan = ConveyorGrasp::new(&tasks, ObjectClass::Bowl, place);
        let tracks: Vec<_> = (0..20).map(belt_track).collect();
        let frame = frame_of_approach(&mut plan, &tracks).expect("approach");
        let (_, meet_t) = plan.planned_meeting.expect("planned");
        let rim = plan.rim.expect("the side is chosen with the plan");
        let (_, home_q) = plan.home.expect("home");
        let tilt = tasks.rim_grasp_tilt_deg.to_radians();
        let mut actions = Vec::new();
        let mut arm = tasks.conveyor_wait;
        let (mut now, mut opened) = (tracks[frame].t + FRAME_S, false);
        let mut seen: Vec<(&'static str, UnitQuaternion<f64>, Vector3<f64>)> = Vec::new();
        while now < meet_t + 30.0 {
            let mut i = input(now, arm, None);
            let closed = now > meet_t + 0.1;
            i.gripper = GripperState {
                opening: if opened {
                    1.0
                } else if closed {
                    0.4
                } else {
                    1.0
                },
                moving: false,
                holding: closed && !opened,
            };
            actions.clear();
            let status = plan.step(&i, &mut actions);
            for a in &actions {
                match a {
                    PlannerAction::Control(ControlCommand::Follow(p)) => {
                        arm = p.target.position.into();
                        if let TaskStatus::Running(name) = status {
                            seen.push((name, p.target.orientation, p.target.position));
                        }
                    }
                    PlannerAction::OpenGripper => opened = true,
                    _ => {}
                }
            }
            match status {
                TaskStatus::Done => break,
                TaskStatus::Aborted(why) => panic!("aborted: {why}"),
                _ => {}
            }
            now += 0.005;
        }
        assert_eq!(plan.steps.step, Step::Done, "the task finished");
        assert_eq!(plan.hold, rim, "held by the side chosen with the plan");
        // Grasped with the start orientation; set down turned by the slant, the TCP at
        // the level bowl's grip point over the place location.
        let last_of = |step: Step| {
            seen.iter()
                .rev()
                .find(|(n, _, _)| *n == step.name())
                .copied()
                .unwrap_or_else(|| panic!("no {} point", step.name()))
        };
        let (_, grasp_q, _) = last_of(Step::Descend);
        let (_, q, p) = last_of(Step::Lower);
        assert!(
            (q.angle_to(&grasp_q) - tilt).abs() < 1e-6,
            "{}",
            q.angle_to(&grasp_q)
        );
        assert!((p - (place + rim)).norm() < 1e-6, "{p}");
        // The far side lifted: the bowl's centre, hanging turned by +tilt, is level again.
        let u = Vector3::new(-rim.x, -rim.y, 0.0).normalize();
        let hang = UnitQuaternion::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector3::z().cross(&u)),
            tilt,
        );
        let bowl_in_hand = grasp_q.inverse() * hang;
        assert!(((q * bowl_in_hand) * Vector3::z() - Vector3::z()).norm() < 1e-6);
        let (_, q, _) = last_of(Step::Return);
        assert!(
            q.angle_to(&home_q) < 1e-6,
            "returned turned: {}",
            q.angle_to(&home_q)
        );
    }

    #[test]
    fn the_hand_turns_to_close_across_the_belt_and_takes_the_rim_nearer_the_base() {
        let run = |axis: [f64; 2]| {
            let tasks = TasksConfig {
                conveyor_closing_axis: axis,
                ..agreement_only()
            };
            let mut plan = ConveyorGrasp::new(&tasks, ObjectClass::Bowl, Vector3::zeros());
            // Later than the other tests' tracks: turning the hand by 90° on the way to
            // the waiting pose takes 1.875 · (π/2) / 1.2 rad/s ≈ 2.5 s.
            let tracks: Vec<_> = (0..20)
                .map(|k| ObjectTrack {
                    t: belt_track(k).t + 3.0,
                    ..belt_track(k)
                })
                .collect();
            frame_of_approach(&mut plan, &tracks).expect("approach");
            let (_, q) = plan.pose.expect("pose");
            (
                q * Vector3::y(),
                plan.rim.expect("rim"),
                plan.home.expect("home").1,
            )
        };
        let (closing, rim, _) = run([1.0, 0.0]);
        assert!((closing.x.abs() - 1.0).abs() < 1e-9, "{closing}");
        // The bowl's centre at x = 0.5 m: its rim nearer the base is at −x.
        assert!(rim.x < -0.07 && rim.y.abs() < 1e-9, "{rim}");
        // [0, 0]: the start orientation (the test arm's closing axis is base y).
        let (closing, rim, home) = run([0.0, 0.0]);
        assert!((closing - home * Vector3::y()).norm() < 1e-12, "{closing}");
        assert!(rim.x.abs() < 1e-9 && rim.y.abs() > 0.07, "{rim}");
    }
}
