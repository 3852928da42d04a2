//! The grasp family: the object held without slipping while the gripper is closed (`grasp_held`), a
//! grasped articulation's handle held while its joint moves (`grasp_held` of the articulation), and no
//! robot contact with an object after the release (`released`, per transport and as a final goal).

use super::failure::Failure;
use super::{layout_at, object_pose, Context};
use crate::validate::rollout::{Rollout, RolloutFrame};

/// Why a grasp condition failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GraspFailure {
    #[error("the gripper grasped {grasps} time(s); grasp {grasp} never happened")]
    NeverGrasped { grasp: usize, grasps: usize },
    #[error("the grasp window is shorter than the settling time")]
    WindowTooShort,
    /// The object moved relative to the TCP by more than the slip limits.
    #[error(
        "{object} moved {:.1} mm / {:.2} rad relative to the gripper (limits {:.1} mm / {:.2} rad), beyond them from t = {beyond_at_s:.2} s, worst at t = {worst_at_s:.2} s",
        .moved_m * 1e3, .moved_rad, .limit_m * 1e3, .limit_rad
    )]
    Slipped {
        object: String,
        moved_m: f64,
        moved_rad: f64,
        limit_m: f64,
        limit_rad: f64,
        /// The first frame past either limit.
        beyond_at_s: f64,
        /// The frame of the largest displacement.
        worst_at_s: f64,
    },
    /// A grasped articulation's joint did not move while the handle was held.
    #[error(
        "{entity}/{joint} moved {moved:.4} while the handle was held, required {required:.4} (from {start:.4} towards {goal:.4})"
    )]
    JointStill {
        entity: String,
        joint: String,
        moved: f64,
        required: f64,
        start: f64,
        goal: f64,
    },
    /// A release was checked for a grasp that never happened.
    #[error("grasp {grasp} never happened")]
    NoSuchGrasp { grasp: usize },
    #[error("the gripper never opened after grasp {grasp} (trajectory ends closed)")]
    NeverOpened { grasp: usize },
    #[error(
        "the robot touches {object} at t = {time_s:.2} s, after the release at {release_s:.2} s"
    )]
    TouchedAfterRelease {
        object: String,
        time_s: f64,
        release_s: f64,
    },
    /// The robot touches the object in the final rest period.
    #[error("the robot touches {object} at t = {time_s:.2} s")]
    TouchedAtEnd { object: String, time_s: f64 },
}

/// Frame index ranges `[start, end)` of the runs of frames with the force grasp on, in order.
pub fn grasp_windows(rollout: &Rollout) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (k, f) in rollout.frames.iter().enumerate() {
        let closed = f.grasping;
        match (closed, start) {
            (true, None) => start = Some(k),
            (false, Some(s)) => {
                out.push((s, k));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push((s, rollout.frames.len()));
    }
    out
}

/// The frames of the `grasp`-th grasp window once the grasp has settled (`grasp_settle_s` after the
/// close command), up to its release: the first of them and all of them.
fn settled_grasp_frames<'r>(
    cx: &Context<'r>,
    grasp: usize,
) -> Result<(&'r RolloutFrame, Vec<&'r RolloutFrame>), Failure> {
    let frames = &cx.rollout.frames;
    let Some(&(start, end)) = cx.windows.get(grasp) else {
        return Err(GraspFailure::NeverGrasped {
            grasp,
            grasps: cx.windows.len(),
        }
        .into());
    };
    let t_ref = frames.get(start).map(|f| f.time_s).unwrap_or(0.0) + cx.options.grasp_settle_s;
    let held: Vec<&RolloutFrame> = frames
        .get(start..end)
        .unwrap_or(&[])
        .iter()
        .filter(|f| f.time_s >= t_ref)
        .collect();
    match held.first() {
        Some(&first) => Ok((first, held)),
        None => Err(GraspFailure::WindowTooShort.into()),
    }
}

/// Between the `grasp`-th close command (after settling) and its release, the object's pose relative to
/// the TCP moves less than the slip thresholds.
pub(super) fn held(cx: &Context<'_>, object: &str, grasp: usize) -> Result<(), Failure> {
    let o = cx.options;
    let (first, held) = settled_grasp_frames(cx, grasp)?;
    let ref_rel = first.world_from_tcp.inverse() * object_pose(first, object)?;
    let mut slip = Slip::from(first.time_s);
    for f in &held {
        let rel = f.world_from_tcp.inverse() * object_pose(f, object)?;
        slip.add(f.time_s, &rel, &ref_rel, o);
    }
    slip.check(object, o)
}

/// The displacement of a held object (or handle) relative to the TCP over a grasp window.
struct Slip {
    worst_m: f64,
    worst_rad: f64,
    worst_at_s: f64,
    beyond_at_s: Option<f64>,
}

impl Slip {
    /// No displacement yet, the window starting at `start_s`.
    fn from(start_s: f64) -> Slip {
        Slip {
            worst_m: 0.0,
            worst_rad: 0.0,
            worst_at_s: start_s,
            beyond_at_s: None,
        }
    }

    /// Adds the frame at `time_s` with the object at `rel` in the TCP frame (`reference` at the start).
    fn add(
        &mut self,
        time_s: f64,
        rel: &nalgebra::Isometry3<f64>,
        reference: &nalgebra::Isometry3<f64>,
        o: &super::MonitorOptions,
    ) {
        let dm = (rel.translation.vector - reference.translation.vector).norm();
        let dr = rel.rotation.angle_to(&reference.rotation);
        if dm > self.worst_m {
            self.worst_at_s = time_s;
        }
        if self.beyond_at_s.is_none() && (dm > o.grasp_slip_m || dr > o.grasp_slip_rad) {
            self.beyond_at_s = Some(time_s);
        }
        self.worst_m = self.worst_m.max(dm);
        self.worst_rad = self.worst_rad.max(dr);
    }

    /// [`GraspFailure::Slipped`] when a frame went past the limits.
    fn check(&self, object: &str, o: &super::MonitorOptions) -> Result<(), Failure> {
        match self.beyond_at_s {
            Some(beyond_at_s) => Err(GraspFailure::Slipped {
                object: object.to_string(),
                moved_m: self.worst_m,
                moved_rad: self.worst_rad,
                limit_m: o.grasp_slip_m,
                limit_rad: o.grasp_slip_rad,
                beyond_at_s,
                worst_at_s: self.worst_at_s,
            }
            .into()),
            None => Ok(()),
        }
    }
}

/// Least part of a grasped articulation's joint travel (`|joint_goal - joint_start|`) that must happen
/// while the handle is held, after the grasp settles (fraction).
pub const HELD_TRAVEL_FRACTION: f64 = 0.5;

/// A grasped articulation: between the `grasp`-th close command (after settling) and its release, the
/// pose of the link `joint` moves (the handle's link, its child) relative to the TCP moves less than the slip thresholds,
/// and the joint travels at least [`HELD_TRAVEL_FRACTION`] of the way from `start` to `goal` meanwhile
/// (the handle was held while the joint moved, not only touched).
pub(super) fn handle_held(
    cx: &Context<'_>,
    entity: &str,
    joint: &str,
    grasp: usize,
    (start, goal): (f64, f64),
) -> Result<(), Failure> {
    let o = cx.options;
    let Some(link) = cx
        .index
        .entity(entity)
        .and_then(|e| e.asset.joints.iter().find(|j| j.name == joint))
        .map(|j| j.child.clone())
    else {
        return Err(Failure::JointMissing {
            entity: entity.to_string(),
            joint: joint.to_string(),
        });
    };
    let link = link.as_str();
    let (first, held) = settled_grasp_frames(cx, grasp)?;
    let tcp_from_link = |f: &RolloutFrame| -> Result<nalgebra::Isometry3<f64>, Failure> {
        let w = cx
            .index
            .world_from_link(&layout_at(f, None), entity, link)?;
        Ok(f.world_from_tcp.inverse() * w)
    };
    let joint_at = |f: &RolloutFrame| -> Result<f64, Failure> {
        f.joint_positions
            .get(entity)
            .and_then(|j| j.get(joint))
            .copied()
            .ok_or_else(|| Failure::JointMissing {
                entity: entity.to_string(),
                joint: joint.to_string(),
            })
    };
    let ref_rel = tcp_from_link(first)?;
    let q0 = joint_at(first)?;
    let towards = (goal - start).signum();
    let (mut slip, mut moved) = (Slip::from(first.time_s), 0.0f64);
    for f in &held {
        slip.add(f.time_s, &tcp_from_link(f)?, &ref_rel, o);
        moved = moved.max((joint_at(f)? - q0) * towards);
    }
    slip.check(&format!("{entity}/{link}"), o)?;
    let required = HELD_TRAVEL_FRACTION * (goal - start).abs();
    if moved < required {
        return Err(GraspFailure::JointStill {
            entity: entity.to_string(),
            joint: joint.to_string(),
            moved,
            required,
            start,
            goal,
        }
        .into());
    }
    Ok(())
}

/// After the `grasp`-th release (and settling), no robot contact with the object.
pub(super) fn released_after(cx: &Context<'_>, object: &str, grasp: usize) -> Result<(), Failure> {
    let frames = &cx.rollout.frames;
    let Some(&(_, end)) = cx.windows.get(grasp) else {
        return Err(GraspFailure::NoSuchGrasp { grasp }.into());
    };
    let Some(release) = frames.get(end) else {
        return Err(GraspFailure::NeverOpened { grasp }.into());
    };
    let t = release.time_s + cx.options.release_settle_s;
    if let Some(f) = frames
        .iter()
        .skip(end)
        .find(|f| f.time_s >= t && f.robot_touches(object, None))
    {
        return Err(GraspFailure::TouchedAfterRelease {
            object: object.to_string(),
            time_s: f.time_s,
            release_s: release.time_s,
        }
        .into());
    }
    Ok(())
}

/// No robot contact with the object in the final `rest_duration_s`.
pub(super) fn released_at_end(cx: &Context<'_>, object: &str) -> Result<(), Failure> {
    let t = cx.last.time_s - cx.options.rest_duration_s;
    match cx
        .rollout
        .frames
        .iter()
        .find(|f| f.time_s >= t && f.robot_touches(object, None))
    {
        Some(f) => Err(GraspFailure::TouchedAtEnd {
            object: object.to_string(),
            time_s: f.time_s,
        }
        .into()),
        None => Ok(()),
    }
}
