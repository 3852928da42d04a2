//! Per-frame arrays of one episode, as the export writers take them: LeRobot's state, action and label
//! columns, robomimic's observations and MimicGen's `datagen_info`, and the subtask boundaries both use.
//! Pure Rust over [`Episode`]; every array is row-major.

use nalgebra::Isometry3;

use crate::dataset::episode::{Episode, ARM_JOINT_NAMES};

/// Name of the gripper entry of `observation.state` (the finger distance, metres).
pub const GRIPPER_STATE_NAME: &str = "gripper_width";
/// Name of the gripper entry of an action (1 = close, 0 = open).
pub const GRIPPER_ACTION_NAME: &str = "gripper_close";
/// Names of the `eef_delta` action's pose entries: TCP translation (m) and rotation vector (rad), base frame.
pub const EEF_DELTA_NAMES: [&str; 6] = ["dx", "dy", "dz", "drx", "dry", "drz"];

/// What `action` holds (`--action`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ActionKind {
    /// The next frame's 7 joint positions (rad; the last frame repeats its own) and the gripper command.
    JointPosition,
    /// The TCP pose increment to the next frame (translation m, rotation vector rad, base frame) and the
    /// gripper command, as LIBERO's actions.
    EefDelta,
}

impl ActionKind {
    /// The names of the action's entries.
    pub fn names(self) -> Vec<String> {
        let pose: Vec<String> = match self {
            ActionKind::JointPosition => ARM_JOINT_NAMES
                .iter()
                .map(|j| format!("{j}_target"))
                .collect(),
            ActionKind::EefDelta => EEF_DELTA_NAMES.iter().map(|n| (*n).to_owned()).collect(),
        };
        pose.into_iter()
            .chain([GRIPPER_ACTION_NAME.to_owned()])
            .collect()
    }
}

/// The names of `observation.state`'s entries: the 7 arm joints, then the gripper width.
pub fn state_names() -> Vec<String> {
    ARM_JOINT_NAMES
        .iter()
        .map(|j| (*j).to_owned())
        .chain([GRIPPER_STATE_NAME.to_owned()])
        .collect()
}

/// `[T, 8]`: joint positions (rad) and gripper width (m) per frame.
pub fn state(episode: &Episode) -> Vec<f32> {
    episode
        .frames
        .iter()
        .flat_map(|f| {
            f.joint_positions_rad
                .iter()
                .copied()
                .chain([f.gripper_width_m])
                .map(|v| v as f32)
                .collect::<Vec<_>>()
        })
        .collect()
}

/// The names of `observation.environment_state`'s entries: per object of `ids` (in that order) its
/// position `<id>.x`, `<id>.y`, `<id>.z` (m) and orientation quaternion `<id>.qx`, `<id>.qy`, `<id>.qz`,
/// `<id>.qw`; then per articulated joint of `joints` its position, named as the episodes record it
/// (`<entity>/<joint>`, m or rad).
pub fn environment_state_names(ids: &[String], joints: &[String]) -> Vec<String> {
    ids.iter()
        .flat_map(|id| {
            ["x", "y", "z", "qx", "qy", "qz", "qw"]
                .iter()
                .map(move |c| format!("{id}.{c}"))
        })
        .chain(joints.iter().cloned())
        .collect()
}

/// `[x, y, z, qx, qy, qz, qw]` of a pose with the quaternion's sign chosen so that `qw >= 0` (one
/// quaternion per orientation, as the closed loop's observation gives it).
pub fn pos_quat_xyzw_canonical(pose: &Isometry3<f64>) -> [f64; 7] {
    let mut v = pos_quat_xyzw(pose);
    if v[6] < 0.0 {
        for c in &mut v[3..] {
            *c = -*c;
        }
    }
    v
}

/// `[T, 7 n + m]`: per frame, the poses of the objects `ids` (world frame, [`pos_quat_xyzw_canonical`]),
/// then the positions of the scene's articulated joints `joints` (`<entity>/<joint>`); an object the frame
/// has no pose of (absent from the episode's layout) has all seven entries 0, a joint it does not record
/// 0.
pub fn environment_state(episode: &Episode, ids: &[String], joints: &[String]) -> Vec<f32> {
    let mut out = Vec::with_capacity(episode.frames.len() * (7 * ids.len() + joints.len()));
    for frame in &episode.frames {
        for id in ids {
            match frame.world_from_objects.get(id) {
                Some(pose) => out.extend(pos_quat_xyzw_canonical(pose).iter().map(|v| *v as f32)),
                None => out.extend([0.0; 7]),
            }
        }
        for joint in joints {
            let q = frame
                .scene_joint_positions
                .get(joint)
                .copied()
                .unwrap_or(0.0);
            out.push(q as f32);
        }
    }
    out
}

/// `[T, 8]` or `[T, 7]` (see [`ActionKind`]); the gripper entry is 1.0 (close) or 0.0 (open).
pub fn action(episode: &Episode, kind: ActionKind) -> Vec<f32> {
    let frames = &episode.frames;
    let mut out = Vec::with_capacity(frames.len() * 8);
    for (k, frame) in frames.iter().enumerate() {
        match kind {
            ActionKind::JointPosition => {
                let next = frames.get(k + 1).unwrap_or(frame);
                out.extend(next.joint_positions_rad.iter().map(|v| *v as f32));
            }
            ActionKind::EefDelta => {
                let a = &frame.action;
                out.extend(
                    a.translation_m
                        .iter()
                        .chain(a.rotation_vector_rad.iter())
                        .map(|v| *v as f32),
                );
            }
        }
        out.push(if frame.action.gripper_close { 1.0 } else { 0.0 });
    }
    out
}

/// Why an episode's subtask boundaries cannot be placed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BoundaryError {
    /// The gripper closes a different number of times than the labels have grasping subtasks.
    #[error(
        "the gripper closes {closings} time(s), the labels have {grasping} grasping subtask(s)"
    )]
    GraspCount {
        /// Runs of frames with the gripper command closed.
        closings: usize,
        /// Subtasks with a grasp strategy.
        grasping: usize,
    },
}

/// The last frame (inclusive) of each subtask, in label order; the last subtask ends at the last frame.
///
/// The episode records no segment boundaries, so they are placed from the gripper command: every subtask
/// with a grasp strategy holds one run of closed-gripper frames (in order) and ends at the first open frame
/// after it (the release). Subtasks without a grasp (a push) that come before a grasping subtask share the
/// frames from the previous end to that subtask's closing evenly with its approach (n + 1 equal parts for
/// n of them); at the end of the episode they share the remaining frames in n equal parts.
pub fn subtask_ends(episode: &Episode) -> Result<Vec<usize>, BoundaryError> {
    let frames = episode.frames.len();
    let last = frames.saturating_sub(1);
    let mut closed_runs: Vec<(usize, usize)> = Vec::new();
    let mut start = None;
    for (k, frame) in episode.frames.iter().enumerate() {
        match (frame.action.gripper_close, start) {
            (true, None) => start = Some(k),
            (false, Some(s)) => {
                closed_runs.push((s, k));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        closed_runs.push((s, last));
    }
    let subtasks = &episode.labels.subtasks;
    let grasping = subtasks
        .iter()
        .filter(|s| s.grasp_strategy.is_some())
        .count();
    if grasping != closed_runs.len() {
        return Err(BoundaryError::GraspCount {
            closings: closed_runs.len(),
            grasping,
        });
    }
    let mut ends = Vec::with_capacity(subtasks.len());
    let mut runs = closed_runs.iter();
    let mut pending = 0usize; // non-grasping subtasks waiting for their share
    let mut previous_end: Option<usize> = None;
    let share = |ends: &mut Vec<usize>, from: usize, to: usize, n: usize, parts: usize| {
        let span = to.saturating_sub(from);
        for i in 1..=n {
            ends.push(from + span * i / parts);
        }
    };
    for subtask in subtasks {
        if subtask.grasp_strategy.is_none() {
            pending += 1;
            continue;
        }
        let Some(&(closing, release)) = runs.next() else {
            break;
        };
        let from = previous_end.map_or(0, |e| e + 1);
        share(&mut ends, from, closing, pending, pending + 1);
        pending = 0;
        ends.push(release.min(last));
        previous_end = Some(release.min(last));
    }
    if pending > 0 {
        let from = previous_end.map_or(0, |e| e + 1);
        share(&mut ends, from, last, pending, pending);
    }
    if let Some(end) = ends.last_mut() {
        *end = last;
    }
    Ok(ends)
}

/// `[T]`: the position of each frame's subtask in `ends` (as [`subtask_ends`] gives them).
pub fn subtask_positions(frames: usize, ends: &[usize]) -> Vec<usize> {
    (0..frames)
        .map(|k| {
            ends.iter()
                .position(|&e| k <= e)
                .unwrap_or(ends.len().saturating_sub(1))
        })
        .collect()
}

/// `[T]` per subtask: 0 until the subtask's last frame, 1 from then on (MimicGen's subtask termination
/// signal).
pub fn term_signal(frames: usize, end: usize) -> Vec<i64> {
    (0..frames).map(|k| i64::from(k >= end)).collect()
}

/// A pose as a row-major 4x4 homogeneous matrix.
pub fn homogeneous(pose: &Isometry3<f64>) -> [f64; 16] {
    let m = pose.to_homogeneous();
    let mut out = [0.0; 16];
    for (i, v) in out.iter_mut().enumerate() {
        *v = m[(i / 4, i % 4)];
    }
    out
}

/// `[x, y, z, qx, qy, qz, qw]` of a pose (robosuite's quaternion order).
pub fn pos_quat_xyzw(pose: &Isometry3<f64>) -> [f64; 7] {
    let t = pose.translation.vector;
    let q = pose.rotation.quaternion();
    [t.x, t.y, t.z, q.i, q.j, q.k, q.w]
}

/// Gripper command as robosuite's `-1` (open) / `1` (close).
pub fn gripper_sign(close: bool) -> f64 {
    if close {
        1.0
    } else {
        -1.0
    }
}

#[cfg(test)]
mod tests;
