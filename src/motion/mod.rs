//! Motion evidence: per-object pose tracks in the source camera frame `C` (the form a FoundationPose-style
//! tracker writes), relative motion ^bT_o(t) = (^C T_b(t))^-1 ^C T_o(t), translations normalised by the source
//! extent and scaled to a target dimension, resampling (linear on translation, slerp on rotation), and motion
//! clips linked to subtasks.
//!
//! A track file (`knowdemo.pose_track/1`, see docs/knowledge-format.md) holds strictly increasing timestamps
//! (seconds of the source video) and poses `camera_from_object` (metres in the tracker's scale; quaternions
//! `[w, x, y, z]`). Quaternions within [`QUATERNION_TOLERANCE`] of unit norm are normalised; others are
//! rejected, as are non-finite numbers, time that does not increase and empty tracks.

mod clip;
mod error;
pub mod evidence;
mod series;
mod track;

pub use clip::{link_motion, load_task_motions, MotionClip};
pub use error::{MotionError, SampleProblem};
pub use series::{interpolate, relative_motion, uniform_times, PoseSeries, TimedPose};
pub use track::{
    PoseSampleFile, PoseTrack, PoseTrackFile, TrackGap, QUATERNION_TOLERANCE, TRACK_FORMAT,
};
