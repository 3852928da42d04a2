//! The articulation family: a joint at its goal (`joint_state`, a target or a range) and the gripper
//! touching an articulated entity only on its allowed links (`contact_allowed`).

use std::collections::BTreeMap;

use super::failure::Failure;
use super::Context;
use crate::scene::SceneIndex;
use crate::validate::rollout::RolloutFrame;

/// Why an articulation condition failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArticulationFailure {
    #[error("{entity}/{joint} ends at {q:.4}, target {target:.4} +- {tolerance:.4}")]
    OffTarget {
        entity: String,
        joint: String,
        q: f64,
        target: f64,
        tolerance: f64,
    },
    /// A joint that moves again later never came within the tolerance of its target.
    #[error(
        "{entity}/{joint} came closest to its target {target:.4} at {closest:.4} (tolerance {tolerance:.4})"
    )]
    NeverReached {
        entity: String,
        joint: String,
        target: f64,
        closest: f64,
        tolerance: f64,
    },
    #[error("{entity}/{joint} ends at {q:.4}, required in [{}, {}]", bound(.min), bound(.max))]
    OutOfRange {
        entity: String,
        joint: String,
        q: f64,
        min: Option<f64>,
        max: Option<f64>,
    },
    /// The robot touched a link of the entity that is not allowed (the first such link, by name).
    #[error("the robot touched {link} at t = {time_s:.2} s (allowed: {})", .allowed.join(", "))]
    ForbiddenContact {
        link: String,
        time_s: f64,
        allowed: Vec<String>,
    },
    #[error("the robot never touched {}", .allowed.join(", "))]
    NoAllowedContact { allowed: Vec<String> },
}

fn bound(b: &Option<f64>) -> String {
    b.map_or("-".to_string(), |v| format!("{v:.4}"))
}

fn joint_position(frame: &RolloutFrame, entity: &str, joint: &str) -> Result<f64, Failure> {
    frame
        .joint_positions
        .get(entity)
        .and_then(|j| j.get(joint))
        .copied()
        .ok_or_else(|| Failure::JointMissing {
            entity: entity.to_string(),
            joint: joint.to_string(),
        })
}

/// `entity`'s `joint` within `tolerance` of `target` at `frame`.
pub(super) fn joint_at(
    frame: &RolloutFrame,
    entity: &str,
    joint: &str,
    target: f64,
    tolerance: f64,
) -> Result<(), Failure> {
    let q = joint_position(frame, entity, joint)?;
    if (q - target).abs() > tolerance {
        return Err(ArticulationFailure::OffTarget {
            entity: entity.to_string(),
            joint: joint.to_string(),
            q,
            target,
            tolerance,
        }
        .into());
    }
    Ok(())
}

/// The joint within the joint tolerance of `target` at some frame.
pub(super) fn joint_reached_once(
    cx: &Context<'_>,
    entity: &str,
    joint: &str,
    target: f64,
) -> Result<(), Failure> {
    let (frames, tolerance) = (&cx.rollout.frames, cx.options.joint_tolerance);
    if frames
        .iter()
        .any(|f| joint_at(f, entity, joint, target, tolerance).is_ok())
    {
        return Ok(());
    }
    let closest = frames
        .iter()
        .filter_map(|f| f.joint_positions.get(entity)?.get(joint).copied())
        .min_by(|a, b| (a - target).abs().total_cmp(&(b - target).abs()));
    Err(match closest {
        Some(q) => ArticulationFailure::NeverReached {
            entity: entity.to_string(),
            joint: joint.to_string(),
            target,
            closest: q,
            tolerance,
        }
        .into(),
        None => Failure::JointMissing {
            entity: entity.to_string(),
            joint: joint.to_string(),
        },
    })
}

/// `entity`'s `joint` at the end at least `min` and at most `max`.
pub(super) fn joint_in_range(
    cx: &Context<'_>,
    entity: &str,
    joint: &str,
    min: Option<f64>,
    max: Option<f64>,
) -> Result<(), Failure> {
    let q = joint_position(cx.last, entity, joint)?;
    if min.is_some_and(|m| q < m) || max.is_some_and(|m| q > m) {
        return Err(ArticulationFailure::OutOfRange {
            entity: entity.to_string(),
            joint: joint.to_string(),
            q,
            min,
            max,
        }
        .into());
    }
    Ok(())
}

/// The robot touched `entity` only on `allowed` links (`entity/link`), and touched one of them.
pub(super) fn contact_allowed(
    cx: &Context<'_>,
    entity: &str,
    allowed: &[String],
) -> Result<(), Failure> {
    let mut touched_allowed = false;
    let mut forbidden = BTreeMap::new();
    for f in &cx.rollout.frames {
        for c in f
            .contacts
            .iter()
            .filter(|c| c.a.is_robot() && c.b.model == *entity)
        {
            let label = format!("{}/{}", c.b.model, c.b.link);
            if allowed.contains(&label) {
                touched_allowed = true;
            } else {
                forbidden.entry(label).or_insert(f.time_s);
            }
        }
    }
    if let Some((link, t)) = forbidden.into_iter().next() {
        return Err(ArticulationFailure::ForbiddenContact {
            link,
            time_s: t,
            allowed: allowed.to_vec(),
        }
        .into());
    }
    if !touched_allowed {
        return Err(ArticulationFailure::NoAllowedContact {
            allowed: allowed.to_vec(),
        }
        .into());
    }
    Ok(())
}

/// A joint's position as a fraction of its range (0 at the lower limit, 1 at the upper), for open/closed
/// goals; `None` when the entity or joint is unknown or has no limits.
pub fn joint_fraction(index: &SceneIndex, entity: &str, joint: &str, q: f64) -> Option<f64> {
    let e = index.entity(entity)?;
    let j = e.asset.joints.iter().find(|j| j.name == joint)?;
    let l = j.limits.as_ref()?;
    let range = l.upper - l.lower;
    (range > 0.0).then(|| (q - l.lower) / range)
}
