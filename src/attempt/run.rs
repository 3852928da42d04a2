//! The records of a candidate run: its options, the admissible combinations, each attempt with its
//! outcome (a candidate's planning request and what each step chose, or the rejection) and the counts.

use std::collections::BTreeMap;
use std::path::PathBuf;

use nalgebra::{Isometry3, Point3};
use serde::{Serialize, Serializer};

use super::rejection::{Rejection, ScreenFailure};
use crate::operators::waypoints::WaypointSource;
use crate::plan::request::PlanRequest;
use crate::resolve::{ChoicePoint, Grounding, PlacementCondition};
use crate::sampling::{ApproachCone, Grasp, SamplingStats};

/// Options of a candidate run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CandidateConfig {
    /// The attempt budget B.
    pub budget: usize,
    /// The run seed.
    pub seed: u64,
    /// Task guidance of approach rules (off: the paper's grasp ablation).
    pub guidance: bool,
    /// Keep only the demonstrated contacts and the observed order (the reference-only baseline).
    pub reference_only: bool,
}

impl Default for CandidateConfig {
    fn default() -> Self {
        CandidateConfig {
            budget: 20,
            seed: 0,
            guidance: true,
            reference_only: false,
        }
    }
}

/// One admissible (alternative combination x order) pair.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Combination {
    pub index: usize,
    /// The chosen alternative index per choice point (in choice-point order); `None` for a drawn point.
    pub choices: Vec<Option<usize>>,
    pub order: Vec<String>,
    /// The execution mode label: contact strategies and order.
    pub label: String,
}

/// A pair screened out before any sampling; `reason` is serialised as its text.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScreenedOut {
    pub label: String,
    #[serde(serialize_with = "as_text")]
    pub reason: ScreenFailure,
}

fn as_text<S: Serializer>(reason: &ScreenFailure, serializer: S) -> Result<S::Ok, S::Error> {
    serializer.collect_str(reason)
}

/// The grasp chosen for a transport.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GraspChoice {
    pub grasp: Grasp,
    pub world_from_gripper: Isometry3<f64>,
    /// The cone the grasp was sampled in and the angle of its approach to the cone axis (radians).
    pub cone: ApproachCone,
    pub approach_angle_rad: f64,
    /// Grasps that passed every filter in this attempt.
    pub admissible: usize,
}

/// What one step of a candidate chose.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepSummary {
    pub subtask: String,
    pub alternative: String,
    pub strategy: Option<String>,
    /// The approach rule name used.
    pub approach: String,
    pub grasp: Option<GraspChoice>,
    /// The destination entity and the placement (transport).
    pub destination: Option<String>,
    pub world_from_object_goal: Option<Isometry3<f64>>,
    /// The contact position in the part frame (articulation).
    pub contact_in_part: Option<Point3<f64>>,
    pub joint: Option<(f64, f64)>,
    pub waypoints: usize,
    pub waypoint_source: Option<WaypointSource>,
}

/// A candidate: the planning request and what it chose.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Candidate {
    pub request: PlanRequest,
    pub steps: Vec<StepSummary>,
}

/// The outcome of one attempt.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "outcome", rename_all = "snake_case")]
pub enum Outcome {
    Candidate(Box<Candidate>),
    Rejected(Rejection),
}

/// One attempt of the loop.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Attempt {
    pub index: usize,
    pub combination: usize,
    pub seed: u64,
    pub layout_seed: u64,
    /// Continuous conditions noted at x0 (checked later in simulation), e.g. a joint below its bound.
    pub notes: Vec<String>,
    /// What was drawn for the drawn choice points (guidance off), recorded even when rejected.
    pub drawn: Vec<DrawnChoice>,
    pub outcome: Outcome,
}

/// A strategy and approach rule drawn uniformly for one choice point (guidance off).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DrawnChoice {
    pub subtask: String,
    pub alternative: String,
    pub strategy: Option<String>,
    /// The approach rule's name.
    pub approach: String,
}

/// A whole run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CandidateRun {
    pub task: String,
    pub scene: PathBuf,
    pub config: CandidateConfig,
    pub grounding: Grounding,
    pub choice_points: Vec<ChoicePoint>,
    pub placements: Vec<PlacementCondition>,
    /// Topological orders of S (from the knowledge).
    pub topological_orders: Vec<Vec<String>>,
    /// Orders that survive symbolic propagation for at least one combination.
    pub admissible_orders: Vec<Vec<String>>,
    pub final_goals: Vec<String>,
    pub combinations: Vec<Combination>,
    pub screened_out: Vec<ScreenedOut>,
    pub attempts: Vec<Attempt>,
    /// Rejections counted by stage, then reason code.
    pub rejections: BTreeMap<String, BTreeMap<String, u64>>,
    /// Grasp-sampler counts over the run.
    pub grasp_sampling: SamplingStats,
}

impl CandidateRun {
    /// The candidates (attempts that gave a request).
    pub fn candidates(&self) -> impl Iterator<Item = (&Attempt, &Candidate)> {
        self.attempts.iter().filter_map(|a| match &a.outcome {
            Outcome::Candidate(c) => Some((a, c.as_ref())),
            Outcome::Rejected(_) => None,
        })
    }
}
