//! Complete-task planning: one [`PlanRequest`] (a candidate's operator steps) becomes a sequence of
//! checked joint-space segments and then one timed, checked trajectory.
//!
//! Per transport step: transit (free space) to the pre-grasp, approach to the grasp (sequential IK, the
//! fingers may touch the object), close, lift (the object attached to the hand, its support allowed),
//! transfer (eq. 2 waypoints by sequential IK, else a joint-space line, else RRT-Connect, all with the
//! object attached and its orientation condition checked), place, release, withdraw. Per articulation step:
//! transit to the approach pose, approach, (close on the handle), follow the gripper path by sequential IK
//! while the joint moves with it (the part's links allowed), (open), withdraw. The articulation is planned
//! backwards from its interaction: for the nominal grip and then the step's contact alternatives, IK
//! anchors at the path's start (followed forward) and end (followed backward) give interaction paths, whose
//! approach and withdrawal are solved from them; the first grip and anchor whose whole chain solves and is
//! collision-free, and whose pre-contact configuration free space reaches, is kept. Every edge between two
//! configurations is checked densely ([`freespace::interpolate`]); joint limits hold by construction (IK
//! and sampling stay [`PLANNING_LIMIT_MARGIN_RAD`] within them) and are checked again on the timed
//! trajectory.
//!
//! Within a transport: every other segment (pre-grasp IK, approach, lift, transfer, place, release,
//! withdrawal) is planned before the transit to the pre-grasp, since they fail more often and cost less
//! than a search; the transit first tries one edge to a retreat behind the pre-grasp and the straight
//! approach from it, then RRT-Connect with the goal tree grown along that retreat; the pre-grasp backs
//! off less when the full retreat is out of reach; a side grasp under an overhang is slid out (back,
//! sideways or diagonally) before it is lifted, and a lift counts only when it ends clear of the
//! supports; the transfer tries the reference waypoints, then up-over-down routes at two heights, then
//! the straight line, then a joint-space line, then RRT-Connect, each only towards a pre-place
//! configuration whose place descent solves and is free. With an upright condition the RRT-Connect runs
//! on the manifold of upright configurations ([`freespace::plan_constrained`]: steps projected by IK,
//! every edge checked for the orientation at 2 cm of robot motion), and the result is checked again for
//! the orientation and densely for collisions. The release opens fully, or only as far as is free when a
//! finger stands beside a wall; a tilted top-down withdrawal goes straight up when its own axis is
//! blocked. A path toppra cannot time is timed edge by edge. When the sampled grasp cannot be planned, the transport's goal set (further
//! grasps of the same rule, [`TransportStep::alternative_grasps`]) is tried in order, as a goal-set
//! planner does.

use std::collections::BTreeMap;
use std::time::Instant;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand_chacha::ChaCha8Rng;

use super::freespace::{
    self, ArmQ, CollisionOracle, ConstrainedOracle, FreeSpaceError, FreeSpaceParams, JointBox,
};
use super::limits::JointLimits;
use super::request::{
    ArticulateStep, ArticulationMode, GraspOption, PlanRequest, Step, TransportStep,
};
use super::timing::{self, RuckigOptions, ToppraOptions, ToppraSolver};
use super::trajectory::{GripperCommand, JointTrajectory, SegmentKind, TrajectorySample};

/// The failure reason of a candidate cut short by Ctrl-C.
pub const INTERRUPTED: &str = "interrupted";

/// The TCP frame relative to `panda_hand` (m, along the hand's z axis).
pub const HAND_TO_TCP_M: f64 = 0.1034;
/// Finger opening (m per finger) when open.
pub const FINGERS_OPEN_M: f64 = 0.04;

/// The planning world's state during one segment.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct WorldState {
    /// Articulated joint positions by `entity/joint`.
    pub joints: BTreeMap<String, f64>,
    /// Movable entities' poses that differ from the layout (objects already placed).
    pub poses: BTreeMap<String, Isometry3<f64>>,
    /// Finger opening, m per finger.
    pub fingers_m: f64,
    /// The carried entity and its pose in the `panda_hand` frame.
    pub attached: Option<(String, Isometry3<f64>)>,
    /// Entities or `entity/link`s the gripper may touch.
    pub allowed: Vec<String>,
    /// Entities the hand and the carried object may touch a few millimetres deep (supports).
    pub touching: Vec<String>,
    /// How far (m) the robot and the carried object must stay from the environment: the planning margin
    /// ([`TaskPlanOptions::env_padding_m`]) in free space (transits and transfers), 0 (the exact
    /// geometry) along interaction segments and when a timed trajectory is checked again.
    pub padding_m: f64,
}

/// What the complete-task planner needs from the robot backend.
pub trait TaskBackend: ToppraSolver {
    /// A fault of the backend (a bridge error).
    type Error: std::fmt::Display;
    /// Opens the planning world for a request (scene + layout).
    fn open(&mut self, request: &PlanRequest) -> Result<(), Self::Error>;
    /// Sets the segment state of the open world.
    fn set_state(&mut self, state: &WorldState) -> Result<(), Self::Error>;
    /// `true` where collision-free under the current state.
    fn free(&mut self, qs: &[ArmQ]) -> Result<Vec<bool>, Self::Error>;
    /// As [`TaskBackend::free`], with the joint `joint` (`entity/joint`) at `values[i]` for `qs[i]`.
    fn free_moving(
        &mut self,
        qs: &[ArmQ],
        joint: &str,
        values: &[f64],
    ) -> Result<Vec<bool>, Self::Error>;
    /// World-from-TCP poses.
    fn tcp(&mut self, qs: &[ArmQ]) -> Result<Vec<Isometry3<f64>>, Self::Error>;
    /// Sequential IK of the TCP, each solve seeded by the previous.
    fn ik_sequence(
        &mut self,
        targets: &[Isometry3<f64>],
        seed: &ArmQ,
    ) -> Result<Vec<(ArmQ, bool)>, Self::Error>;
    /// IK of one TCP target from several seeds.
    fn ik_seeds(
        &mut self,
        target: &Isometry3<f64>,
        seeds: &[ArmQ],
    ) -> Result<Vec<(ArmQ, bool)>, Self::Error>;
    /// IK of one TCP target from `seed` for a projection onto a constraint: `None` when unsolved. A
    /// backend may give up early on a solve that stalls (a failed projection only rejects a step); the
    /// default is [`TaskBackend::ik_seeds`].
    fn project_ik(
        &mut self,
        target: &Isometry3<f64>,
        seed: &ArmQ,
    ) -> Result<Option<ArmQ>, Self::Error> {
        let sols = self.ik_seeds(target, &[*seed])?;
        Ok(sols.first().and_then(|(q, ok)| ok.then_some(*q)))
    }
    /// Whether the piecewise-linear path through `path` is collision-free with no robot point moving more
    /// than `max_step_m` between evaluated configurations; returns `(free, evaluations, first colliding
    /// configuration)`. The default checks the dense interpolation with [`TaskBackend::free`]; a backend
    /// with clearance queries can advance conservatively instead.
    fn path_clear(
        &mut self,
        path: &[ArmQ],
        max_step_m: f64,
    ) -> Result<(bool, usize, Option<ArmQ>), Self::Error> {
        let mut qs: Vec<ArmQ> = path.first().copied().into_iter().collect();
        for w in path.windows(2) {
            qs.extend(freespace::interpolate(&w[0], &w[1], max_step_m));
        }
        let free = self.free(&qs)?;
        let first = free
            .iter()
            .position(|f| !*f)
            .and_then(|i| qs.get(i).copied());
        Ok((first.is_none(), qs.len(), first))
    }
    /// Whether a fault is the user's Ctrl-C (the run stops) rather than a failure of this candidate.
    fn is_interrupt(_error: &Self::Error) -> bool {
        false
    }
    /// The smallest robot clearance (m) over `qs` under the current state, capped at `influence_m`
    /// (`None` when the backend has no distance queries).
    fn min_clearance(
        &mut self,
        _qs: &[ArmQ],
        _influence_m: f64,
    ) -> Result<Option<f64>, Self::Error> {
        Ok(None)
    }
    /// The colliding pairs at `q` under the current state, for failure details (`None` if unknown).
    fn explain(&mut self, _q: &ArmQ) -> Option<String> {
        None
    }
}

/// Options of complete-task planning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskPlanOptions {
    pub free_space: FreeSpaceParams,
    /// Cartesian interpolation of interaction segments: translation step (m) and rotation step (rad).
    pub cartesian_step_m: f64,
    pub cartesian_step_rad: f64,
    /// The largest joint change between two sequential IK solutions before the path counts as broken.
    pub max_ik_jump_rad: f64,
    /// The pre-grasp / pre-contact distance along the TCP's -z (m).
    pub pregrasp_m: f64,
    /// Height (m) above the goal pose at which the object is released. The support may be touched
    /// within the planning world's touch allowance (5 mm), so this only keeps the object from being
    /// pressed into it; every millimetre more is a drop at release (a sphere dropped 6 mm rolled into
    /// a finger).
    pub place_clearance_m: f64,
    /// Seconds the gripper takes to close or open.
    pub gripper_s: f64,
    /// Velocity/acceleration/jerk scaling of the Panda's limits.
    pub speed: f64,
    /// The same scaling for transits (the empty hand in free space, nothing carried or touched; not
    /// capped by `speed`): they are ~40% of a demonstration's motion, and where nothing is held or
    /// pushed a faster move changes no outcome, only the simulation's length.
    pub transit_speed: f64,
    /// Acceleration and jerk scaling while an object is carried or a part pushed (capped by `speed`):
    /// gentler carrying for a two-finger pinch, and a pushed drawer that runs on when the hand slows
    /// no longer hits its stop hard enough to spring back open (one closed at 0.5 ended 5.5 mm open).
    /// (On one body-grasped cup the swing relative to the gripper stayed about 0.42-0.44 rad with or
    /// without it: that swing comes from the pinch, not from the hand's acceleration.)
    pub carry_acceleration: f64,
    /// Sampling period of the timed trajectory (s).
    pub dt: f64,
    /// The margin (m) free-space paths (transits, transfers) keep from the environment. A path is
    /// checked so that no robot point moves more than `free_space.max_step_m` between evaluated
    /// configurations, so a link can still dip up to half that step into a surface between two of them;
    /// a margin of more than half the step keeps the exact geometry clear, which the timed trajectory
    /// is checked against. (Without it, 5 of 47 Cup-to-Cabinet plans grazed the drawer, cabinet or
    /// table when timed.) Interaction segments touch and stay close by design and use the exact geometry.
    pub env_padding_m: f64,
}

impl Default for TaskPlanOptions {
    fn default() -> Self {
        TaskPlanOptions {
            free_space: FreeSpaceParams::default(),
            cartesian_step_m: 0.01,
            cartesian_step_rad: 0.08,
            max_ik_jump_rad: 0.3,
            pregrasp_m: 0.10,
            place_clearance_m: 0.001,
            gripper_s: 0.6,
            speed: 0.5,
            transit_speed: 0.8,
            carry_acceleration: 0.25,
            dt: 0.01,
            env_padding_m: 0.003,
        }
    }
}

/// A planned (untimed) segment.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedSegment {
    pub subtask: String,
    pub kind: SegmentKind,
    /// Joint waypoints; consecutive ones were checked densely. A hold has one waypoint.
    pub path: Vec<ArmQ>,
    pub gripper: GripperCommand,
    /// The entity carried during the segment.
    pub attached: Option<String>,
    /// An articulated joint moving with the gripper: `(entity/joint, value per waypoint)`.
    pub moving_joint: Option<(String, Vec<f64>)>,
    /// The planning world's state the segment was checked under (for metrics such as clearance).
    pub state: WorldState,
    /// The carried object's orientation condition the segment keeps, `(tcp_from_object,
    /// tolerance_rad)`: its z axis within the tolerance of the world's (a transfer of an object that
    /// must stay upright). The timed motion is checked against it too.
    pub upright: Option<(Isometry3<f64>, f64)>,
}

/// A complete-task plan: segments and the timed trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskPlan {
    pub segments: Vec<PlannedSegment>,
    pub trajectory: JointTrajectory,
    /// Configurations the collision checker was asked about.
    pub checks: usize,
    /// Seconds per stage (`ik`, `collision`, `free_space`, `timing`).
    pub time_s: BTreeMap<String, f64>,
}

/// Why a candidate's plan failed: the segment and the reason, for the run's failure counts.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{subtask}: {segment} failed: {reason}{}", detail.as_ref().map(|d| format!(" ({d})")).unwrap_or_default())]
pub struct PlanFailure {
    pub subtask: String,
    pub segment: &'static str,
    pub reason: String,
    pub detail: Option<String>,
}

impl PlanFailure {
    /// `segment:reason`, the key failures are counted by.
    pub fn key(&self) -> String {
        format!("{}:{}", self.segment, self.reason)
    }
}

fn fail(subtask: &str, segment: &'static str, reason: &str) -> PlanFailure {
    PlanFailure {
        subtask: subtask.into(),
        segment,
        reason: reason.into(),
        detail: None,
    }
}

/// Rejects (or clamps within 1e-6) a start state outside the joint limits.
fn start_state(request: &PlanRequest, limits: &JointLimits) -> Result<ArmQ, PlanFailure> {
    limits
        .clamp_start(&request.start_q)
        .map_err(|e| PlanFailure {
            subtask: "start".into(),
            segment: "start",
            reason: "out_of_limits".into(),
            detail: Some(e.to_string()),
        })
}

/// Poses from `a` to `b` at most `step_m` / `step_rad` apart (excluding `a`, including `b`).
pub fn cartesian_line(
    a: &Isometry3<f64>,
    b: &Isometry3<f64>,
    step_m: f64,
    step_rad: f64,
) -> Vec<Isometry3<f64>> {
    let dist = (b.translation.vector - a.translation.vector).norm();
    let angle = a.rotation.angle_to(&b.rotation);
    let n = ((dist / step_m.max(1e-6))
        .ceil()
        .max((angle / step_rad.max(1e-6)).ceil()) as usize)
        .max(1);
    (1..=n)
        .map(|k| {
            if k == n {
                return *b;
            }
            let s = k as f64 / n as f64;
            let t = a.translation.vector.lerp(&b.translation.vector, s);
            let r = a
                .rotation
                .try_slerp(&b.rotation, s, 1e-9)
                .unwrap_or(b.rotation);
            Isometry3::from_parts(Translation3::from(t), r)
        })
        .collect()
}

/// The pose moved by `offset_m` along its own -z (backing away from an approach).
pub fn backed_off(pose: &Isometry3<f64>, offset_m: f64) -> Isometry3<f64> {
    let axis = pose.rotation * Vector3::z();
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector - axis * offset_m),
        pose.rotation,
    )
}

fn lifted(pose: &Isometry3<f64>, dz: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + Vector3::new(0.0, 0.0, dz)),
        pose.rotation,
    )
}

struct Oracle<'b, B: TaskBackend> {
    backend: &'b mut B,
    checks: usize,
    collision_s: f64,
    /// Seconds in forward and inverse kinematics (the constraint's projection and edge checks).
    kinematics_s: f64,
    /// The carried object's upright condition: `(tcp_from_object, tolerance_rad)`.
    upright: Option<(Isometry3<f64>, f64)>,
}

/// Whether the object carried at `tcp_from_object` has its z axis within `tol` (rad) of the world's z
/// at every world-from-TCP pose.
fn upright_all(
    world_from_tcp: &[Isometry3<f64>],
    tcp_from_object: &Isometry3<f64>,
    tol: f64,
) -> bool {
    world_from_tcp.iter().all(|p| {
        let z = (p * tcp_from_object).rotation * Vector3::z();
        z.z >= tol.cos()
    })
}

/// A projected configuration is accepted as it is when the object's tilt is within this fraction of
/// the tolerance; beyond it the TCP is rotated to hold the object exactly upright and solved by IK.
const UPRIGHT_ACCEPT_FRACTION: f64 = 0.5;
/// The interpolation step (m of robot motion) at which the upright condition is checked along an edge
/// (the same as the transfer's final check, [`Planner::upright_ok`]).
const UPRIGHT_STEP_M: f64 = 0.02;

impl<B: TaskBackend> ConstrainedOracle for Oracle<'_, B> {
    fn project(&mut self, q: &ArmQ) -> Result<Option<ArmQ>, B::Error> {
        let Some((tcp_from_object, tol)) = self.upright else {
            return Ok(Some(*q));
        };
        let t = Instant::now();
        let r = self.project_upright(q, &tcp_from_object, tol);
        self.kinematics_s += t.elapsed().as_secs_f64();
        r
    }

    fn constraint_edge_ok(&mut self, a: &ArmQ, b: &ArmQ) -> Result<bool, B::Error> {
        let Some((tcp_from_object, tol)) = self.upright else {
            return Ok(true);
        };
        let t = Instant::now();
        let qs = freespace::interpolate(a, b, UPRIGHT_STEP_M);
        let poses = self.backend.tcp(&qs);
        self.kinematics_s += t.elapsed().as_secs_f64();
        Ok(upright_all(&poses?, &tcp_from_object, tol))
    }
}

impl<B: TaskBackend> Oracle<'_, B> {
    /// `q` itself when the object's tilt is within [`UPRIGHT_ACCEPT_FRACTION`] of `tol`; else the IK
    /// solution (seeded at `q`) of the TCP rotated about the object's origin so that the object's z axis
    /// is the world's; `None` when that IK does not converge.
    fn project_upright(
        &mut self,
        q: &ArmQ,
        tcp_from_object: &Isometry3<f64>,
        tol: f64,
    ) -> Result<Option<ArmQ>, B::Error> {
        let poses = self.backend.tcp(&[*q])?;
        let Some(world_from_tcp) = poses.first() else {
            return Ok(None);
        };
        let world_from_object = world_from_tcp * tcp_from_object;
        let z = world_from_object.rotation * Vector3::z();
        if z.z >= (tol * UPRIGHT_ACCEPT_FRACTION).cos() {
            return Ok(Some(*q));
        }
        let Some(fix) = UnitQuaternion::rotation_between(&z, &Vector3::z()) else {
            return Ok(None);
        };
        let upright = Isometry3::from_parts(
            world_from_object.translation,
            fix * world_from_object.rotation,
        );
        let target = upright * tcp_from_object.inverse();
        self.backend.project_ik(&target, q)
    }
}

impl<B: TaskBackend> CollisionOracle for Oracle<'_, B> {
    type Error = B::Error;
    fn free(&mut self, qs: &[ArmQ]) -> Result<Vec<bool>, B::Error> {
        let t = Instant::now();
        self.checks += qs.len();
        let r = self.backend.free(qs);
        self.collision_s += t.elapsed().as_secs_f64();
        r
    }

    fn edge_free(
        &mut self,
        a: &ArmQ,
        b: &ArmQ,
        max_step_m: f64,
    ) -> Result<(bool, usize), B::Error> {
        let t = Instant::now();
        let r = self.backend.path_clear(&[*a, *b], max_step_m);
        self.collision_s += t.elapsed().as_secs_f64();
        let (free, evaluations, _) = r?;
        self.checks += evaluations;
        Ok((free, evaluations))
    }
}

struct Planner<'b, B: TaskBackend> {
    backend: &'b mut B,
    options: TaskPlanOptions,
    bounds: JointBox,
    state: WorldState,
    q: ArmQ,
    segments: Vec<PlannedSegment>,
    checks: usize,
    time_s: BTreeMap<String, f64>,
    last_collision: Option<ArmQ>,
    /// The state last sent to the backend (unchanged states are not sent again).
    applied: Option<WorldState>,
    /// Plan free space without the margin ([`TaskPlanOptions::env_padding_m`]): set while a search
    /// retries from an end that lies within the margin.
    exact_free_space: bool,
}

impl<B: TaskBackend> Planner<'_, B> {
    /// A collision failure with the colliding pairs of the first colliding configuration as detail.
    fn collision(&mut self, subtask: &str, segment: &'static str) -> PlanFailure {
        let detail = self.last_collision.and_then(|q| self.backend.explain(&q));
        PlanFailure {
            subtask: subtask.into(),
            segment,
            reason: "collision".into(),
            detail,
        }
    }

    fn add_time(&mut self, stage: &str, t: Instant) {
        *self.time_s.entry(stage.into()).or_default() += t.elapsed().as_secs_f64();
    }

    fn fault(&self, subtask: &str, segment: &'static str, e: B::Error) -> PlanFailure {
        let reason = if B::is_interrupt(&e) {
            INTERRUPTED
        } else {
            "backend_fault"
        };
        PlanFailure {
            subtask: subtask.into(),
            segment,
            reason: reason.into(),
            detail: Some(e.to_string()),
        }
    }

    fn set_state(&mut self, subtask: &str, segment: &'static str) -> Result<(), PlanFailure> {
        // Free space keeps the planning margin (its paths are timed smoothly between checked
        // configurations); interaction segments, which touch and stay close by design, and the timed
        // check use the exact geometry.
        self.state.padding_m =
            if matches!(segment, "transit" | "transfer") && !self.exact_free_space {
                self.options.env_padding_m
            } else {
                0.0
            };
        if self.applied.as_ref() == Some(&self.state) {
            return Ok(());
        }
        let t = Instant::now();
        let r = self
            .backend
            .set_state(&self.state)
            .map_err(|e| self.fault(subtask, segment, e));
        self.add_time("collision", t);
        self.applied = r.is_ok().then(|| self.state.clone());
        r
    }

    /// Checks a path: conservatively (see [`TaskBackend::path_clear`]) when nothing moves with it, densely
    /// with the joint values interpolated alongside when an articulated joint moves with the gripper.
    fn path_free(
        &mut self,
        subtask: &str,
        segment: &'static str,
        path: &[ArmQ],
        moving: Option<(&str, &[f64])>,
    ) -> Result<bool, PlanFailure> {
        let step = self.options.free_space.max_step_m;
        let t = Instant::now();
        let Some((joint, vals)) = moving else {
            let r = self.backend.path_clear(path, step);
            let (free, evaluations, first) = r.map_err(|e| self.fault(subtask, segment, e))?;
            self.add_time("collision", t);
            self.checks += evaluations;
            self.last_collision = first;
            return Ok(free);
        };
        let mut qs = Vec::new();
        let mut values = Vec::new();
        for (k, w) in path.windows(2).enumerate() {
            let pts = freespace::interpolate(&w[0], &w[1], step);
            let (a, b) = (
                vals.get(k).copied().unwrap_or(0.0),
                vals.get(k + 1).copied().unwrap_or(0.0),
            );
            let n = pts.len() as f64;
            values.extend((1..=pts.len()).map(|i| a + (b - a) * i as f64 / n));
            qs.extend(pts);
        }
        if qs.is_empty() {
            return Ok(true);
        }
        self.checks += qs.len();
        let r = self.backend.free_moving(&qs, joint, &values);
        let r = r.map_err(|e| self.fault(subtask, segment, e))?;
        self.add_time("collision", t);
        self.last_collision = r.iter().position(|f| !*f).and_then(|i| qs.get(i).copied());
        Ok(self.last_collision.is_none())
    }

    /// Sequential IK along Cartesian targets from the current configuration; checks continuity.
    fn follow(
        &mut self,
        subtask: &str,
        segment: &'static str,
        targets: &[Isometry3<f64>],
    ) -> Result<Vec<ArmQ>, PlanFailure> {
        let t = Instant::now();
        let sols = self
            .backend
            .ik_sequence(targets, &self.q)
            .map_err(|e| self.fault(subtask, segment, e))?;
        self.add_time("ik", t);
        let mut path = vec![self.q];
        for (q, ok) in sols {
            if !ok {
                return Err(fail(subtask, segment, "ik"));
            }
            let prev = path.last().copied().unwrap_or(q);
            let jump = (0..7).map(|i| (q[i] - prev[i]).abs()).fold(0.0, f64::max);
            if jump > self.options.max_ik_jump_rad {
                return Err(fail(subtask, segment, "ik_discontinuity"));
            }
            path.push(q);
        }
        Ok(path)
    }

    fn push(
        &mut self,
        subtask: &str,
        kind: SegmentKind,
        path: Vec<ArmQ>,
        gripper: GripperCommand,
        moving: Option<(String, Vec<f64>)>,
    ) {
        if let Some(last) = path.last() {
            self.q = *last;
        }
        self.segments.push(PlannedSegment {
            subtask: subtask.into(),
            kind,
            path,
            gripper,
            attached: self.state.attached.as_ref().map(|a| a.0.clone()),
            moving_joint: moving,
            state: self.state.clone(),
            upright: None,
        });
    }

    fn hold(&mut self, subtask: &str, gripper: GripperCommand) {
        let q = self.q;
        self.push(subtask, SegmentKind::Hold, vec![q], gripper, None);
    }

    /// A Cartesian segment: sequential IK, then dense collision checks.
    fn cartesian(
        &mut self,
        subtask: &str,
        segment: &'static str,
        kind: SegmentKind,
        goal: &Isometry3<f64>,
        gripper: GripperCommand,
    ) -> Result<(), PlanFailure> {
        let t = Instant::now();
        let start = self
            .backend
            .tcp(&[self.q])
            .map_err(|e| self.fault(subtask, segment, e))?;
        self.add_time("ik", t);
        let Some(start) = start.first().copied() else {
            return Err(fail(subtask, segment, "fk"));
        };
        let targets = cartesian_line(
            &start,
            goal,
            self.options.cartesian_step_m,
            self.options.cartesian_step_rad,
        );
        let path = self.follow(subtask, segment, &targets)?;
        if !self.path_free(subtask, segment, &path, None)? {
            return Err(self.collision(subtask, segment));
        }
        self.push(subtask, kind, path, gripper, None);
        Ok(())
    }

    /// IK for a free-space goal: collision-free solutions from several seeds, the closest to `self.q`.
    fn goal_q(
        &mut self,
        subtask: &str,
        segment: &'static str,
        target: &Isometry3<f64>,
    ) -> Result<ArmQ, PlanFailure> {
        let qs = self.goal_qs(subtask, segment, target)?;
        qs.first()
            .copied()
            .ok_or_else(|| fail(subtask, segment, "goal_in_collision"))
    }

    /// Whether `target` has an IK solution (collisions aside) from the local seeds or, failing those,
    /// from seeds spread over the joint range.
    fn reachable(
        &mut self,
        subtask: &str,
        segment: &'static str,
        target: &Isometry3<f64>,
    ) -> Result<bool, PlanFailure> {
        for batch in [
            vec![self.q, crate::plan::task::HOME, self.mid_q()],
            spread_seeds(&self.bounds, SPREAD_IK_SEEDS),
        ] {
            if self
                .ik_solve(subtask, segment, target, &batch)?
                .iter()
                .any(|s| s.1)
            {
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// The middle of the sampling box (an IK seed).
    fn mid_q(&self) -> ArmQ {
        std::array::from_fn(|i| 0.5 * (self.bounds.lower[i] + self.bounds.upper[i]))
    }

    /// IK of `target` from each of `seeds`, timed under `ik`.
    fn ik_solve(
        &mut self,
        subtask: &str,
        segment: &'static str,
        target: &Isometry3<f64>,
        seeds: &[ArmQ],
    ) -> Result<Vec<(ArmQ, bool)>, PlanFailure> {
        let t = Instant::now();
        let sols = self
            .backend
            .ik_seeds(target, seeds)
            .map_err(|e| self.fault(subtask, segment, e))?;
        self.add_time("ik", t);
        Ok(sols)
    }

    /// The collision-free IK solutions of a free-space goal from several seeds, closest to `self.q`
    /// first (not empty). Errors: `ik` (none converged), `goal_in_collision`, or a fault.
    fn goal_qs(
        &mut self,
        subtask: &str,
        segment: &'static str,
        target: &Isometry3<f64>,
    ) -> Result<Vec<ArmQ>, PlanFailure> {
        let mut seeds = vec![self.q, crate::plan::task::HOME, self.mid_q()];
        for k in 0..4 {
            let s = (k as f64 + 1.0) * 0.35;
            seeds.push(std::array::from_fn(|i| {
                (self.q[i] + if i % 2 == k % 2 { s } else { -s })
                    .clamp(self.bounds.lower[i], self.bounds.upper[i])
            }));
        }
        let mut reason = "ik";
        // The local seeds first; when none gives a collision-free solution, seeds spread over the whole
        // joint range (near the edge of the workspace, or where the nearby solution collides, the
        // solution is often in another branch: a roll of the wrist, the elbow the other way).
        for batch in [seeds, spread_seeds(&self.bounds, SPREAD_IK_SEEDS)] {
            let sols = self.ik_solve(subtask, segment, target, &batch)?;
            let mut solved: Vec<ArmQ> = sols.into_iter().filter(|s| s.1).map(|s| s.0).collect();
            if solved.is_empty() {
                continue;
            }
            let t = Instant::now();
            let free = self
                .backend
                .free(&solved)
                .map_err(|e| self.fault(subtask, segment, e))?;
            self.add_time("collision", t);
            self.checks += solved.len();
            let q0 = self.q;
            let dist = |q: &ArmQ| (0..7).map(|i| (q[i] - q0[i]).powi(2)).sum::<f64>();
            let mut ok: Vec<ArmQ> = solved
                .drain(..)
                .zip(free)
                .filter(|(_, f)| *f)
                .map(|(q, _)| q)
                .collect();
            ok.sort_by(|a, b| dist(a).total_cmp(&dist(b)));
            ok.dedup_by(|a, b| (0..7).all(|i| (a[i] - b[i]).abs() < 1e-3));
            if !ok.is_empty() {
                return Ok(ok);
            }
            reason = "goal_in_collision";
        }
        Err(fail(subtask, segment, reason))
    }

    /// Free-space motion to `goal` (RRT-Connect when the direct edge is blocked).
    fn transit(
        &mut self,
        subtask: &str,
        segment: &'static str,
        kind: SegmentKind,
        goal: &ArmQ,
        gripper: GripperCommand,
        rng: &mut ChaCha8Rng,
    ) -> Result<(), PlanFailure> {
        self.transit_constrained(subtask, segment, kind, goal, &[], gripper, None, rng)
    }

    /// A transit to the pre-grasp `q_pre` (at `pregrasp`) through a retreat [`VIA_RETREAT_M`] further
    /// back along the approach axis. First a joint-space edge from the current configuration to the
    /// retreat's configuration (solved by sequential IK backward from `q_pre`, so the last leg is a
    /// straight approach), checked as every path; when it is blocked, RRT-Connect with the goal tree
    /// grown from `q_pre` along the retreat first ([`freespace::plan_seeded`]), so the search connects
    /// where the retreat leaves an overhang rather than exploring the narrow space under it. Pushes the
    /// transit.
    fn transit_via_retreat(
        &mut self,
        sub: &str,
        pregrasp: &Isometry3<f64>,
        q_pre: &ArmQ,
        gripper: GripperCommand,
        rng: &mut ChaCha8Rng,
    ) -> Result<(), PlanFailure> {
        let retreat = backed_off(pregrasp, VIA_RETREAT_M);
        let (step_m, step_rad) = (
            self.options.cartesian_step_m * 2.0,
            self.options.cartesian_step_rad,
        );
        let line = cartesian_line(pregrasp, &retreat, step_m, step_rad);
        let back = self
            .chain(sub, "transit", &line, q_pre)?
            .unwrap_or_default();
        if !back.is_empty() {
            let mut path = vec![self.q];
            path.extend(back.iter().rev().copied());
            path.push(*q_pre);
            if self.path_free(sub, "transit", &path, None)? {
                self.push(sub, SegmentKind::Transit, path, gripper, None);
                return Ok(());
            }
        }
        self.transit_constrained(
            sub,
            "transit",
            SegmentKind::Transit,
            q_pre,
            &back,
            gripper,
            None,
            rng,
        )
    }

    /// [`Planner::transit`], keeping a carried object upright when `upright` is
    /// `(tcp_from_object, tolerance_rad)` ([`freespace::plan_constrained`]), or with the goal tree grown
    /// along `goal_branch` first when unconstrained ([`freespace::plan_seeded`]).
    #[allow(clippy::too_many_arguments)]
    fn transit_constrained(
        &mut self,
        subtask: &str,
        segment: &'static str,
        kind: SegmentKind,
        goal: &ArmQ,
        goal_branch: &[ArmQ],
        gripper: GripperCommand,
        upright: Option<(Isometry3<f64>, f64)>,
        rng: &mut ChaCha8Rng,
    ) -> Result<(), PlanFailure> {
        let result = self.search(goal, goal_branch, upright, rng);
        let result = match result {
            // An end closer to the environment than the margin (the end of a lift out of a drawer, a
            // pre-grasp beside a wall) is free in the exact geometry, as its segment checked: search
            // there without the margin, and the timed check keeps the path clear.
            Err(FreeSpaceError::StartInCollision | FreeSpaceError::GoalInCollision)
                if self.state.padding_m > 0.0 =>
            {
                self.exact_free_space = true;
                let retried = match self.set_state(subtask, segment) {
                    Ok(()) => Ok(self.search(goal, goal_branch, upright, rng)),
                    Err(f) => Err(f),
                };
                self.exact_free_space = false;
                self.set_state(subtask, segment)?;
                retried?
            }
            r => r,
        };
        match result {
            Ok(p) => {
                self.push(subtask, kind, p.waypoints, gripper, None);
                Ok(())
            }
            Err(FreeSpaceError::Oracle(e)) => Err(self.fault(subtask, segment, e)),
            Err(e) => Err(fail(subtask, segment, e.reason())),
        }
    }

    /// RRT-Connect from the current configuration to `goal` under the applied state (see
    /// [`Planner::transit_constrained`]), its checks and time added to the planner's.
    fn search(
        &mut self,
        goal: &ArmQ,
        goal_branch: &[ArmQ],
        upright: Option<(Isometry3<f64>, f64)>,
        rng: &mut ChaCha8Rng,
    ) -> Result<freespace::FreePath, FreeSpaceError<B::Error>> {
        let t = Instant::now();
        let params = self.options.free_space;
        let start = self.q;
        // The sampling box, widened to hold the ends (a start clamped onto a limit stays plannable).
        let bounds = JointBox {
            lower: std::array::from_fn(|i| self.bounds.lower[i].min(start[i]).min(goal[i])),
            upper: std::array::from_fn(|i| self.bounds.upper[i].max(start[i]).max(goal[i])),
        };
        let mut oracle = Oracle {
            backend: &mut *self.backend,
            checks: 0,
            collision_s: 0.0,
            kinematics_s: 0.0,
            upright,
        };
        let result = if upright.is_some() {
            freespace::plan_constrained(&start, goal, &bounds, &mut oracle, rng, &params)
        } else {
            freespace::plan_seeded(
                &start,
                goal,
                goal_branch,
                &bounds,
                &mut oracle,
                rng,
                &params,
            )
        };
        let (checks, coll, kin) = (oracle.checks, oracle.collision_s, oracle.kinematics_s);
        self.checks += checks;
        *self.time_s.entry("collision".into()).or_default() += coll;
        *self.time_s.entry("ik".into()).or_default() += kin;
        *self.time_s.entry("free_space".into()).or_default() +=
            t.elapsed().as_secs_f64() - coll - kin;
        result
    }

    fn upright_ok(
        &mut self,
        subtask: &str,
        path: &[ArmQ],
        tcp_from_object: &Isometry3<f64>,
        tol: f64,
    ) -> Result<bool, PlanFailure> {
        let mut qs = Vec::new();
        for w in path.windows(2) {
            qs.extend(freespace::interpolate(&w[0], &w[1], UPRIGHT_STEP_M));
        }
        self.keeps_upright(subtask, "transfer", &qs, tcp_from_object, tol)
    }

    /// Whether the object carried at `tcp_from_object` stays within `tol` of upright at every
    /// configuration of `qs` (true for none); the FK time counts as `ik`.
    fn keeps_upright(
        &mut self,
        subtask: &str,
        segment: &'static str,
        qs: &[ArmQ],
        tcp_from_object: &Isometry3<f64>,
        tol: f64,
    ) -> Result<bool, PlanFailure> {
        if qs.is_empty() {
            return Ok(true);
        }
        let t = Instant::now();
        let poses = self
            .backend
            .tcp(qs)
            .map_err(|e| self.fault(subtask, segment, e))?;
        self.add_time("ik", t);
        Ok(upright_all(&poses, tcp_from_object, tol))
    }

    /// Follows Cartesian transfer targets with the object attached; the path (not committed) or `None`
    /// when IK, the orientation condition or a collision rules this route out (another may still work).
    fn transfer_route(
        &mut self,
        sub: &str,
        targets: &[Isometry3<f64>],
        tcp_from_object: &Isometry3<f64>,
        upright_tolerance_rad: Option<f64>,
    ) -> Result<Option<Vec<ArmQ>>, PlanFailure> {
        let path = match self.follow(sub, "transfer", targets) {
            Ok(path) => path,
            Err(f) if faulty(&f) => return Err(f),
            Err(_) => return Ok(None),
        };
        if let Some(t) = upright_tolerance_rad {
            if !self.upright_ok(sub, &path, tcp_from_object, t)? {
                return Ok(None);
            }
        }
        if !self.path_free(sub, "transfer", &path, None)? {
            return Ok(None);
        }
        Ok(Some(path))
    }

    /// The place descent from `q` (at the pre-place pose) to `place` by sequential IK, checked under the
    /// place state (the object's supports may touch it); the planner's state and configuration are
    /// restored. `Ok(Err)`: `place:ik`, `place:ik_discontinuity` or `place:collision`.
    fn place_from(
        &mut self,
        sub: &str,
        q: &ArmQ,
        place: &Isometry3<f64>,
        support: &[String],
        withdraw_m: f64,
    ) -> Result<Result<Vec<ArmQ>, PlanFailure>, PlanFailure> {
        let (q0, state) = (self.q, self.state.clone());
        self.q = *q;
        self.state.touching = support.to_vec();
        self.set_state(sub, "place")?;
        let mut r = self.route(sub, "place", &[*place]);
        if let Some(q_place) = r.as_ref().ok().and_then(|d| d.last().copied()) {
            if !self.withdrawal_solves(sub, &q_place, place, withdraw_m)? {
                r = Err(fail(sub, "withdraw", "ik"));
            }
        }
        self.q = q0;
        self.state = state;
        self.set_state(sub, "transfer")?;
        match r {
            Err(f) if faulty(&f) => Err(f),
            r => Ok(r),
        }
    }

    /// Place descents found from the place pose: its collision-free IK solutions (under the place state,
    /// the supports touching), and from each of the first [`PLACE_FIRST_GOALS`] the Cartesian climb to
    /// `preplace`, reversed; `(pre-place configuration, descent)` pairs. The planner's state and
    /// configuration are restored.
    fn descents_to(
        &mut self,
        sub: &str,
        place: &Isometry3<f64>,
        preplace: &Isometry3<f64>,
        support: &[String],
        withdraw_m: f64,
    ) -> Result<Vec<(ArmQ, Vec<ArmQ>)>, PlanFailure> {
        let (q0, state) = (self.q, self.state.clone());
        self.state.touching = support.to_vec();
        self.set_state(sub, "place")?;
        let places = match self.goal_qs(sub, "place", place) {
            Ok(qs) => qs,
            Err(f) if faulty(&f) => return Err(f),
            Err(_) => Vec::new(),
        };
        let mut out = Vec::new();
        for q_place in places.into_iter().take(PLACE_FIRST_GOALS) {
            if !self.withdrawal_solves(sub, &q_place, place, withdraw_m)? {
                continue;
            }
            self.q = q_place;
            match self.route(sub, "place", &[*preplace]) {
                Ok(mut climb) => {
                    climb.reverse();
                    if let Some(q_pre) = climb.first().copied() {
                        out.push((q_pre, climb));
                    }
                }
                Err(f) if faulty(&f) => return Err(f),
                Err(_) => {}
            }
        }
        self.q = q0;
        self.state = state;
        self.set_state(sub, "transfer")?;
        Ok(out)
    }

    /// Whether the withdrawal after a release at `place` (configuration `q_place`) solves: sequential IK
    /// along the approach axis `withdraw_m` back, or, for a grasp that is not from the side, straight up
    /// (the two withdrawals the release tries). Kinematics only: its collisions are checked under the
    /// release state once the descent is chosen, but a place configuration whose withdrawal leaves the
    /// arm's reach (another IK branch of the same pose does not) is rejected here, where another one can
    /// still be chosen.
    fn withdrawal_solves(
        &mut self,
        sub: &str,
        q_place: &ArmQ,
        place: &Isometry3<f64>,
        withdraw_m: f64,
    ) -> Result<bool, PlanFailure> {
        let (step_m, step_rad) = (
            self.options.cartesian_step_m,
            self.options.cartesian_step_rad,
        );
        let back = cartesian_line(place, &backed_off(place, withdraw_m), step_m, step_rad);
        if self.chain(sub, "withdraw", &back, q_place)?.is_ok() {
            return Ok(true);
        }
        let approach = place.rotation * Vector3::z();
        if -approach.z < SIDE_APPROACH_MAX_Z {
            return Ok(false);
        }
        let up = cartesian_line(place, &lifted(place, withdraw_m), step_m, step_rad);
        Ok(self.chain(sub, "withdraw", &up, q_place)?.is_ok())
    }

    /// Follows Cartesian poses from the current TCP pose (each leg interpolated) and checks the path;
    /// returns it without committing it. Errors: `ik`, `ik_discontinuity`, `collision` or a fault.
    fn route(
        &mut self,
        subtask: &str,
        segment: &'static str,
        legs: &[Isometry3<f64>],
    ) -> Result<Vec<ArmQ>, PlanFailure> {
        let t = Instant::now();
        let start = self
            .backend
            .tcp(&[self.q])
            .map_err(|e| self.fault(subtask, segment, e))?;
        self.add_time("ik", t);
        let Some(mut from) = start.first().copied() else {
            return Err(fail(subtask, segment, "fk"));
        };
        let mut targets = Vec::new();
        for leg in legs {
            targets.extend(cartesian_line(
                &from,
                leg,
                self.options.cartesian_step_m,
                self.options.cartesian_step_rad,
            ));
            from = *leg;
        }
        let path = self.follow(subtask, segment, &targets)?;
        if !self.path_free(subtask, segment, &path, None)? {
            return Err(self.collision(subtask, segment));
        }
        Ok(path)
    }

    /// Lifts the grasped object `lift_m` straight up; when that is blocked or out of reach and the grasp
    /// approaches from the side (an overhang above the object), raises it just off its support, slides it
    /// out against the approach direction, then lifts. Returns the TCP pose at the end of the lift.
    fn lift(
        &mut self,
        sub: &str,
        grasp: &Isometry3<f64>,
        lift_m: f64,
        gripper: GripperCommand,
    ) -> Result<Isometry3<f64>, PlanFailure> {
        let straight = lifted(grasp, lift_m);
        let first = match self.route(sub, "lift", &[straight]) {
            Ok(path) if self.clear_of_supports(sub, &path)? => {
                self.push(sub, SegmentKind::Lift, path, gripper, None);
                return Ok(straight);
            }
            Ok(_) => self.collision(sub, "lift"),
            Err(f) if faulty(&f) => return Err(f),
            Err(f) => f,
        };
        let approach = grasp.rotation * Vector3::z();
        let Some(back) = Vector3::new(-approach.x, -approach.y, 0.0).try_normalize(1e-9) else {
            return Err(first);
        };
        if approach.z.abs() > SIDE_APPROACH_MAX_Z {
            return Err(first);
        }
        let off = lifted(grasp, LIFT_OFF_SUPPORT_M);
        // Slide directions: straight back, then sideways (an object deep under an overhang, grasped from
        // the robot's side, cannot come back toward the base), then back and sideways.
        let side = Vector3::new(-back.y, back.x, 0.0);
        let diagonal = |s: f64| (back + side * s).normalize();
        let slides: Vec<Vector3<f64>> = EXTRACT_M
            .iter()
            .map(|d| back * *d)
            .chain(EXTRACT_M.iter().flat_map(|d| [side * *d, -side * *d]))
            .chain(
                EXTRACT_M
                    .iter()
                    .flat_map(|d| [diagonal(1.0) * *d, diagonal(-1.0) * *d]),
            )
            .collect();
        for slide in slides {
            let out = Isometry3::from_parts(
                Translation3::from(off.translation.vector + slide),
                off.rotation,
            );
            let up = lifted(&out, lift_m - LIFT_OFF_SUPPORT_M);
            match self.route(sub, "lift", &[off, out, up]) {
                Ok(path) if self.clear_of_supports(sub, &path)? => {
                    self.push(sub, SegmentKind::Lift, path, gripper, None);
                    return Ok(up);
                }
                Ok(_) => {}
                Err(f) if faulty(&f) => return Err(f),
                Err(_) => {}
            }
        }
        Err(first)
    }

    /// Whether a lift's last configuration is free with no support allowed to touch (the transfer's
    /// state: a lift that ends within the touching depth of an overhang would leave the transfer no
    /// collision-free start). The state is restored.
    fn clear_of_supports(&mut self, sub: &str, path: &[ArmQ]) -> Result<bool, PlanFailure> {
        let Some(end) = path.last().copied() else {
            return Ok(true);
        };
        if self.state.touching.is_empty() {
            return Ok(true);
        }
        let touching = std::mem::take(&mut self.state.touching);
        self.set_state(sub, "lift")?;
        let t = Instant::now();
        let free = self.backend.free(&[end]);
        self.add_time("collision", t);
        self.checks += 1;
        self.state.touching = touching;
        let free = free.map_err(|e| self.fault(sub, "lift", e))?;
        self.set_state(sub, "lift")?;
        if free.first() == Some(&false) {
            self.last_collision = Some(end);
            return Ok(false);
        }
        Ok(true)
    }

    /// Plans a transport with its sampled grasp, then with each grasp of its goal set in turn (the
    /// planner's state restored between tries) until one plans completely; when none does, the failure of
    /// the try that got furthest (most segments planned) is reported.
    fn transport_goal_set(
        &mut self,
        step: &TransportStep,
        rng: &mut ChaCha8Rng,
    ) -> Result<(), PlanFailure> {
        let (q, n, state) = (self.q, self.segments.len(), self.state.clone());
        let mut first = None;
        // Each grasp, then the same grasp turned half a turn about the approach axis (the fingers
        // swapped: the same contacts for a symmetric parallel gripper, but another wrist roll, which
        // is often what reaches a placement at the edge of the workspace).
        let options: Vec<GraspOption> = std::iter::once(GraspOption {
            object_from_gripper: step.object_from_gripper,
            grasp_width_m: step.grasp_width_m,
        })
        .chain(step.alternative_grasps.iter().copied())
        .flat_map(|g| [g, flipped(&g)])
        .collect();
        let clearance = self.options.place_clearance_m;
        let place_of = |g: &GraspOption| {
            lifted(
                &(step.world_from_object_goal * g.object_from_gripper),
                clearance,
            )
        };
        for (k, option) in options.iter().enumerate() {
            // After the sampled grasp, a grasp is tried only if its grasp and place poses both have an
            // IK solution: an unreachable placement would otherwise fail only after the transfer.
            if k > 0 {
                let grasp = step.world_from_object_start * option.object_from_gripper;
                if !self.reachable(&step.subtask, "grasp", &grasp)?
                    || !self.reachable(&step.subtask, "place", &place_of(option))?
                {
                    if first.is_none() {
                        first = Some((0, fail(&step.subtask, "place", "ik")));
                    }
                    continue;
                }
            }
            let mut tried = step.clone();
            tried.object_from_gripper = option.object_from_gripper;
            tried.grasp_width_m = option.grasp_width_m;
            match self.transport(&tried, rng) {
                Ok(()) => return Ok(()),
                Err(f) if faulty(&f) => return Err(f),
                Err(f) => {
                    // Keep the failure of the try that got furthest (most segments planned).
                    let depth = self.segments.len() - n;
                    if first.as_ref().is_none_or(|(d, _)| depth > *d) {
                        first = Some((depth, f));
                    }
                    self.q = q;
                    self.segments.truncate(n);
                    self.state = state.clone();
                }
            }
        }
        Err(first
            .map(|(_, f)| f)
            .unwrap_or_else(|| fail(&step.subtask, "grasp", "no_grasp")))
    }

    fn transport(&mut self, step: &TransportStep, rng: &mut ChaCha8Rng) -> Result<(), PlanFailure> {
        let sub = step.subtask.as_str();
        let o = &self.options;
        let (pregrasp_m, clearance) = (o.pregrasp_m, o.place_clearance_m);
        let grasp = step.world_from_object_start * step.object_from_gripper;
        let pregrasp = backed_off(&grasp, pregrasp_m);
        let open = GripperCommand::Open;
        let width = (step.grasp_width_m - 0.01).max(0.0);
        let closed = GripperCommand::Width { width_m: width };
        // Transit to the pre-grasp.
        self.state.fingers_m = FINGERS_OPEN_M;
        self.state.attached = None;
        self.state.allowed = vec![];
        self.set_state(sub, "transit")?;
        // The pre-grasp at the configured retreat, else closer (at the edge of the workspace the full
        // retreat can be out of reach or blocked while a shorter one is not).
        let mut q_pre = self.goal_q(sub, "pregrasp", &pregrasp);
        for shorter in PREGRASP_FALLBACK_M {
            if q_pre.is_ok() || shorter >= pregrasp_m || is_fault(&q_pre) {
                continue;
            }
            if let Ok(q) = self.goal_q(sub, "pregrasp", &backed_off(&grasp, shorter)) {
                q_pre = Ok(q);
            }
        }
        let q_pre = q_pre?;
        // The rest of the transport (approach, close, lift, transfer, place, release, withdraw) is planned
        // from the pre-grasp first: it fails more often and costs less than a search; the transit to the
        // pre-grasp is planned last and inserted before it.
        let (start_q, transit_at) = (self.q, self.segments.len());
        self.q = q_pre;
        // Approach: the fingers may touch the object.
        self.state.allowed = vec![step.object.clone()];
        self.set_state(sub, "grasp")?;
        self.cartesian(sub, "grasp", SegmentKind::Grasp, &grasp, open)?;
        self.hold(sub, GripperCommand::Close);
        // Attach: the object moves with the hand; its supports may touch it while lifting.
        let hand_from_tcp = Isometry3::translation(0.0, 0.0, HAND_TO_TCP_M);
        let tcp_from_object = step.object_from_gripper.inverse();
        self.state.fingers_m = (step.grasp_width_m / 2.0).clamp(0.0, FINGERS_OPEN_M);
        self.state.attached = Some((step.object.clone(), hand_from_tcp * tcp_from_object));
        self.state.allowed = vec![];
        self.state.touching = step.support.clone();
        self.set_state(sub, "lift")?;
        let lift = self.lift(sub, &grasp, step.lift_m, closed)?;
        // The transit from the start to the pre-grasp is planned last, under the state before the pick.
        let transit_state = WorldState {
            fingers_m: FINGERS_OPEN_M,
            attached: None,
            allowed: vec![],
            touching: vec![],
            ..self.state.clone()
        };
        // Transfer without supports touching.
        self.state.touching = vec![];
        self.set_state(sub, "transfer")?;
        let place = lifted(
            &(step.world_from_object_goal * step.object_from_gripper),
            clearance,
        );
        let preplace = lifted(&place, step.lift_m);
        let mut targets: Vec<Isometry3<f64>> = Vec::new();
        let mut from = lift;
        for w in &step.world_from_object_waypoints {
            let tcp = w * step.object_from_gripper;
            targets.extend(cartesian_line(&from, &tcp, 0.02, 0.1));
            from = tcp;
        }
        targets.extend(cartesian_line(&from, &preplace, 0.02, 0.1));
        let tol = step.upright_tolerance_rad;
        // Routes, in order: the reference waypoints; up, over and down (raise to a safe height, move
        // above the pre-place pose, descend), then the same lower (near the edge of the workspace a high
        // route is out of reach), then the straight line. A route counts only when the place descent
        // from its end solves and is free too (it follows the transfer and is otherwise the first
        // segment to fail).
        let mut routes = vec![targets];
        for raise in TRANSFER_RAISES_M {
            let safe_z = lift.translation.z.max(preplace.translation.z) + raise;
            let up = Isometry3::from_parts(
                Translation3::new(lift.translation.x, lift.translation.y, safe_z),
                lift.rotation,
            );
            let over = Isometry3::from_parts(
                Translation3::new(preplace.translation.x, preplace.translation.y, safe_z),
                preplace.rotation,
            );
            let mut targets = cartesian_line(&lift, &up, 0.02, 0.1);
            targets.extend(cartesian_line(&up, &over, 0.02, 0.1));
            targets.extend(cartesian_line(&over, &preplace, 0.02, 0.1));
            routes.push(targets);
        }
        let mut place_failure: Option<PlanFailure> = None;
        let mut chosen: Option<(Vec<ArmQ>, Vec<ArmQ>)> = None;
        for targets in &routes {
            let Some(path) = self.transfer_route(sub, targets, &tcp_from_object, tol)? else {
                continue;
            };
            let Some(end) = path.last().copied() else {
                continue;
            };
            match self.place_from(sub, &end, &place, &step.support, step.withdraw_m)? {
                Ok(descent) => {
                    chosen = Some((path, descent));
                    break;
                }
                Err(f) => place_failure = Some(f),
            }
        }
        if chosen.is_none() {
            // The pre-place IK solutions whose place descent works, closest first: a joint-space line to
            // one of them if it keeps the orientation condition and is free, else RRT-Connect (on the
            // upright manifold when the object must stay upright) to the closest.
            let mut goals = Vec::new();
            let preplace_qs = match self.goal_qs(sub, "transfer", &preplace) {
                Ok(qs) => qs,
                Err(f) if faulty(&f) => return Err(f),
                Err(f) => {
                    place_failure = Some(f);
                    Vec::new()
                }
            };
            for q_goal in preplace_qs {
                match self.place_from(sub, &q_goal, &place, &step.support, step.withdraw_m)? {
                    Ok(descent) => goals.push((q_goal, descent)),
                    Err(f) => place_failure = Some(f),
                }
            }
            if goals.is_empty() {
                // Goal first: the place pose solved directly (it is the harder one to reach: lower, and
                // the object's support below the hand), and the descent found by climbing from it to
                // the pre-place pose.
                for (q_goal, descent) in
                    self.descents_to(sub, &place, &preplace, &step.support, step.withdraw_m)?
                {
                    goals.push((q_goal, descent));
                }
            }
            if goals.is_empty() {
                return Err(place_failure.unwrap_or_else(|| fail(sub, "place", "ik")));
            }
            for (q_goal, descent) in goals.iter().take(JOINT_LINE_GOALS) {
                let path = vec![self.q, *q_goal];
                let upright = match tol {
                    Some(t) => self.upright_ok(sub, &path, &tcp_from_object, t)?,
                    None => true,
                };
                if upright && self.path_free(sub, "transfer", &path, None)? {
                    chosen = Some((path, descent.clone()));
                    break;
                }
            }
            if chosen.is_none() {
                let Some((q_goal, descent)) = goals.first().cloned() else {
                    return Err(fail(sub, "place", "ik"));
                };
                let upright = tol.map(|t| (tcp_from_object, t));
                self.transit_constrained(
                    sub,
                    "transfer",
                    SegmentKind::Transfer,
                    &q_goal,
                    &[],
                    closed,
                    upright,
                    rng,
                )?;
                let Some(seg) = self.segments.pop() else {
                    return Err(fail(sub, "transfer", "no_path"));
                };
                // The independent check of the planned transfer.
                if let Some(t) = tol {
                    if !self.upright_ok(sub, &seg.path, &tcp_from_object, t)? {
                        return Err(fail(sub, "transfer", "orientation"));
                    }
                }
                chosen = Some((seg.path, descent));
            }
        }
        let Some((transfer, descent)) = chosen else {
            return Err(fail(sub, "transfer", "no_path"));
        };
        self.push(sub, SegmentKind::Transfer, transfer, closed, None);
        if let Some(seg) = self.segments.last_mut() {
            seg.upright = tol.map(|t| (tcp_from_object, t));
        }
        // Place onto the support (the descent was checked under this state).
        self.state.touching = step.support.clone();
        self.set_state(sub, "place")?;
        self.push(sub, SegmentKind::Place, descent, closed, None);
        // Release: the object stays at its goal; the fingers open fully, or (a finger beside a wall, as
        // a cup placed close to a drawer's side) only as far as is free; then withdraw along the
        // approach axis.
        let place_state = self.state.clone();
        self.state.attached = None;
        self.state
            .poses
            .insert(step.object.clone(), step.world_from_object_goal);
        self.state.touching = vec![];
        self.state.allowed = vec![step.object.clone()];
        let fingers = self.release_fingers(sub, step.grasp_width_m)?;
        let open = if fingers >= FINGERS_OPEN_M {
            GripperCommand::Open
        } else {
            GripperCommand::Width {
                width_m: 2.0 * fingers,
            }
        };
        let release_state = std::mem::replace(&mut self.state, place_state);
        self.hold(sub, open);
        self.state = release_state;
        self.set_state(sub, "withdraw")?;
        // Along the approach axis; for a tilted top-down grasp, straight up when that is blocked.
        let withdraw = backed_off(&place, step.withdraw_m);
        let path = match self.route(sub, "withdraw", &[withdraw]) {
            Ok(path) => path,
            Err(f) if faulty(&f) => return Err(f),
            Err(f) => {
                let approach = place.rotation * Vector3::z();
                if -approach.z < SIDE_APPROACH_MAX_Z {
                    return Err(f);
                }
                self.route(sub, "withdraw", &[lifted(&place, step.withdraw_m)])
                    .map_err(|g| if faulty(&g) { g } else { f })?
            }
        };
        self.push(sub, SegmentKind::Withdraw, path, open, None);
        self.state.allowed = vec![];
        // Now the transit from the start to the pre-grasp, inserted before the approach.
        let (end_q, end_state) = (self.q, std::mem::replace(&mut self.state, transit_state));
        self.set_state(sub, "transit")?;
        self.q = start_q;
        let transit = self.transit_via_retreat(sub, &pregrasp, &q_pre, GripperCommand::Open, rng);
        self.q = end_q;
        self.state = end_state;
        transit?;
        if let Some(seg) = self.segments.pop() {
            self.segments.insert(transit_at, seg);
        }
        Ok(())
    }

    /// The finger opening (m per finger) to release at, under the release state at the current
    /// configuration: fully open when that is free, else the widest of [`RELEASE_CLEARANCES_M`] beyond the
    /// grasp that is (fully open when none is: the withdrawal then reports the collision). Leaves the
    /// opening in the state.
    fn release_fingers(&mut self, sub: &str, grasp_width_m: f64) -> Result<f64, PlanFailure> {
        let options = std::iter::once(FINGERS_OPEN_M).chain(
            RELEASE_CLEARANCES_M
                .iter()
                .map(|c| grasp_width_m / 2.0 + c)
                .filter(|f| *f < FINGERS_OPEN_M),
        );
        for fingers in options {
            self.state.fingers_m = fingers;
            self.set_state(sub, "withdraw")?;
            let t = Instant::now();
            let free = self
                .backend
                .free(&[self.q])
                .map_err(|e| self.fault(sub, "withdraw", e))?;
            self.add_time("collision", t);
            self.checks += 1;
            if free.first().copied().unwrap_or(false) {
                return Ok(fingers);
            }
        }
        self.state.fingers_m = FINGERS_OPEN_M;
        Ok(FINGERS_OPEN_M)
    }

    /// Moves the riding objects' poses with the part, whose motion is that of the TCP rigidly attached
    /// to it, from `start` to `end`.
    fn move_riding(&mut self, riding: &[String], start: &Isometry3<f64>, end: &Isometry3<f64>) {
        let motion = end * start.inverse();
        for object in riding {
            if let Some(pose) = self.state.poses.get_mut(object) {
                *pose = motion * *pose;
            }
        }
    }

    /// Sequential IK along `targets` from `from`; the configurations (without `from`) when every
    /// target is solved and no joint jumps more than `max_ik_jump_rad`, else the failure reason.
    fn chain(
        &mut self,
        subtask: &str,
        segment: &'static str,
        targets: &[Isometry3<f64>],
        from: &ArmQ,
    ) -> Result<Result<Vec<ArmQ>, &'static str>, PlanFailure> {
        if targets.is_empty() {
            return Ok(Ok(Vec::new()));
        }
        let t = Instant::now();
        let sols = self
            .backend
            .ik_sequence(targets, from)
            .map_err(|e| self.fault(subtask, segment, e))?;
        self.add_time("ik", t);
        let mut prev = *from;
        let mut out = Vec::with_capacity(sols.len());
        for (q, ok) in sols {
            if !ok {
                return Ok(Err("ik"));
            }
            let jump = (0..7).map(|i| (q[i] - prev[i]).abs()).fold(0.0, f64::max);
            if jump > self.options.max_ik_jump_rad {
                return Ok(Err("ik_discontinuity"));
            }
            out.push(q);
            prev = q;
        }
        Ok(Ok(out))
    }

    /// Distinct IK solutions of `target` (at most `count`, the closest to the current configuration
    /// first), from the current configuration, [`HOME`] and random seeds.
    fn anchors(
        &mut self,
        subtask: &str,
        segment: &'static str,
        target: &Isometry3<f64>,
        count: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<ArmQ>, PlanFailure> {
        use rand::Rng;
        let mut seeds = vec![self.q, HOME];
        for _ in 0..ANCHOR_RANDOM_SEEDS {
            seeds.push(std::array::from_fn(|i| {
                rng.random_range(self.bounds.lower[i]..=self.bounds.upper[i])
            }));
        }
        let t = Instant::now();
        let sols = self
            .backend
            .ik_seeds(target, &seeds)
            .map_err(|e| self.fault(subtask, segment, e))?;
        self.add_time("ik", t);
        let q0 = self.q;
        let dist = |q: &ArmQ| (0..7).map(|i| (q[i] - q0[i]).powi(2)).sum::<f64>();
        let mut solved: Vec<ArmQ> = sols.into_iter().filter(|s| s.1).map(|s| s.0).collect();
        solved.sort_by(|a, b| dist(a).total_cmp(&dist(b)));
        let mut out: Vec<ArmQ> = Vec::new();
        for q in solved {
            let distinct = out
                .iter()
                .all(|p| (0..7).any(|i| (p[i] - q[i]).abs() > ANCHOR_DISTINCT_RAD));
            if distinct && out.len() < count {
                out.push(q);
            }
        }
        Ok(out)
    }

    /// Plans an articulation: for the nominal grip and then each of the step's contact alternatives, IK
    /// anchors at the contact (followed forward along the path) and at the path's end (followed
    /// backward) give candidate interaction paths; the first whose approach, interaction and withdrawal
    /// all solve, are collision-free and whose pre-contact pose is reachable in free space is kept.
    /// The reported failure is that of the grip that got furthest.
    ///
    /// `riding`: objects placed on the articulated entity earlier in the plan. They move with the part,
    /// rigidly with the gripper during the interaction, so they are checked at the contact (with the
    /// approach) and may touch during the interaction; afterwards their poses follow the part's motion.
    fn articulate(
        &mut self,
        step: &ArticulateStep,
        riding: &[String],
        rng: &mut ChaCha8Rng,
    ) -> Result<(), PlanFailure> {
        let sub = step.subtask.as_str();
        if step.gripper_path.is_empty() {
            return Err(fail(sub, "approach", "empty_gripper_path"));
        }
        let mut grips = vec![UnitQuaternion::identity()];
        grips.extend(step.contact_alternatives.iter().copied());
        let mut budget = ArticulationBudget {
            grips: MAX_ARTICULATION_GRIPS,
            transits: MAX_ARTICULATION_TRANSITS,
        };
        let mut best: Option<(u8, PlanFailure)> = None;
        for grip in grips {
            if budget.grips == 0 || budget.transits == 0 {
                break;
            }
            budget.grips -= 1;
            let poses: Vec<(f64, Isometry3<f64>)> = step
                .gripper_path
                .iter()
                .map(|(v, p)| (*v, p * grip))
                .collect();
            match self.articulate_grip(step, &poses, riding, &mut budget, rng)? {
                Ok(()) => return Ok(()),
                Err((depth, f)) => {
                    if best.as_ref().is_none_or(|(d, _)| depth > *d) {
                        best = Some((depth, f));
                    }
                }
            }
        }
        Err(best.map_or_else(|| fail(sub, "approach", "ik"), |(_, f)| f))
    }

    /// One grip of [`Planner::articulate`]: `Ok(Err((depth, failure)))` when this grip does not work
    /// (depth orders how far it got), `Err` for a fault.
    #[allow(clippy::type_complexity)]
    fn articulate_grip(
        &mut self,
        step: &ArticulateStep,
        poses: &[(f64, Isometry3<f64>)],
        riding: &[String],
        budget: &mut ArticulationBudget,
        rng: &mut ChaCha8Rng,
    ) -> Result<Result<(), (u8, PlanFailure)>, PlanFailure> {
        let sub = step.subtask.as_str();
        let joint = format!("{}/{}", step.entity, step.joint);
        let Some((_, contact)) = poses.first().copied() else {
            return Ok(Err((0, fail(sub, "approach", "empty_gripper_path"))));
        };
        let grasped = step.mode == ArticulationMode::Grasped;
        // Fingers around the handle (or shut for a push) during the interaction; a grasp approaches with
        // them opened by a clearance on each side, closes, and keeps squeezing (a width command narrower
        // than the handle keeps the force grasp on) until it opens after the interaction.
        let fingers = step.fingers_m.clamp(0.0, FINGERS_OPEN_M);
        let approach_fingers = if grasped {
            (fingers + HANDLE_CLEARANCE_M).min(FINGERS_OPEN_M)
        } else {
            fingers
        };
        let grip = GripperCommand::Width {
            width_m: 2.0 * approach_fingers,
        };
        let kind = if grasped {
            SegmentKind::Articulate
        } else {
            SegmentKind::Push
        };
        let segment: &'static str = if grasped { "articulate" } else { "push" };
        let held = if grasped {
            GripperCommand::Width { width_m: 0.0 }
        } else {
            grip
        };
        // The gripper path, finely interpolated, with the joint value interpolated alongside.
        let mut targets = Vec::new();
        let mut values = vec![step.joint_start];
        let mut prev = (step.joint_start, contact);
        for &(v, pose) in poses.iter().skip(1) {
            let line = cartesian_line(
                &prev.1,
                &pose,
                self.options.cartesian_step_m,
                self.options.cartesian_step_rad,
            );
            let n = line.len() as f64;
            for (k, p) in line.into_iter().enumerate() {
                targets.push(p);
                values.push(prev.0 + (v - prev.0) * (k as f64 + 1.0) / n);
            }
            prev = (v, pose);
        }
        let end = targets.last().copied().unwrap_or(contact);
        let (step_m, step_rad) = (
            self.options.cartesian_step_m,
            self.options.cartesian_step_rad,
        );
        let pre = backed_off(&contact, step.approach_m);
        let to_pre = cartesian_line(&contact, &pre, step_m, step_rad);
        let after = backed_off(&end, step.withdraw_m);
        let to_after = cartesian_line(&end, &after, step_m, step_rad);
        // Candidate interaction paths: forward from contact anchors, backward from end anchors.
        let mut backward_targets: Vec<Isometry3<f64>> =
            targets.iter().rev().skip(1).copied().collect();
        backward_targets.push(contact);
        let forward = self.anchors(sub, "approach", &contact, ANCHORS_PER_END, rng)?;
        let backward = if targets.is_empty() {
            Vec::new()
        } else {
            self.anchors(sub, segment, &end, ANCHORS_PER_END, rng)?
        };
        if forward.is_empty() && backward.is_empty() {
            return Ok(Err((0, fail(sub, "approach", "ik"))));
        }
        let mut order: Vec<(bool, ArmQ)> = Vec::new();
        for k in 0..forward.len().max(backward.len()) {
            if let Some(q) = forward.get(k) {
                order.push((true, *q));
            }
            if let Some(q) = backward.get(k) {
                order.push((false, *q));
            }
        }
        let mut best: Option<(u8, PlanFailure)> = None;
        let note = |best: &mut Option<(u8, PlanFailure)>, depth: u8, f: PlanFailure| {
            if best.as_ref().is_none_or(|(d, _)| depth > *d) {
                *best = Some((depth, f));
            }
        };
        for (is_forward, anchor) in order {
            let interaction = if is_forward {
                match self.chain(sub, segment, &targets, &anchor)? {
                    Ok(qs) => std::iter::once(anchor).chain(qs).collect::<Vec<_>>(),
                    Err(r) => {
                        note(&mut best, 1, fail(sub, segment, r));
                        continue;
                    }
                }
            } else {
                match self.chain(sub, segment, &backward_targets, &anchor)? {
                    Ok(qs) => {
                        let mut path: Vec<ArmQ> = std::iter::once(anchor).chain(qs).collect();
                        path.reverse();
                        path
                    }
                    Err(r) => {
                        note(&mut best, 1, fail(sub, segment, r));
                        continue;
                    }
                }
            };
            let (Some(q_contact), Some(q_end)) =
                (interaction.first().copied(), interaction.last().copied())
            else {
                continue;
            };
            let approach = match self.chain(sub, "approach", &to_pre, &q_contact)? {
                Ok(qs) => {
                    let mut path: Vec<ArmQ> = qs.into_iter().rev().collect();
                    path.push(q_contact);
                    path
                }
                Err(r) => {
                    note(&mut best, 2, fail(sub, "approach", r));
                    continue;
                }
            };
            let withdraw = match self.chain(sub, "withdraw", &to_after, &q_end)? {
                Ok(qs) => std::iter::once(q_end).chain(qs).collect::<Vec<_>>(),
                Err(r) => {
                    note(&mut best, 3, fail(sub, "withdraw", r));
                    continue;
                }
            };
            // Collisions: the approach and the interaction with the contact allowed, the joint moving along
            // the interaction; the withdrawal with the joint at its goal.
            self.state.attached = None;
            self.state.fingers_m = approach_fingers;
            self.state.allowed = step.allowed_contacts.clone();
            self.state.joints.insert(joint.clone(), step.joint_start);
            self.set_state(sub, "approach")?;
            if !self.path_free(sub, "approach", &approach, None)? {
                note(&mut best, 4, self.collision(sub, "approach"));
                continue;
            }
            self.state.fingers_m = fingers;
            self.state.allowed.extend(riding.iter().cloned());
            self.set_state(sub, segment)?;
            if !self.path_free(sub, segment, &interaction, Some((&joint, &values)))? {
                note(&mut best, 5, self.collision(sub, segment));
                continue;
            }
            self.state.allowed = step.allowed_contacts.clone();
            let poses_before = self.state.poses.clone();
            self.move_riding(riding, &contact, &end);
            self.state.joints.insert(joint.clone(), step.joint_goal);
            if grasped {
                self.state.fingers_m = FINGERS_OPEN_M;
            }
            self.set_state(sub, "withdraw")?;
            let withdraw_free = self.path_free(sub, "withdraw", &withdraw, None)?;
            self.state.poses = poses_before;
            if !withdraw_free {
                note(&mut best, 6, self.collision(sub, "withdraw"));
                continue;
            }
            // Free space to the pre-contact configuration.
            let Some(q_pre) = approach.first().copied() else {
                continue;
            };
            self.state.fingers_m = approach_fingers;
            self.state.allowed = vec![];
            self.state.joints.insert(joint.clone(), step.joint_start);
            self.set_state(sub, "transit")?;
            budget.transits = budget.transits.saturating_sub(1);
            let before = self.segments.len();
            if let Err(f) = self.transit(sub, "transit", SegmentKind::Transit, &q_pre, grip, rng) {
                if f.reason == INTERRUPTED || f.reason == "backend_fault" {
                    return Err(f);
                }
                self.segments.truncate(before);
                note(&mut best, 7, f);
                if budget.transits == 0 {
                    break;
                }
                continue;
            }
            self.push(sub, SegmentKind::Approach, approach, grip, None);
            if grasped {
                self.hold(sub, GripperCommand::Close);
            }
            self.push(sub, kind, interaction, held, Some((joint.clone(), values)));
            self.move_riding(riding, &contact, &end);
            self.state.joints.insert(joint.clone(), step.joint_goal);
            if grasped {
                self.hold(sub, GripperCommand::Open);
                self.state.fingers_m = FINGERS_OPEN_M;
            }
            let after_cmd = if grasped { GripperCommand::Open } else { grip };
            self.push(sub, SegmentKind::Withdraw, withdraw, after_cmd, None);
            self.state.allowed = vec![];
            return Ok(Ok(()));
        }
        Ok(Err(best.unwrap_or_else(|| (0, fail(sub, "approach", "ik")))))
    }
}

/// How far (rad) planned configurations stay inside the position limits (the bridge's IK keeps the same).
pub const PLANNING_LIMIT_MARGIN_RAD: f64 = 0.01;

/// How many pre-place IK solutions a joint-space transfer line is tried to.
const JOINT_LINE_GOALS: usize = 4;

/// How many IK seeds spread over the joint range a free-space goal tries when the local seeds fail.
const SPREAD_IK_SEEDS: usize = 24;
/// How many place-pose solutions a goal-first place descent climbs from.
const PLACE_FIRST_GOALS: usize = 4;

/// `g` turned half a turn about the TCP's approach axis (z): the fingers swapped.
fn flipped(g: &GraspOption) -> GraspOption {
    GraspOption {
        object_from_gripper: g.object_from_gripper
            * Isometry3::rotation(Vector3::z() * std::f64::consts::PI),
        grasp_width_m: g.grasp_width_m,
    }
}

/// `n` arm configurations spread over `bounds` by a Halton sequence (bases 2, 3, 5, ... 17), the same
/// every time: deterministic seeds that cover the joint range evenly.
fn spread_seeds(bounds: &JointBox, n: usize) -> Vec<ArmQ> {
    const BASES: [u64; 7] = [2, 3, 5, 7, 11, 13, 17];
    (1..=n as u64)
        .map(|k| {
            std::array::from_fn(|i| {
                let (mut f, mut x, mut r) = (1.0, 0.0, k);
                while r > 0 {
                    f /= BASES[i] as f64;
                    x += f * (r % BASES[i]) as f64;
                    r /= BASES[i];
                }
                bounds.lower[i] + x * (bounds.upper[i] - bounds.lower[i])
            })
        })
        .collect()
}

/// Shorter pre-grasp retreats (m) tried when the configured one has no collision-free IK solution.
const PREGRASP_FALLBACK_M: [f64; 2] = [0.07, 0.05];
/// Heights (m) above the higher of lift and pre-place the up-over-down transfer routes rise to, in order;
/// the last (0) is the straight line between them.
const TRANSFER_RAISES_M: [f64; 3] = [0.10, 0.03, 0.0];
/// A grasp approaches from the side when its approach axis's |z| is at most this.
const SIDE_APPROACH_MAX_Z: f64 = 0.7;
/// Finger clearances (m per finger) beyond the grasp tried for a release when opening fully collides,
/// widest first; the closed command squeezed 5 mm per finger inside the grasp, so each releases.
const RELEASE_CLEARANCES_M: [f64; 3] = [0.01, 0.005, 0.002];
/// How much further (m) than the pre-grasp the retreat a transit first tries to pass through lies.
const VIA_RETREAT_M: f64 = 0.15;
/// How far (m) a side-grasped object is raised off its support before it is slid out.
const LIFT_OFF_SUPPORT_M: f64 = 0.015;
/// How far (m) a side-grasped object is slid out against the approach before it is lifted, in order.
const EXTRACT_M: [f64; 4] = [0.10, 0.16, 0.22, 0.28];

/// Whether a failure is a backend fault or an interrupt (which end the candidate, not just one try).
fn faulty(f: &PlanFailure) -> bool {
    f.reason == "backend_fault" || f.reason == INTERRUPTED
}

fn is_fault<T>(r: &Result<T, PlanFailure>) -> bool {
    matches!(r, Err(f) if faulty(f))
}

/// How much wider than the handle (m per finger) the fingers approach a handle grasp.
pub const HANDLE_CLEARANCE_M: f64 = 0.015;

/// Grips (the nominal one and contact alternatives) an articulation tries at most.
pub const MAX_ARTICULATION_GRIPS: usize = 40;
/// Free-space plans to a pre-contact configuration an articulation tries at most.
pub const MAX_ARTICULATION_TRANSITS: usize = 3;
/// IK anchors per end of an articulation path (contact and end).
pub const ANCHORS_PER_END: usize = 3;
/// Random IK seeds per anchor search (besides the current configuration and home).
pub const ANCHOR_RANDOM_SEEDS: usize = 10;
/// Two anchors are distinct when some joint differs by more than this (rad).
pub const ANCHOR_DISTINCT_RAD: f64 = 0.2;

struct ArticulationBudget {
    grips: usize,
    transits: usize,
}

/// The Panda's ready configuration (radians).
pub const HOME: ArmQ = [
    0.0,
    -std::f64::consts::FRAC_PI_4,
    0.0,
    -3.0 * std::f64::consts::FRAC_PI_4,
    0.0,
    std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_4,
];

/// Plans every step of `request` and times the result.
///
/// Errors: a [`PlanFailure`] naming the subtask, the segment and the reason (`transit:no_path`,
/// `grasp:collision`, `place:ik`, `timing:...`, `start:out_of_limits`, `...:backend_fault` for a Python
/// exception inside the candidate).
pub fn plan_task<B: TaskBackend>(
    backend: &mut B,
    request: &PlanRequest,
    limits: &JointLimits,
    options: &TaskPlanOptions,
    rng: &mut ChaCha8Rng,
) -> Result<TaskPlan, PlanFailure> {
    let start = start_state(request, limits)?;
    let t_open = Instant::now();
    backend.open(request).map_err(|e| PlanFailure {
        subtask: "start".into(),
        segment: "world",
        reason: "backend_fault".into(),
        detail: Some(e.to_string()),
    })?;
    let mut planner = Planner {
        backend,
        options: *options,
        // Free-space samples stay a little inside the limits, as IK solutions do, so that timing a path
        // through them does not overshoot a limit.
        bounds: JointBox {
            lower: std::array::from_fn(|i| limits.position_min[i] + PLANNING_LIMIT_MARGIN_RAD),
            upper: std::array::from_fn(|i| limits.position_max[i] - PLANNING_LIMIT_MARGIN_RAD),
        },
        state: WorldState {
            fingers_m: FINGERS_OPEN_M,
            ..WorldState::default()
        },
        q: start,
        segments: Vec::new(),
        checks: 0,
        time_s: BTreeMap::new(),
        last_collision: None,
        applied: None,
        exact_free_space: false,
    };
    planner.add_time("world", t_open);
    // Objects placed so far with their supports: those placed on an articulated entity ride on it.
    let mut placed: Vec<(&str, &[String])> = Vec::new();
    for step in &request.steps {
        match step {
            Step::Transport(t) => {
                planner.transport_goal_set(t, rng)?;
                placed.push((&t.object, &t.support));
            }
            Step::Articulate(a) => {
                let riding: Vec<String> = placed
                    .iter()
                    .filter(|(_, support)| support.contains(&a.entity))
                    .map(|(object, _)| object.to_string())
                    .collect();
                planner.articulate(a, &riding, rng)?
            }
        }
    }
    let t = Instant::now();
    let before: f64 = planner.time_s.values().sum();
    let segments = std::mem::take(&mut planner.segments);
    let trajectory = time_segments(&mut planner, &segments, limits, options);
    planner.segments = segments;
    // The timed motion's collision and orientation checks count in their own stages, not twice.
    let inner = planner.time_s.values().sum::<f64>() - before;
    *planner.time_s.entry("timing".into()).or_default() += t.elapsed().as_secs_f64() - inner;
    let trajectory = trajectory?;
    Ok(TaskPlan {
        segments: planner.segments,
        trajectory,
        checks: planner.checks,
        time_s: planner.time_s,
    })
}

/// What timing needs besides toppra: a collision check of timed configurations under a segment's state.
pub trait SegmentTimer: ToppraSolver {
    /// Whether the configurations `qs` (in order, checked as a path) of `seg` are collision-free under
    /// `seg.state`.
    fn timed_free(&mut self, seg: &PlannedSegment, qs: &[ArmQ]) -> Result<bool, PlanFailure>;
    /// What the last failed [`SegmentTimer::timed_free`] collided with, when known.
    fn collision_detail(&mut self) -> Option<String> {
        None
    }
    /// Whether the configurations `qs` of `seg` keep its orientation condition
    /// ([`PlannedSegment::upright`]); true without one.
    fn timed_upright(&mut self, seg: &PlannedSegment, qs: &[ArmQ]) -> Result<bool, PlanFailure> {
        let _ = (seg, qs);
        Ok(true)
    }
}

impl<B: TaskBackend> ToppraSolver for Planner<'_, B> {
    fn toppra(
        &self,
        request: &timing::ToppraRequest,
    ) -> Result<timing::ToppraResponse, timing::SolverFailure> {
        self.backend.toppra(request)
    }
}

impl<B: TaskBackend> SegmentTimer for Planner<'_, B> {
    fn timed_free(&mut self, seg: &PlannedSegment, qs: &[ArmQ]) -> Result<bool, PlanFailure> {
        // The exact geometry ("timing" has no margin): the plan kept one, the timed motion must only
        // stay clear.
        self.state = seg.state.clone();
        self.set_state(&seg.subtask, "timing")?;
        self.path_free(&seg.subtask, "timing", qs, None)
    }

    fn collision_detail(&mut self) -> Option<String> {
        self.last_collision.and_then(|q| self.backend.explain(&q))
    }

    fn timed_upright(&mut self, seg: &PlannedSegment, qs: &[ArmQ]) -> Result<bool, PlanFailure> {
        let Some((tcp_from_object, tol)) = seg.upright else {
            return Ok(true);
        };
        self.keeps_upright(&seg.subtask, "timing", qs, &tcp_from_object, tol)
    }
}

/// Times planned segments: toppra for multi-waypoint paths, ruckig for straight edges (phase-synchronised:
/// exactly the edge), holds for the gripper; the joined trajectory passes the independent checker.
///
/// A smooth toppra timing of a free-space path (transit, transfer) follows the checked waypoints but not
/// exactly the straight edges between them, so its timed configurations are checked again with
/// [`SegmentTimer::timed_free`]; when they collide, the path is timed edge by edge instead
/// (rest to rest along exactly the checked edges), and `timing:collision` is the failure if even that
/// collides.
pub fn time_segments(
    timer: &mut impl SegmentTimer,
    segments: &[PlannedSegment],
    limits: &JointLimits,
    options: &TaskPlanOptions,
) -> Result<JointTrajectory, PlanFailure> {
    use super::limits::LimitScaling;
    let scale = |scaling: LimitScaling| {
        limits.scaled(scaling).map_err(|e| PlanFailure {
            subtask: String::new(),
            segment: "timing",
            reason: "limits".into(),
            detail: Some(e.to_string()),
        })
    };
    let scaled = scale(LimitScaling::uniform(options.speed))?;
    let carried = scale(LimitScaling {
        velocity: options.speed,
        acceleration: options.carry_acceleration.min(options.speed),
        jerk: options.carry_acceleration.min(options.speed),
    })?;
    let transit = scale(LimitScaling::uniform(options.transit_speed))?;
    let mut parts = Vec::new();
    for seg in segments {
        let scaled = if seg.attached.is_some() || seg.kind == SegmentKind::Push {
            &carried
        } else if seg.kind == SegmentKind::Transit {
            &transit
        } else {
            &scaled
        };
        let timing_fail = |e: timing::TimingError| PlanFailure {
            subtask: seg.subtask.clone(),
            segment: "timing",
            reason: e.reason().trim_start_matches("timing:").to_string(),
            detail: Some(e.to_string()),
        };
        let part = match seg.path.as_slice() {
            [] => continue,
            [q] => {
                let n = (options.gripper_s / options.dt).ceil() as usize;
                let samples = (0..=n)
                    .map(|k| TrajectorySample {
                        time_s: k as f64 * options.dt,
                        q: *q,
                        qd: [0.0; 7],
                        qdd: [0.0; 7],
                        gripper: seg.gripper,
                        segment: Some(seg.kind),
                    })
                    .collect();
                JointTrajectory::new(samples)
            }
            [a, b] => timing::ruckig_rest_to_rest(
                a,
                b,
                scaled,
                &RuckigOptions {
                    dt: options.dt,
                    gripper: seg.gripper,
                    segment: Some(seg.kind),
                    ..RuckigOptions::default()
                },
            )
            .map_err(timing_fail)?,
            path => {
                let toppra = timing::parameterize_toppra(
                    &*timer,
                    path,
                    scaled,
                    &ToppraOptions {
                        dt: options.dt,
                        // Dense: toppra holds the limits at grid points only (the bridge adds the
                        // waypoints themselves).
                        gridpoints: Some((path.len() * 8).clamp(50, 400)),
                        gripper: seg.gripper,
                        segment: Some(seg.kind),
                        ..ToppraOptions::default()
                    },
                );
                let free_space = matches!(seg.kind, SegmentKind::Transit | SegmentKind::Transfer);
                match toppra {
                    Ok(timed) => {
                        let qs: Vec<ArmQ> = timed.trajectory.samples.iter().map(|s| s.q).collect();
                        // The smooth timing's departures from the checked edges: collisions, and a
                        // carried object tilting beyond its condition (long edges bend most).
                        if !free_space
                            || (timer.timed_upright(seg, &qs)? && timer.timed_free(seg, &qs)?)
                        {
                            timed.trajectory
                        } else {
                            let exact =
                                edge_by_edge(path, scaled, options, seg).map_err(timing_fail)?;
                            let qs: Vec<ArmQ> = exact.samples.iter().map(|s| s.q).collect();
                            if !timer.timed_upright(seg, &qs)? {
                                return Err(PlanFailure {
                                    detail: Some(format!(
                                        "the {:?} segment timed edge by edge tilts the carried object beyond its tolerance",
                                        seg.kind
                                    )),
                                    ..fail(&seg.subtask, "timing", "orientation")
                                });
                            }
                            if !timer.timed_free(seg, &qs)? {
                                let pairs = timer.collision_detail().unwrap_or_default();
                                return Err(PlanFailure {
                                    detail: Some(format!(
                                        "the {:?} segment timed edge by edge collides: {pairs}",
                                        seg.kind
                                    )),
                                    ..fail(&seg.subtask, "timing", "collision")
                                });
                            }
                            exact
                        }
                    }
                    // Toppra occasionally finds a smooth, checked path "not controllable"; then the
                    // path is timed edge by edge (rest to rest along exactly the checked edges).
                    Err(e) => {
                        edge_by_edge(path, scaled, options, seg).map_err(|_| timing_fail(e))?
                    }
                }
            }
        };
        parts.push(part);
    }
    // The joined trajectory is checked against the loosest limits any part was timed at.
    let joined = if options.transit_speed > options.speed {
        &transit
    } else {
        &scaled
    };
    timing::join_segments(
        &parts,
        joined,
        &RuckigOptions {
            dt: options.dt,
            ..RuckigOptions::default()
        },
    )
    .map_err(|e| PlanFailure {
        subtask: String::new(),
        segment: "timing",
        reason: e.reason().trim_start_matches("timing:").to_string(),
        detail: Some(e.to_string()),
    })
}

/// A path timed as rest-to-rest ruckig motions along its edges, joined.
fn edge_by_edge(
    path: &[ArmQ],
    limits: &JointLimits,
    options: &TaskPlanOptions,
    seg: &PlannedSegment,
) -> Result<JointTrajectory, timing::TimingError> {
    let ruckig = RuckigOptions {
        dt: options.dt,
        gripper: seg.gripper,
        segment: Some(seg.kind),
        ..RuckigOptions::default()
    };
    let mut parts = Vec::new();
    for w in path.windows(2) {
        parts.push(timing::ruckig_rest_to_rest(&w[0], &w[1], limits, &ruckig)?);
    }
    timing::join_segments(&parts, limits, &ruckig)
}

/// The rotation of a TCP whose approach axis (z) is `approach` and closing axis (y) is as close as
/// possible to `closing`.
pub fn tcp_rotation(
    approach: &Vector3<f64>,
    closing: &Vector3<f64>,
) -> Option<UnitQuaternion<f64>> {
    let z = approach.try_normalize(1e-9)?;
    let y = (closing - z * z.dot(closing)).try_normalize(1e-9)?;
    let x = y.cross(&z);
    let m = nalgebra::Matrix3::from_columns(&[x, y, z]);
    Some(UnitQuaternion::from_rotation_matrix(
        &nalgebra::Rotation3::from_matrix_unchecked(m),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_seeds_are_distinct_inside_the_bounds_and_cover_them() {
        let bounds = JointBox {
            lower: [-2.0, -1.0, -2.0, -3.0, -2.0, 0.0, -2.0],
            upper: [2.0, 1.0, 2.0, -0.1, 2.0, 3.7, 2.0],
        };
        let seeds = spread_seeds(&bounds, SPREAD_IK_SEEDS);
        assert_eq!(seeds.len(), SPREAD_IK_SEEDS);
        assert_eq!(seeds, spread_seeds(&bounds, SPREAD_IK_SEEDS));
        for i in 0..7 {
            let (lo, hi) = (bounds.lower[i], bounds.upper[i]);
            assert!(seeds.iter().all(|q| q[i] > lo && q[i] < hi));
            // Both halves of every joint's range get seeds.
            let mid = 0.5 * (lo + hi);
            let below = seeds.iter().filter(|q| q[i] < mid).count();
            assert!(
                (6..=18).contains(&below),
                "joint {i}: {below} below the middle"
            );
        }
        for (a, q) in seeds.iter().enumerate() {
            for p in &seeds[a + 1..] {
                assert!((0..7).any(|i| (q[i] - p[i]).abs() > 1e-6));
            }
        }
    }

    #[test]
    fn a_flipped_grasp_keeps_the_tcp_and_approach_and_swaps_the_fingers() {
        let g = GraspOption {
            object_from_gripper: Isometry3::from_parts(
                Translation3::new(0.01, -0.02, 0.05),
                UnitQuaternion::from_euler_angles(0.3, -1.2, 0.7),
            ),
            grasp_width_m: 0.06,
        };
        let f = flipped(&g);
        let (a, b) = (g.object_from_gripper, f.object_from_gripper);
        assert!((a.translation.vector - b.translation.vector).norm() < 1e-12);
        assert!((a.rotation * Vector3::z() - b.rotation * Vector3::z()).norm() < 1e-12);
        assert!((a.rotation * Vector3::y() + b.rotation * Vector3::y()).norm() < 1e-12);
        assert!(
            (flipped(&f)
                .object_from_gripper
                .rotation
                .angle_to(&a.rotation))
            .abs()
                < 1e-9
        );
        assert_eq!(f.grasp_width_m, g.grasp_width_m);
    }

    #[test]
    fn cartesian_lines_respect_steps_and_end_exactly() {
        let a = Isometry3::translation(0.4, 0.0, 0.3);
        let b = Isometry3::from_parts(
            Translation3::new(0.4, 0.0, 0.2),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 0.4),
        );
        let line = cartesian_line(&a, &b, 0.01, 0.08);
        assert_eq!(line.len(), 10);
        assert_eq!(line.last(), Some(&b));
        let mut prev = a;
        for p in &line {
            assert!((p.translation.vector - prev.translation.vector).norm() <= 0.01 + 1e-12);
            assert!(p.rotation.angle_to(&prev.rotation) <= 0.08 + 1e-9);
            prev = *p;
        }
    }

    #[test]
    fn backing_off_moves_against_the_approach_axis() {
        let down = tcp_rotation(&Vector3::new(0.0, 0.0, -1.0), &Vector3::y()).unwrap();
        let grasp = Isometry3::from_parts(Translation3::new(0.5, 0.0, 0.1), down);
        let pre = backed_off(&grasp, 0.1);
        assert!((pre.translation.vector - Vector3::new(0.5, 0.0, 0.2)).norm() < 1e-12);
    }

    #[test]
    fn failure_keys_name_segment_and_reason() {
        let f = fail("insert_banana", "place", "collision");
        assert_eq!(f.key(), "place:collision");
        assert!(f.to_string().contains("insert_banana"));
    }
}
