//! The attempt stage (paper, Algorithm 1 lines 2-8 up to planning): after resolution and the operators,
//! the round-robin loop over the admissible (alternative combination x order) pairs within the attempt
//! budget; per attempt x0, contacts, grasps, placements and the operators' waypoints, built into a
//! [`crate::plan::request::PlanRequest`] or rejected with a typed reason.
//!
//! - [`candidates`]: [`generate_candidates`], the loop, the per-attempt seeds and the rejection counts.
//! - [`enumerate`]: the admissible pairs, screened symbolically before any sampling.
//! - [`outcome`]: one attempt: x0, the drawn choices, the symbolic check at x0, then the steps in order.
//! - [`transport`] (with [`place`] and [`clip`]) and [`articulate`]: the two kinds of step.
//! - [`object`]: the carried objects' meshes, grasp samplers and contact constraints; [`context`]: what
//!   the steps share.
//! - [`rejection`]: the typed reasons and their counted keys; [`run`]: the records of a run;
//!   [`tunables`]: sample counts and distances.
//! - [`report`]: the text form of a run (the `knowdemo candidates` output and the golden files);
//!   [`items`]: a run as the planner's work list.

mod articulate;
pub mod candidates;
mod clip;
mod context;
mod enumerate;
pub mod items;
mod object;
mod outcome;
mod place;
pub mod rejection;
pub mod report;
pub mod run;
mod transport;
pub mod tunables;

pub use candidates::{
    attempt_seed, generate_candidates, generate_candidates_with_clips, splitmix64,
};
pub use items::run_items;
pub use rejection::{PlaceFailure, Rejection, RejectionReason, ScreenFailure, Stage};
pub use run::{
    Attempt, Candidate, CandidateConfig, CandidateRun, Combination, DrawnChoice, GraspChoice,
    Outcome, ScreenedOut, StepSummary,
};
