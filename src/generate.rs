//! Demonstration generation (the paper's Algorithm 1 end to end): every attempt's candidate is planned
//! ([`crate::plan::run::plan_one`]), its timed plan simulated in Drake from the attempt's x0
//! ([`crate::backend::simulation::simulate`]), accepted by the subtask monitors and the knowledge's final
//! goals ([`crate::validate`]), its execution labels verified against the contacts, and the accepted
//! rollout recorded as an MCAP episode of the dataset ([`crate::dataset::DatasetWriter`]).
//!
//! Failures are counted per attempt under one key, the first thing that went wrong, by stage:
//! `<sampling stage>:<code>` (rejected before planning), `plan:<segment>:<reason>`, `plan:check:limits`,
//! `simulate:<reason>` (a Python fault), `verify:<subtask>/<predicate>` (the first failed monitor),
//! `labels:<subtask>/<predicate>`, `record:<reason>`. Every failed monitor is also counted under
//! [`GenerateSummary::predicate_failures`]. A failure inside one attempt never stops the run; Ctrl-C does,
//! after which the episodes recorded so far stay in the dataset and the summary says `interrupted`.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use serde::Serialize;

use crate::backend::simulation::SimulationBackendError;
use crate::backend::workers::{Simulator, WorkerError};
use crate::dataset::{CameraCalibration, DatasetError, DatasetWriter, ExecutionLabels};
use crate::knowledge::Knowledge;
use crate::plan::limits::JointLimits;
use crate::plan::request::PlanRequest;
use crate::plan::run::{plan_one, quantile, RunItem};
use crate::plan::task::{TaskBackend, TaskPlanOptions};
use crate::resolve::Grounding;
use crate::scene::SceneIndex;
use crate::validate::{
    conditions_from_request, episode_from_rollout, evaluate, goal_conditions, goals_for_request,
    labels_for_request, square_camera, verify_labels, EpisodeContext, MonitorOptions, Rollout,
    SimulationOptions, SimulationRequest,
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
    /// Side of the square RGB images from the task's fixed camera; `None`: no images.
    pub image_size: Option<u32>,
    /// The run seed (planner randomness per candidate derives from it and the candidate index).
    pub seed: u64,
}

impl Default for GenerateSettings {
    fn default() -> Self {
        GenerateSettings {
            limits: JointLimits::panda(),
            plan: TaskPlanOptions::default(),
            monitor: MonitorOptions::default(),
            sim: SimulationOptions::default(),
            rate_hz: 10.0,
            image_size: Some(224),
            seed: 0,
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
#[derive(Debug, Clone, PartialEq, Serialize)]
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
        }
    }
}

/// The run's summary (`DIR/summary.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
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
}

/// Where a run is, for progress displays.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    pub done: usize,
    pub total: usize,
    pub planned: usize,
    pub verified: usize,
    /// What the current attempt is doing (`planning`, `simulating`, ...), or `done`.
    pub stage: &'static str,
}

/// Errors that stop a run: the dataset cannot be written, a simulation worker cannot be started.
#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(transparent)]
    Workers(#[from] WorkerError),
}

fn sim_reason(e: &SimulationBackendError) -> String {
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
fn bindings_json(request: &PlanRequest) -> serde_json::Value {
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

/// Counts a failed attempt under `key` (under `interrupted` when Ctrl-C was pressed: an interrupt inside a
/// call may surface as that call's failure).
fn fail(
    summary: &mut GenerateSummary,
    mut outcome: AttemptOutcome,
    key: String,
    detail: Option<String>,
) {
    let key = if knowdemo_ffi::interrupted() {
        "interrupted".to_string()
    } else {
        key
    };
    *summary.failures.entry(key.clone()).or_default() += 1;
    outcome.failure = Some(key);
    outcome.detail = detail;
    summary.outcomes.push(outcome);
}

fn add_time(summary: &mut GenerateSummary, stage: &str, s: f64) {
    *summary.time_s.entry(stage.to_string()).or_default() += s;
}

/// An attempt whose plan is being simulated.
struct InFlight<'r> {
    ticket: usize,
    request: &'r PlanRequest,
    labels: ExecutionLabels,
    outcome: AttemptOutcome,
    started: Instant,
}

/// What verification and recording need besides the attempt.
struct Recorder<'a> {
    task: TaskContext<'a>,
    settings: &'a GenerateSettings,
    knowledge_json: serde_json::Value,
    calibration: CameraCalibration,
    sim_time_s: f64,
    sim_wall_s: f64,
}

impl Recorder<'_> {
    /// Verifies a finished simulation and records it when accepted.
    fn finish(
        &mut self,
        summary: &mut GenerateSummary,
        dataset: &mut DatasetWriter,
        attempt: InFlight<'_>,
        rollout: Result<Rollout, SimulationBackendError>,
    ) -> Result<(), GenerateError> {
        let InFlight {
            request,
            labels,
            mut outcome,
            started,
            ..
        } = attempt;
        let wall = started.elapsed().as_secs_f64();
        outcome.simulation_s = wall;
        add_time(summary, "simulation", wall);
        let rollout = match rollout {
            Ok(r) => r,
            Err(e) => {
                fail(
                    summary,
                    outcome,
                    format!("simulate:{}", sim_reason(&e)),
                    Some(e.to_string()),
                );
                return Ok(());
            }
        };
        outcome.sim_time_s = rollout.sim_time_s;
        self.sim_time_s += rollout.sim_time_s;
        self.sim_wall_s += rollout.wall_time_s;
        if rollout.status == crate::validate::SimStatus::Completed {
            summary.simulated += 1;
        }

        // verify
        let t = Instant::now();
        let task = self.task;
        let mut conditions = conditions_from_request(request);
        conditions.extend(goal_conditions(&goals_for_request(
            task.knowledge,
            task.grounding,
            task.index,
            request,
        )));
        let verdict = evaluate(task.index, &rollout, &conditions, &self.settings.monitor);
        for (k, n) in verdict.counts() {
            *summary.predicate_failures.entry(k).or_default() += n as u64;
        }
        let label_failures = if verdict.accepted {
            verify_labels(task.index, &labels, &rollout)
        } else {
            Vec::new()
        };
        add_time(summary, "verification", t.elapsed().as_secs_f64());
        for (stage, failures) in [("verify", &verdict.failures), ("labels", &label_failures)] {
            let Some(first) = failures.first() else {
                continue;
            };
            if stage == "labels" {
                for f in failures {
                    *summary
                        .predicate_failures
                        .entry(format!("{}/{}", f.subtask, f.predicate))
                        .or_default() += 1;
                }
            }
            let detail = failures
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join("; ");
            fail(
                summary,
                outcome,
                format!("{stage}:{}/{}", first.subtask, first.predicate),
                Some(detail),
            );
            return Ok(());
        }

        // record
        let t = Instant::now();
        let mode = labels.mode().id();
        let episode = episode_from_rollout(
            &rollout,
            EpisodeContext {
                task: task.knowledge.instruction.clone(),
                labels,
                knowledge: self.knowledge_json.clone(),
                bindings: bindings_json(request),
                camera: self.calibration.clone(),
            },
            task.index,
        );
        let entry = dataset.add(&episode);
        add_time(summary, "recording", t.elapsed().as_secs_f64());
        match entry {
            Ok(entry) => {
                summary.verified += 1;
                *summary.modes.entry(mode).or_default() += 1;
                outcome.episode = Some(entry.file);
                summary.outcomes.push(outcome);
            }
            Err(e @ DatasetError::InvalidEpisode { .. }) => {
                fail(
                    summary,
                    outcome,
                    "record:invalid_episode".into(),
                    Some(e.to_string()),
                );
            }
            Err(e) => return Err(e.into()),
        }
        Ok(())
    }
}

/// Runs every item to a verified, recorded demonstration or a counted failure.
///
/// Plans run here one after another; simulations run on `simulator` (in this process, or on worker
/// processes while the next attempts are planned). Attempts are verified and recorded in attempt order,
/// so the dataset does not depend on which simulation finished first. `progress` is called when an
/// attempt changes stage and after each attempt finishes. Errors: only writing the dataset
/// ([`GenerateError::Dataset`]) and a worker that cannot be started; the summary is the caller's to write.
pub fn generate<B: TaskBackend>(
    backend: &mut B,
    task: TaskContext<'_>,
    items: &[RunItem],
    dataset: &mut DatasetWriter,
    simulator: &mut Simulator,
    settings: &GenerateSettings,
    mut progress: impl FnMut(&Progress),
) -> Result<GenerateSummary, GenerateError> {
    let run_start = Instant::now();
    let mut summary = GenerateSummary {
        task: task.knowledge.task.clone(),
        attempts: items.len(),
        image_size: settings.image_size,
        rate_hz: settings.rate_hz,
        seed: settings.seed,
        dataset: dataset.dir().to_path_buf(),
        ..GenerateSummary::default()
    };
    let camera = settings
        .image_size
        .map(|size| square_camera(&task.index.camera, size));
    let mut recorder = Recorder {
        task,
        settings,
        knowledge_json: serde_json::to_value(task.knowledge).unwrap_or(serde_json::Value::Null),
        calibration: CameraCalibration::from_scene_camera(
            camera.as_ref().unwrap_or(&task.index.camera),
        ),
        sim_time_s: 0.0,
        sim_wall_s: 0.0,
    };
    let mut planning_times = Vec::new();
    let mut in_flight: std::collections::VecDeque<InFlight<'_>> = Default::default();
    let mut finished = 0usize;
    let mut report = |summary: &GenerateSummary, done: usize, stage: &'static str| {
        progress(&Progress {
            done,
            total: items.len(),
            planned: summary.planned,
            verified: summary.verified,
            stage,
        })
    };
    for item in items {
        if knowdemo_ffi::interrupted() {
            summary.interrupted = true;
            break;
        }
        let request = match item {
            RunItem::Rejected(r) => {
                fail(
                    &mut summary,
                    AttemptOutcome::new(r.candidate, None),
                    r.key.clone(),
                    Some(r.detail.clone()),
                );
                finished += 1;
                report(&summary, finished, "done");
                continue;
            }
            RunItem::Plan(request) => request,
        };
        summary.candidates += 1;
        let labels = labels_for_request(request);
        let mut outcome = AttemptOutcome::new(request.candidate, Some(labels.mode().id()));

        // plan
        report(&summary, finished, "planning");
        let attempt = plan_one(
            backend,
            request,
            &settings.limits,
            &settings.plan,
            settings.seed,
        );
        outcome.planning_s = attempt.planning_s;
        planning_times.push(attempt.planning_s);
        add_time(&mut summary, "planning", attempt.planning_s);
        for (stage, s) in &attempt.time_s {
            add_time(&mut summary, &format!("plan.{stage}"), *s);
        }
        let plan = match attempt.result {
            Ok(plan) => plan,
            Err(f) => {
                fail(&mut summary, outcome, format!("plan:{}", f.key), f.detail);
                finished += 1;
                report(&summary, finished, "done");
                continue;
            }
        };
        summary.planned += 1;
        outcome.duration_s = Some(plan.trajectory.duration_s());
        outcome.path_length_rad = Some(crate::study::metrics::joint_path_length_rad(
            &plan.trajectory,
        ));
        outcome.max_jerk = Some(crate::study::metrics::max_jerk_rad_s3(&plan.trajectory));

        // simulate: make room, then start (or run) this attempt's simulation
        while in_flight.len() >= simulator.capacity() {
            let Some(oldest) = in_flight.pop_front() else {
                break;
            };
            report(&summary, finished, "simulating");
            let result = simulator.take(oldest.ticket)?;
            recorder.finish(&mut summary, dataset, oldest, result)?;
            finished += 1;
            report(&summary, finished, "done");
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
        let flight = InFlight {
            ticket: request.candidate,
            request,
            labels,
            outcome,
            started: Instant::now(),
        };
        report(&summary, finished, "simulating");
        match simulator.start(flight.ticket, sim)? {
            Some(result) => {
                recorder.finish(&mut summary, dataset, flight, result)?;
                finished += 1;
                report(&summary, finished, "done");
            }
            None => in_flight.push_back(flight),
        }
    }
    // the simulations still running: finished unless interrupted (then they are dropped, not counted)
    while let Some(oldest) = in_flight.pop_front() {
        if summary.interrupted || knowdemo_ffi::interrupted() {
            summary.interrupted = true;
            break;
        }
        let result = simulator.take(oldest.ticket)?;
        recorder.finish(&mut summary, dataset, oldest, result)?;
        finished += 1;
        report(&summary, finished, "done");
    }
    if knowdemo_ffi::interrupted() {
        summary.interrupted = true;
    }
    summary.attempts = finished;
    summary.outcomes.sort_by_key(|o| o.attempt);
    let total = run_start.elapsed().as_secs_f64();
    summary.planning_median_s = quantile(&planning_times, 0.5);
    summary.verified_fraction_of_plans =
        (summary.planned > 0).then(|| summary.verified as f64 / summary.planned as f64);
    summary.verified_per_minute = (total > 0.0).then(|| summary.verified as f64 * 60.0 / total);
    summary.real_time_factor =
        (recorder.sim_wall_s > 0.0).then(|| recorder.sim_time_s / recorder.sim_wall_s);
    Ok(summary)
}
