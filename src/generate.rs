//! Demonstration generation (the paper's Algorithm 1 end to end): every attempt's candidate is planned
//! ([`crate::plan::run::plan_one`]), its timed plan simulated in Drake from the attempt's x0
//! ([`crate::backend::simulation::simulate`]), accepted by the subtask monitors and the knowledge's final
//! goals ([`crate::validate`]), its execution labels verified against the contacts, and the accepted
//! rollout recorded as an MCAP episode of the dataset ([`crate::dataset::DatasetWriter`]).
//!
//! Failures are counted per attempt under one key, the first thing that went wrong, by stage:
//! `<sampling stage>:<subtask>/<code>` (rejected before planning; `<sampling stage>:<code>` before the
//! subtasks' steps), `plan:<subtask>/<segment>:<reason>`, `plan:<segment>:<reason>` (the whole
//! trajectory's timing), `plan:check:limits`,
//! `simulate:<reason>` (a Python fault), `verify:<subtask>/<predicate>` (the first failed monitor),
//! `labels:<subtask>/<predicate>`, `record:<reason>`. Every failed monitor is also counted under
//! [`GenerateSummary::predicate_failures`]. A failure inside one attempt never stops the run; Ctrl-C does,
//! after which the episodes recorded so far stay in the dataset and the summary says `interrupted`.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::backend::interrupted;
use crate::backend::simulation::SimulationBackendError;
use crate::backend::workers::{Simulator, WorkerError};
use crate::dataset::{
    CameraCalibration, DatasetError, DatasetWriter, EpisodeEntry, ExecutionLabels, WristCamera,
};
use crate::knowledge::Knowledge;
use crate::plan::limits::JointLimits;
use crate::plan::metrics::{joint_path_length_rad, max_jerk_rad_s3};
use crate::plan::request::PlanRequest;
use crate::plan::run::{plan_one, quantile, PlannedCandidate, RunItem};
use crate::plan::task::{TaskBackend, TaskPlanOptions, TrajoptRecord};
use crate::resolve::Grounding;
use crate::scene::SceneIndex;
use crate::validate::{
    conditions_from_request, episode_from_rollout, evaluate, goal_conditions, goals_for_request,
    labels_for_request, square_camera, verify_labels, Condition, EpisodeContext, MonitorOptions,
    Rollout, SimulationOptions, SimulationRequest,
};

/// How a generation run plans, simulates and records.
#[derive(Debug, Clone)]
pub struct GenerateSettings {
    pub limits: JointLimits,
    pub plan: TaskPlanOptions,
    pub monitor: MonitorOptions,
    pub sim: SimulationOptions,
    /// The dataset rate (frames per second).
    pub rate_hz: f64,
    /// Side of the square RGB images from the task's fixed camera, pixels; `None`: no images.
    pub image_size: Option<u32>,
    /// The cameras recorded (the wrist camera's images have the same side, `image_size`).
    pub cameras: crate::dataset::CameraSet,
    /// The run seed (planner randomness per candidate derives from it and the candidate index).
    pub seed: u64,
    /// Keep every complete plan in [`GenerateSummary::plans`] (for the studies' metrics).
    pub keep_plans: bool,
    /// Record the rollout of every simulated attempt that fails verification as
    /// `failed/attempt_<attempt>.mcap` (`generate --record-failed`): up to [`FAILED_REPLAY_TAIL_S`] past
    /// the moment the counted failure was observed (a slip, a touch), the whole rollout for a failure
    /// decided on the final state.
    pub record_failed: bool,
}

/// How long a recorded failed rollout goes on past the moment its failure was observed, s: long enough to
/// see what followed (the object falling, the contact), short enough to end at the failure.
pub const FAILED_REPLAY_TAIL_S: f64 = 1.0;

impl Default for GenerateSettings {
    fn default() -> Self {
        GenerateSettings {
            limits: JointLimits::panda(),
            plan: TaskPlanOptions::default(),
            monitor: MonitorOptions::default(),
            sim: SimulationOptions::default(),
            rate_hz: 10.0,
            image_size: Some(224),
            cameras: crate::dataset::CameraSet::default(),
            seed: 0,
            keep_plans: false,
            record_failed: false,
        }
    }
}

/// What the run is about: the knowledge, its grounding in the scene, the scene.
#[derive(Debug, Clone, Copy)]
pub struct TaskContext<'a> {
    pub knowledge: &'a Knowledge,
    pub grounding: &'a Grounding,
    pub index: &'a SceneIndex,
}

/// One attempt's outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AttemptOutcome {
    pub attempt: usize,
    /// `None` when verified and recorded; else the failure key (see the module documentation).
    pub failure: Option<String>,
    pub detail: Option<String>,
    /// The execution mode id the candidate claims (see `ExecutionMode::id`).
    pub mode: Option<String>,
    /// The episode file (relative to the dataset directory) when recorded.
    pub episode: Option<String>,
    pub planning_s: f64,
    pub simulation_s: f64,
    /// Simulated seconds (trajectory plus settling).
    pub sim_time_s: f64,
    /// The timed plan's duration (s), joint-space path length (rad) and largest joint jerk (rad/s^3),
    /// when planned.
    pub duration_s: Option<f64>,
    pub path_length_rad: Option<f64>,
    pub max_jerk: Option<f64>,
    /// The plan's minimum robot clearance over its free-space segments, m, capped at 0.10
    /// ([`crate::plan::clearance::min_clearance`]); `None` without a plan or a free-space segment.
    #[serde(default)]
    pub min_clearance_m: Option<f64>,
}

impl AttemptOutcome {
    /// An attempt not yet planned, simulated or recorded.
    fn new(attempt: usize, mode: Option<String>) -> AttemptOutcome {
        AttemptOutcome {
            attempt,
            failure: None,
            detail: None,
            mode,
            episode: None,
            planning_s: 0.0,
            simulation_s: 0.0,
            sim_time_s: 0.0,
            duration_s: None,
            path_length_rad: None,
            max_jerk: None,
            min_clearance_m: None,
        }
    }
}

/// Everything a finished attempt adds to the run's summary: the summary of a run is the fold of its
/// attempts' records ([`GenerateSummary::add`]), whichever process (or shard) ran them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AttemptRecord {
    pub outcome: AttemptOutcome,
    /// It reached the planner (not rejected while sampling).
    pub candidate: bool,
    /// It has a complete, checked task plan.
    pub planned: bool,
    /// Its plan was simulated to the end.
    pub simulated: bool,
    /// Every failed monitor of its rollout, by `subtask/predicate`.
    pub predicate_failures: BTreeMap<String, u64>,
    /// Wall-clock seconds per stage spent on it.
    pub time_s: BTreeMap<String, f64>,
    /// Wall-clock seconds of its simulation inside the simulator (for the real-time factor).
    pub sim_wall_s: f64,
    /// The trajectory optimisation of its plan's free-space segments (absent with RRT-Connect alone).
    #[serde(default, skip_serializing_if = "TrajoptRecord::is_empty")]
    pub trajopt: TrajoptRecord,
}

impl AttemptRecord {
    fn new(outcome: AttemptOutcome) -> AttemptRecord {
        AttemptRecord {
            outcome,
            candidate: false,
            planned: false,
            simulated: false,
            predicate_failures: BTreeMap::new(),
            time_s: BTreeMap::new(),
            sim_wall_s: 0.0,
            trajopt: TrajoptRecord::default(),
        }
    }

    fn add_time(&mut self, stage: &str, s: f64) {
        *self.time_s.entry(stage.to_string()).or_default() += s;
    }
}

/// The run's summary (`DIR/summary.json`; read back by the report, fields it lacks taking their defaults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct GenerateSummary {
    pub task: String,
    /// Attempts made (the budget, unless interrupted).
    pub attempts: usize,
    /// Candidates that reached the planner.
    pub candidates: usize,
    /// Complete, checked task plans.
    pub planned: usize,
    /// Plans simulated to the end (not diverged, no Python fault).
    pub simulated: usize,
    /// Rollouts accepted by every monitor and label check, recorded as episodes.
    pub verified: usize,
    /// Verified demonstrations per execution mode id.
    pub modes: BTreeMap<String, u64>,
    /// Failed attempts by their first failure key.
    pub failures: BTreeMap<String, u64>,
    /// Every failed monitor of every simulated attempt, by `subtask/predicate`.
    pub predicate_failures: BTreeMap<String, u64>,
    /// Wall-clock seconds per stage (`sampling`, `planning`, `simulation`, `verification`, `recording`,
    /// `total`, and the planner's own stages as `plan.<stage>`).
    pub time_s: BTreeMap<String, f64>,
    /// Verified over planned.
    pub verified_fraction_of_plans: Option<f64>,
    /// Verified demonstrations per minute of wall-clock time (sampling included).
    pub verified_per_minute: Option<f64>,
    /// Simulated over wall-clock seconds of the simulations.
    pub real_time_factor: Option<f64>,
    pub planning_median_s: Option<f64>,
    pub image_size: Option<u32>,
    pub rate_hz: f64,
    pub seed: u64,
    pub interrupted: bool,
    pub dataset: PathBuf,
    pub outcomes: Vec<AttemptOutcome>,
    /// Simulated seconds and the simulator's wall-clock seconds of every attempt (the real-time factor's
    /// terms).
    #[serde(skip)]
    pub sim_seconds: (f64, f64),
    /// The trajectory optimisation of the plans' free-space segments: segments optimised and fallbacks
    /// by reason (absent with RRT-Connect alone).
    #[serde(skip_serializing_if = "TrajoptRecord::is_empty")]
    pub trajopt: TrajoptRecord,
    /// This session's complete plans, in attempt order, with [`GenerateSettings::keep_plans`].
    #[serde(skip)]
    pub plans: Vec<PlannedCandidate>,
}

impl GenerateSummary {
    /// Folds one finished attempt into the counts, the stage times and the outcomes (kept in attempt
    /// order). The rates are [`GenerateSummary::finish`]'s.
    pub fn add(&mut self, record: &AttemptRecord) {
        let o = &record.outcome;
        self.attempts += 1;
        self.candidates += usize::from(record.candidate);
        self.planned += usize::from(record.planned);
        self.simulated += usize::from(record.simulated);
        match (&o.failure, &o.episode) {
            (Some(key), _) => *self.failures.entry(key.clone()).or_default() += 1,
            (None, Some(_)) => {
                self.verified += 1;
                if let Some(mode) = &o.mode {
                    *self.modes.entry(mode.clone()).or_default() += 1;
                }
            }
            (None, None) => {}
        }
        for (k, n) in &record.predicate_failures {
            *self.predicate_failures.entry(k.clone()).or_default() += n;
        }
        for (k, s) in &record.time_s {
            *self.time_s.entry(k.clone()).or_default() += s;
        }
        self.trajopt.add(&record.trajopt);
        self.sim_seconds.0 += o.sim_time_s;
        self.sim_seconds.1 += record.sim_wall_s;
        let at = self.outcomes.partition_point(|x| x.attempt < o.attempt);
        self.outcomes.insert(at, o.clone());
    }

    /// Sets the rates from the counts: verified over planned, verified per minute of `wall_s`, the
    /// real-time factor and the median planning time.
    pub fn finish(&mut self, wall_s: f64) {
        let planning: Vec<f64> = self
            .outcomes
            .iter()
            .filter(|o| o.planning_s > 0.0)
            .map(|o| o.planning_s)
            .collect();
        self.planning_median_s = quantile(&planning, 0.5);
        self.verified_fraction_of_plans =
            (self.planned > 0).then(|| self.verified as f64 / self.planned as f64);
        self.verified_per_minute = (wall_s > 0.0).then(|| self.verified as f64 * 60.0 / wall_s);
        let (sim, wall) = self.sim_seconds;
        self.real_time_factor = (wall > 0.0).then(|| sim / wall);
    }
}

/// Where a run is, for progress displays.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    pub done: usize,
    pub total: usize,
    pub planned: usize,
    pub verified: usize,
    /// What the current attempt is doing.
    pub stage: Stage,
}

/// What an attempt is doing, for progress displays.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    Planning,
    /// Waiting for a simulation (its own or an earlier attempt's).
    Simulating,
    /// An attempt just finished (recorded or failed).
    Done,
}

impl Stage {
    /// The stage's name in progress displays.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Planning => "planning",
            Stage::Simulating => "simulating",
            Stage::Done => "done",
        }
    }
}

/// Errors that stop a run: the dataset cannot be written, a simulation worker cannot be started.
#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(transparent)]
    Workers(#[from] WorkerError),
}

/// The short countable reason of a simulation call's failure (`simulate:<reason>`).
pub(crate) fn sim_reason(e: &SimulationBackendError) -> String {
    match e {
        SimulationBackendError::Bridge(b) => b.reason(),
        SimulationBackendError::Reply(_) => "reply".into(),
        SimulationBackendError::Scene(_) => "scene".into(),
        SimulationBackendError::EmptyTrajectory => "empty_trajectory".into(),
        SimulationBackendError::BadOption { field, .. } => format!("bad_option:{field}"),
        SimulationBackendError::Worker { reason, .. } => reason.clone(),
    }
}

/// The bindings of a candidate as metadata: `subtask.role` -> `entity[/part]`, the chosen destinations.
pub(crate) fn bindings_json(request: &PlanRequest) -> serde_json::Value {
    let map: serde_json::Map<String, serde_json::Value> = request
        .labels
        .iter()
        .filter_map(|(k, v)| {
            k.strip_prefix("binding.")
                .or_else(|| k.strip_prefix("destination.").map(|_| k.as_str()))
                .map(|key| (key.to_string(), serde_json::Value::String(v.clone())))
        })
        .collect();
    serde_json::Value::Object(map)
}

/// The conditions an attempt is verified against: its plan request's subtask conditions, then the
/// knowledge's final goals (bound to the candidate's choices).
pub(crate) fn conditions_for(task: TaskContext<'_>, request: &PlanRequest) -> Vec<Condition> {
    let mut conditions = conditions_from_request(request);
    conditions.extend(goal_conditions(&goals_for_request(
        task.knowledge,
        task.grounding,
        task.index,
        request,
    )));
    conditions
}

/// What is called with each finished attempt (and its index entry when recorded): the journal's writer.
pub type OnAttempt<'f> =
    dyn FnMut(&AttemptRecord, Option<&EpisodeEntry>) -> Result<(), DatasetError> + 'f;

/// Where finished attempts go: folded into the summary and handed to `on_attempt` (which journals them).
/// An attempt cut short by Ctrl-C is not finished (an interrupt inside a call may surface as that call's
/// failure): it is neither counted nor handed on, so a resumed run makes it again.
struct Finished<'f> {
    summary: GenerateSummary,
    on_attempt: &'f mut OnAttempt<'f>,
    done: usize,
}

impl Finished<'_> {
    fn push(
        &mut self,
        record: AttemptRecord,
        entry: Option<&EpisodeEntry>,
    ) -> Result<(), GenerateError> {
        self.done += 1;
        if record.outcome.failure.is_some() && interrupted() {
            self.summary.interrupted = true;
            return Ok(());
        }
        (self.on_attempt)(&record, entry)?;
        self.summary.add(&record);
        Ok(())
    }

    /// Counts a failed attempt under `key`.
    fn fail(
        &mut self,
        mut record: AttemptRecord,
        key: String,
        detail: Option<String>,
    ) -> Result<(), GenerateError> {
        record.outcome.failure = Some(key);
        record.outcome.detail = detail;
        self.push(record, None)
    }
}

/// An attempt whose plan is being simulated.
struct InFlight<'r> {
    ticket: usize,
    request: &'r PlanRequest,
    labels: ExecutionLabels,
    record: AttemptRecord,
    started: Instant,
}

/// What verification and recording need besides the attempt.
struct Recorder<'a> {
    task: TaskContext<'a>,
    settings: &'a GenerateSettings,
    knowledge_json: serde_json::Value,
    calibration: CameraCalibration,
    wrist_camera: Option<WristCamera>,
}

impl Recorder<'_> {
    /// Verifies a finished simulation and records it when accepted.
    fn finish(
        &mut self,
        finished: &mut Finished<'_>,
        dataset: &mut DatasetWriter,
        attempt: InFlight<'_>,
        rollout: Result<Rollout, SimulationBackendError>,
    ) -> Result<(), GenerateError> {
        let InFlight {
            request,
            labels,
            mut record,
            started,
            ..
        } = attempt;
        let wall = started.elapsed().as_secs_f64();
        record.outcome.simulation_s = wall;
        record.add_time("simulation", wall);
        let rollout = match rollout {
            Ok(r) => r,
            Err(e) => {
                return finished.fail(
                    record,
                    format!("simulate:{}", sim_reason(&e)),
                    Some(e.to_string()),
                );
            }
        };
        record.outcome.sim_time_s = rollout.sim_time_s;
        record.sim_wall_s = rollout.wall_time_s;
        record.simulated = rollout.status == crate::validate::SimStatus::Completed;

        // verify
        let t = Instant::now();
        let task = self.task;
        let conditions = conditions_for(task, request);
        let verdict = evaluate(task.index, &rollout, &conditions, &self.settings.monitor);
        for (k, n) in verdict.counts() {
            *record.predicate_failures.entry(k).or_default() += n as u64;
        }
        let label_failures = if verdict.accepted {
            verify_labels(task.index, &labels, &rollout)
        } else {
            Vec::new()
        };
        record.add_time("verification", t.elapsed().as_secs_f64());
        for f in &label_failures {
            *record.predicate_failures.entry(f.key()).or_default() += 1;
        }
        let episode_of = |labels: ExecutionLabels, rollout: &Rollout| {
            episode_from_rollout(
                rollout,
                EpisodeContext {
                    task: task.knowledge.instruction.clone(),
                    labels,
                    knowledge: self.knowledge_json.clone(),
                    bindings: bindings_json(request),
                    camera: self.calibration.clone(),
                    wrist_camera: self.wrist_camera.clone(),
                },
                task.index,
            )
        };
        for (stage, failures) in [("verify", &verdict.failures), ("labels", &label_failures)] {
            let Some(first) = failures.first() else {
                continue;
            };
            let mut detail = failures
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join("; ");
            if self.settings.record_failed {
                let t = Instant::now();
                let observed = (stage == "verify")
                    .then(|| verdict.failures.first()?.failure.observed_at_s())
                    .flatten();
                let episode = match observed {
                    Some(t) => episode_of(labels.clone(), &rollout.until(t + FAILED_REPLAY_TAIL_S)),
                    None => episode_of(labels.clone(), &rollout),
                };
                if let Err(e) = dataset.add_failed_attempt(request.candidate as u64, &episode) {
                    detail.push_str(&format!(" (its rollout was not recorded: {e})"));
                }
                record.add_time("recording", t.elapsed().as_secs_f64());
            }
            return finished.fail(record, format!("{stage}:{}", first.key()), Some(detail));
        }

        // record
        let t = Instant::now();
        let mode = labels.mode().id();
        let episode = episode_of(labels, &rollout);
        let entry = dataset.add_attempt(request.candidate as u64, &episode);
        record.add_time("recording", t.elapsed().as_secs_f64());
        match entry {
            Ok(entry) => {
                record.outcome.mode = Some(mode);
                record.outcome.episode = Some(entry.file.clone());
                finished.push(record, Some(&entry))
            }
            Err(e @ DatasetError::InvalidEpisode { .. }) => {
                finished.fail(record, "record:invalid_episode".into(), Some(e.to_string()))
            }
            Err(e) => Err(e.into()),
        }
    }
}

/// Runs every item to a verified, recorded demonstration or a counted failure.
///
/// Plans run here one after another; simulations run on `simulator` (in this process, or on worker
/// processes while the next attempts are planned). Attempts are verified and recorded in attempt order,
/// so the dataset does not depend on which simulation finished first; a verified attempt's episode is
/// `episodes/episode_<attempt>.mcap`. `summary` holds what earlier sessions of the same run recorded
/// (empty for a new run); each attempt finished here is folded into it and handed to `on_attempt` (with its
/// index entry when recorded) as soon as it is finished. `progress` is called when an attempt changes stage
/// and after each attempt finishes. Errors: writing the dataset or `on_attempt` failing
/// ([`GenerateError::Dataset`]) and a worker that cannot be started; the summary is the caller's to write.
#[allow(clippy::too_many_arguments)]
pub fn generate<B: TaskBackend>(
    backend: &mut B,
    task: TaskContext<'_>,
    items: &[RunItem],
    dataset: &mut DatasetWriter,
    simulator: &mut Simulator,
    settings: &GenerateSettings,
    summary: GenerateSummary,
    on_attempt: &mut OnAttempt<'_>,
    mut progress: impl FnMut(&Progress),
) -> Result<GenerateSummary, GenerateError> {
    let run_start = Instant::now();
    let earlier = summary.attempts;
    let mut finished = Finished {
        summary: GenerateSummary {
            task: task.knowledge.task.clone(),
            image_size: settings.image_size,
            rate_hz: settings.rate_hz,
            seed: settings.seed,
            dataset: dataset.dir().to_path_buf(),
            ..summary
        },
        on_attempt,
        done: 0,
    };
    let total = earlier + items.len();
    let camera = settings
        .image_size
        .map(|size| square_camera(&task.index.camera, size));
    let wrist_camera = settings.cameras.wrist_camera(settings.image_size);
    let mut recorder = Recorder {
        task,
        settings,
        knowledge_json: serde_json::to_value(task.knowledge).unwrap_or(serde_json::Value::Null),
        calibration: CameraCalibration::from_scene_camera(
            camera.as_ref().unwrap_or(&task.index.camera),
        ),
        wrist_camera: wrist_camera.clone(),
    };
    let mut in_flight: std::collections::VecDeque<InFlight<'_>> = Default::default();
    let mut report = |finished: &Finished<'_>, stage: Stage| {
        progress(&Progress {
            done: earlier + finished.done,
            total,
            planned: finished.summary.planned,
            verified: finished.summary.verified,
            stage,
        })
    };
    for item in items {
        if interrupted() {
            finished.summary.interrupted = true;
            break;
        }
        let request = match item {
            RunItem::Rejected(r) => {
                finished.fail(
                    AttemptRecord::new(AttemptOutcome::new(r.candidate, None)),
                    r.run_key.clone(),
                    Some(r.detail.clone()),
                )?;
                report(&finished, Stage::Done);
                continue;
            }
            RunItem::Plan(request) => request,
        };
        let labels = labels_for_request(request);
        let mut record = AttemptRecord::new(AttemptOutcome::new(
            request.candidate,
            Some(labels.mode().id()),
        ));
        record.candidate = true;

        // plan
        report(&finished, Stage::Planning);
        let attempt = plan_one(
            backend,
            request,
            &settings.limits,
            &settings.plan,
            settings.seed,
        );
        record.outcome.planning_s = attempt.planning_s;
        record.add_time("planning", attempt.planning_s);
        for (stage, s) in &attempt.time_s {
            record.add_time(&format!("plan.{stage}"), *s);
        }
        let plan = match attempt.result {
            Ok(plan) => plan,
            Err(f) => {
                finished.fail(record, f.run_key(), f.detail)?;
                report(&finished, Stage::Done);
                continue;
            }
        };
        record.planned = true;
        record.trajopt = plan.trajopt.clone();
        if settings.keep_plans {
            finished.summary.plans.push(PlannedCandidate {
                request: request.as_ref().clone(),
                plan: plan.clone(),
            });
        }
        record.outcome.duration_s = Some(plan.trajectory.duration_s());
        record.outcome.path_length_rad = Some(joint_path_length_rad(&plan.trajectory));
        record.outcome.max_jerk = Some(max_jerk_rad_s3(&plan.trajectory));
        // A clearance query that fails leaves the figure out; the attempt goes on to simulation.
        let tc = Instant::now();
        record.outcome.min_clearance_m =
            crate::plan::clearance::min_clearance_in_open_world(backend, request.candidate, &plan)
                .ok()
                .flatten();
        record.add_time("plan.min_clearance", tc.elapsed().as_secs_f64());

        // simulate: make room, then start (or run) this attempt's simulation
        while in_flight.len() >= simulator.capacity() {
            let Some(oldest) = in_flight.pop_front() else {
                break;
            };
            report(&finished, Stage::Simulating);
            let result = simulator.take(oldest.ticket)?;
            recorder.finish(&mut finished, dataset, oldest, result)?;
            report(&finished, Stage::Done);
        }
        let mut sim = SimulationRequest::new(
            request.scene.clone(),
            request.layout.clone(),
            plan.trajectory,
        );
        sim.rate_hz = settings.rate_hz;
        sim.options = settings.sim;
        sim.render = camera.is_some();
        sim.camera = camera.clone();
        sim.wrist_camera = wrist_camera.clone();
        let flight = InFlight {
            ticket: request.candidate,
            request,
            labels,
            record,
            started: Instant::now(),
        };
        report(&finished, Stage::Simulating);
        match simulator.start(flight.ticket, sim)? {
            Some(result) => {
                recorder.finish(&mut finished, dataset, flight, result)?;
                report(&finished, Stage::Done);
            }
            None => in_flight.push_back(flight),
        }
    }
    // the simulations still running: finished unless interrupted (then they are dropped, not counted)
    while let Some(oldest) = in_flight.pop_front() {
        if finished.summary.interrupted || interrupted() {
            finished.summary.interrupted = true;
            break;
        }
        let result = simulator.take(oldest.ticket)?;
        recorder.finish(&mut finished, dataset, oldest, result)?;
        report(&finished, Stage::Done);
    }
    let mut summary = finished.summary;
    if interrupted() {
        summary.interrupted = true;
    }
    summary.finish(run_start.elapsed().as_secs_f64());
    Ok(summary)
}
