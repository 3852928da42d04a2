//! Closed-loop policy evaluation in the digital twin (`knowdemo evaluate`): each episode starts from the
//! initial state x0 of one generation attempt (the same seed and attempt give the same x0 as `generate`),
//! a policy drives the arm through the rollouts' controllers ([`crate::backend::closed_loop`]) until the
//! knowledge's final goals hold, the policy or the simulation fails, or the step limit; then the arm holds
//! its last targets for the settling time and the same monitors as `generate` judge the rollout
//! ([`crate::validate::evaluate`]): the plan request's subtask conditions of that attempt and the
//! knowledge's final goals. An episode succeeds when the final goals hold and the simulation completed;
//! the subtask conditions (which belong to the attempt's planned execution mode) are reported per subtask
//! and predicate. Every simulated episode is recorded as an MCAP episode (`episodes/episode_<attempt>.mcap`)
//! like a generated one.
//!
//! Failure keys (one per failed episode, the first thing that went wrong): `policy:<reason>` (see
//! [`LoopEnd`]; `policy:replay:no_episode` when the replayed dataset has no episode of the attempt,
//! `policy:replay:other_state` when its episode starts from another initial state),
//! `verify:<subtask>/<predicate>`, `simulate:<reason>` (a Python fault), `record:invalid_episode`.

pub mod lerobot;
pub mod replay;
pub mod summary;

use std::time::Instant;

use crate::backend::closed_loop::{Advance, ClosedLoopSession};
use crate::backend::interrupted;
use crate::dataset::{CameraCalibration, DatasetError, DatasetWriter, Episode};
use crate::generate::{bindings_json, conditions_for, sim_reason, TaskContext};
use crate::plan::request::PlanRequest;
use crate::validate::closed_loop::{ActionSpace, ClosedLoopRequest, LoopEnd, PolicySpec};
use crate::validate::{
    episode_from_rollout, evaluate as monitor, labels_for_request, square_camera, Condition,
    EpisodeContext, MonitorOptions, Rollout, SimStatus, SimulationOptions, Verdict, FINAL_GOAL,
};

pub use lerobot::{LeRobotError, LeRobotServer};
pub use replay::{ReplayDataset, ReplayError};
pub use summary::{EpisodeResult, EvaluateSummary, Rate};

/// How an evaluation runs.
#[derive(Debug, Clone)]
pub struct EvaluateSettings {
    pub action: ActionSpace,
    /// Policy steps per second.
    pub control_hz: f64,
    /// Recording rate, frames per second.
    pub rate_hz: f64,
    /// Policy steps after which an episode ends.
    pub max_steps: usize,
    /// Side of the square camera image of the observation (and the recording), pixels; `None`: no images.
    pub image_size: Option<u32>,
    /// The cameras of the observation and the recording (the wrist camera's images have the same side,
    /// `image_size`).
    pub cameras: crate::dataset::CameraSet,
    /// Policy steps between two checks of the final goals.
    pub check_every_steps: usize,
    /// Time to connect to a policy server, s.
    pub open_timeout_s: f64,
    /// Time to wait for a policy server's reply, s.
    pub reply_timeout_s: f64,
    pub monitor: MonitorOptions,
    /// Physics and control (its `settle_s` is the hold after the loop ends).
    pub sim: SimulationOptions,
}

impl Default for EvaluateSettings {
    fn default() -> Self {
        EvaluateSettings {
            action: ActionSpace::JointPosition,
            control_hz: 10.0,
            rate_hz: 10.0,
            max_steps: 600,
            image_size: None,
            cameras: crate::dataset::CameraSet::default(),
            check_every_steps: 5,
            open_timeout_s: 10.0,
            reply_timeout_s: 60.0,
            monitor: MonitorOptions::default(),
            sim: SimulationOptions::default(),
        }
    }
}

/// The largest distance between a replayed episode's first object positions and the evaluated x0's above
/// which the episode is another initial state's, m.
pub const REPLAY_X0_TOLERANCE_M: f64 = 1e-3;

/// The largest distance between the positions of the objects `recorded` holds and the same entities in
/// `ours` (`None` when they share none), m.
fn x0_difference_m(
    recorded: &std::collections::BTreeMap<String, nalgebra::Isometry3<f64>>,
    ours: &std::collections::BTreeMap<String, nalgebra::Isometry3<f64>>,
) -> Option<f64> {
    recorded
        .iter()
        .filter_map(|(id, pose)| {
            ours.get(id)
                .map(|o| (o.translation.vector - pose.translation.vector).norm())
        })
        .reduce(f64::max)
}

/// The objects of the observation's environment state: the scene's movable entities, sorted by id (the
/// objects whose poses a recorded episode holds, `observation.environment_state` of the export).
pub fn environment_objects(index: &crate::scene::SceneIndex) -> Vec<String> {
    let mut ids: Vec<String> = index
        .entities()
        .iter()
        .filter(|e| !e.fixed)
        .map(|e| e.id.clone())
        .collect();
    ids.sort();
    ids
}

/// The articulated joints of the observation's environment state: every prismatic or revolute joint of
/// every entity's asset, named `<entity>/<joint>` as episodes record them, sorted.
pub fn environment_joints(index: &crate::scene::SceneIndex) -> Vec<String> {
    let mut names: Vec<String> = index
        .entities()
        .iter()
        .flat_map(|e| {
            e.asset
                .movable_joints()
                .map(move |j| format!("{}/{}", e.id, j.name))
        })
        .collect();
    names.sort();
    names
}

/// Where the actions come from.
#[derive(Debug, Clone)]
pub enum PolicySource {
    /// A dataset's recorded actions, each episode's from the attempt it was recorded from.
    Replay(ReplayDataset),
    /// A server speaking openpi's websocket protocol.
    Websocket { uri: String },
}

/// Errors that stop a run: the output dataset cannot be written.
#[derive(Debug, thiserror::Error)]
pub enum EvaluateError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
}

/// What an episode's recording needs besides the rollout.
struct Recording {
    labels: crate::dataset::ExecutionLabels,
    bindings: serde_json::Value,
}

/// Whether the verdict's failures leave the final goals and the simulation's completion standing.
fn goals_hold(verdict: &Verdict) -> bool {
    verdict
        .failures
        .iter()
        .all(|f| f.subtask != FINAL_GOAL && f.subtask != "simulation")
}

/// The rollout so far: the frames of every advance, its status from the last end.
struct Collected {
    rollout: Rollout,
    last: Option<Advance>,
}

impl Collected {
    fn push(&mut self, mut advance: Advance) {
        self.rollout.frames.append(&mut advance.frames);
        self.rollout.rate_hz = advance.rate_hz;
        self.rollout.time_step_s = advance.time_step_s;
        self.rollout.sim_time_s = advance.sim_time_s;
        self.rollout.wall_time_s = advance.wall_time_s;
        self.rollout.trajectory_end_s = advance.sim_time_s;
        if let Some(LoopEnd { kind, detail }) = &advance.end {
            if kind == "diverged" {
                self.rollout.status = SimStatus::Diverged {
                    reason: detail.clone(),
                };
            }
        }
        self.last = Some(advance);
    }

    fn end(&self) -> Option<&LoopEnd> {
        self.last.as_ref().and_then(|a| a.end.as_ref())
    }
}

/// What one episode's closed loop gave.
struct LoopOutcome {
    rollout: Rollout,
    end: LoopEnd,
    /// Simulated time at which the final goals first held, s.
    goals_at: Option<f64>,
    /// Wall-clock time spent waiting for the policy, s.
    policy_wall_s: f64,
    /// Policy steps applied.
    steps: usize,
}

/// Runs one episode's closed loop: until the goals hold or the session ends, then the hold.
fn closed_loop(
    task: TaskContext<'_>,
    request: &ClosedLoopRequest,
    goals: &[Condition],
    settings: &EvaluateSettings,
) -> Result<LoopOutcome, crate::backend::simulation::SimulationBackendError> {
    let (mut session, first) = ClosedLoopSession::start(request)?;
    let mut got = Collected {
        rollout: Rollout {
            status: SimStatus::Completed,
            rate_hz: settings.rate_hz,
            time_step_s: settings.sim.time_step_s,
            sim_time_s: 0.0,
            wall_time_s: 0.0,
            trajectory_end_s: 0.0,
            frames: Vec::new(),
        },
        last: None,
    };
    got.push(first);
    let mut goals_at = None;
    while got.end().is_none() && !interrupted() {
        got.push(session.advance(settings.check_every_steps.max(1), false)?);
        if got.end().is_some() {
            break;
        }
        if goals_hold(&monitor(task.index, &got.rollout, goals, &settings.monitor)) {
            goals_at = Some(got.rollout.sim_time_s);
            break;
        }
    }
    let end = match (got.end(), goals_at) {
        (Some(end), _) => end.clone(),
        (None, Some(_)) => LoopEnd {
            kind: "goals_held".into(),
            detail: String::new(),
        },
        (None, None) => LoopEnd {
            kind: "interrupted".into(),
            detail: String::new(),
        },
    };
    if end.kind != "diverged" {
        let hold = (settings.sim.settle_s * request.control_hz).ceil() as usize;
        if hold > 0 {
            let mut advance = session.advance(hold, true)?;
            advance.end = None;
            got.push(advance);
        }
    }
    let (policy_wall_s, steps) = got
        .last
        .as_ref()
        .map_or((0.0, 0), |a| (a.policy_wall_s, a.steps));
    Ok(LoopOutcome {
        rollout: got.rollout,
        end,
        goals_at,
        policy_wall_s,
        steps,
    })
}

/// Evaluates the policy on one episode from `request`'s x0 and records it.
#[allow(clippy::too_many_arguments)]
fn run_episode(
    task: TaskContext<'_>,
    episode: usize,
    request: &PlanRequest,
    policy: &PolicySource,
    settings: &EvaluateSettings,
    knowledge_json: &serde_json::Value,
    calibration: &CameraCalibration,
    dataset: &mut DatasetWriter,
) -> Result<EpisodeResult, EvaluateError> {
    let attempt = request.candidate;
    let mut result = EpisodeResult {
        episode,
        attempt,
        success: false,
        time_to_success_s: None,
        failure: None,
        detail: None,
        end: None,
        steps: 0,
        sim_time_s: 0.0,
        wall_time_s: 0.0,
        policy_wall_s: 0.0,
        predicates: Default::default(),
        file: None,
    };
    let mut recording = Recording {
        labels: labels_for_request(request),
        bindings: bindings_json(request),
    };
    let mut replayed_x0 = None;
    let spec = match policy {
        PolicySource::Websocket { uri } => PolicySpec::Websocket {
            uri: uri.clone(),
            open_timeout_s: settings.open_timeout_s,
            reply_timeout_s: settings.reply_timeout_s,
        },
        PolicySource::Replay(data) => match data.episode(attempt)? {
            Some(recorded) => {
                let spec = PolicySpec::Actions(replay::actions(&recorded, settings.action));
                replayed_x0 = recorded
                    .frames
                    .first()
                    .map(|f| f.world_from_objects.clone());
                let Episode {
                    labels, bindings, ..
                } = recorded;
                recording = Recording { labels, bindings };
                spec
            }
            None => {
                result.failure = Some("policy:replay:no_episode".into());
                result.detail = Some(format!(
                    "{} has no episode of attempt {attempt}",
                    data.dir.display()
                ));
                return Ok(result);
            }
        },
    };
    let camera = settings
        .image_size
        .map(|size| square_camera(&task.index.camera, size));
    let wrist_camera = settings.cameras.wrist_camera(settings.image_size);
    let loop_request = ClosedLoopRequest {
        scene: request.scene.clone(),
        layout: request.layout.clone(),
        q0: request.start_q,
        width0_m: crate::robot::GRIPPER_MAX_WIDTH_M,
        control_hz: settings.control_hz,
        rate_hz: settings.rate_hz,
        action: settings.action,
        images: camera.is_some(),
        record_images: camera.is_some(),
        camera,
        wrist_camera: wrist_camera.clone(),
        prompt: task.knowledge.instruction.clone(),
        environment_objects: environment_objects(task.index),
        environment_joints: environment_joints(task.index),
        max_steps: settings.max_steps,
        policy: spec,
        options: settings.sim,
    };
    let conditions = conditions_for(task, request);
    let goals: Vec<Condition> = conditions
        .iter()
        .filter(|c| c.subtask == FINAL_GOAL)
        .cloned()
        .collect();
    let wall = Instant::now();
    let LoopOutcome {
        rollout,
        end,
        goals_at,
        policy_wall_s,
        steps,
    } = match closed_loop(task, &loop_request, &goals, settings) {
        Ok(r) => r,
        Err(e) => {
            result.failure = Some(format!("simulate:{}", sim_reason(&e)));
            result.detail = Some(e.to_string());
            result.wall_time_s = wall.elapsed().as_secs_f64();
            return Ok(result);
        }
    };
    result.wall_time_s = wall.elapsed().as_secs_f64();
    result.policy_wall_s = policy_wall_s;
    result.sim_time_s = rollout.sim_time_s;
    result.end = Some(end.kind.clone());
    result.steps = steps;
    let verdict = monitor(task.index, &rollout, &conditions, &settings.monitor);
    for c in &conditions {
        result
            .predicates
            .insert(format!("{}/{}", c.subtask, c.check.predicate()), true);
    }
    result
        .predicates
        .insert("simulation/completed".into(), true);
    for f in &verdict.failures {
        result.predicates.insert(f.key(), false);
    }
    result.success = goals_hold(&verdict);
    let moved = replayed_x0
        .zip(rollout.frames.first())
        .and_then(|(recorded, ours)| x0_difference_m(&recorded, &ours.world_from_entity));
    if let Some(d) = moved.filter(|d| *d > REPLAY_X0_TOLERANCE_M) {
        result.success = false;
        result.failure = Some("policy:replay:other_state".into());
        result.detail = Some(format!(
            "the replayed episode starts {d:.4} m away from attempt {attempt}'s initial state"
        ));
    } else if result.success {
        result.time_to_success_s = Some(goals_at.unwrap_or(rollout.sim_time_s));
    } else if end.is_policy_failure() {
        result.failure = Some(end.kind.clone());
        result.detail = Some(end.detail.clone());
    } else if let Some(first) = verdict.failures.first() {
        result.failure = Some(format!("verify:{}", first.key()));
        result.detail = Some(
            verdict
                .failures
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join("; "),
        );
    }
    let episode = episode_from_rollout(
        &rollout,
        EpisodeContext {
            task: task.knowledge.instruction.clone(),
            labels: recording.labels,
            knowledge: knowledge_json.clone(),
            bindings: recording.bindings,
            camera: calibration.clone(),
            wrist_camera,
        },
        task.index,
    );
    match dataset.add_attempt(attempt as u64, &episode) {
        Ok(entry) => result.file = Some(entry.file),
        Err(e @ DatasetError::InvalidEpisode { .. }) => {
            if result.failure.is_none() {
                result.success = false;
                result.failure = Some("record:invalid_episode".into());
            }
            result.detail = Some(e.to_string());
        }
        Err(e) => return Err(e.into()),
    }
    Ok(result)
}

/// Evaluates the policy on one episode per request (in order; each request is an attempt's, its x0 the
/// episode's initial state), recording each into `dataset` and folding it into `summary`. `progress` is
/// called with each finished episode. Ctrl-C stops after the current episode (`interrupted`).
///
/// Errors: [`EvaluateError::Dataset`] when the output dataset (or a replayed episode) cannot be written
/// or read; a failed episode is a result, not an error.
pub fn evaluate(
    task: TaskContext<'_>,
    requests: &[&PlanRequest],
    policy: &PolicySource,
    settings: &EvaluateSettings,
    dataset: &mut DatasetWriter,
    mut summary: EvaluateSummary,
    mut progress: impl FnMut(&EpisodeResult),
) -> Result<EvaluateSummary, EvaluateError> {
    summary.action = settings.action.as_str().to_string();
    summary.control_hz = settings.control_hz;
    summary.rate_hz = settings.rate_hz;
    summary.max_steps = settings.max_steps;
    let knowledge_json = serde_json::to_value(task.knowledge).unwrap_or(serde_json::Value::Null);
    let camera = settings
        .image_size
        .map(|size| square_camera(&task.index.camera, size));
    let calibration =
        CameraCalibration::from_scene_camera(camera.as_ref().unwrap_or(&task.index.camera));
    for (episode, request) in requests.iter().enumerate() {
        if interrupted() {
            summary.interrupted = true;
            break;
        }
        let result = run_episode(
            task,
            episode,
            request,
            policy,
            settings,
            &knowledge_json,
            &calibration,
            dataset,
        )?;
        if interrupted() {
            summary.interrupted = true;
            break;
        }
        progress(&result);
        summary.add(result);
    }
    summary.finish();
    Ok(summary)
}
