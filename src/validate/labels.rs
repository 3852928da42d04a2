//! Verification of execution labels against a rollout's contacts: the labelled target entity was touched,
//! the labelled contact part was touched (a handle grasp touched the handle), a surface push touched the
//! part and not the handle (unless the handle is the pushed part) with no grasp while it pushed, and the
//! subtasks' first contacts come in the labelled order.

use crate::dataset::{ExecutionLabels, SubtaskLabel};
use crate::knowledge::InteractionMode;
use crate::scene::SceneIndex;

use super::monitor::{Predicate, PredicateFailure};
use super::rollout::{Contact, Rollout};

/// Why a label does not match the rollout's contacts.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LabelFailure {
    #[error("no target entity")]
    NoTarget,
    #[error("the robot never touched {entity}")]
    NeverTouched { entity: String },
    /// The robot touched the target only before the previous subtask's first contact.
    #[error(
        "the robot touched {entity} at t = {time_s:.2} s, only before {previous}'s first contact at {previous_s:.2} s"
    )]
    OnlyBefore {
        entity: String,
        time_s: f64,
        previous: String,
        previous_s: f64,
    },
    #[error("the robot never touched {entity}/{part}")]
    PartNeverTouched { entity: String, part: String },
    #[error("a surface push touched {entity}/handle at t = {time_s:.2} s")]
    PushTouchedHandle { entity: String, time_s: f64 },
    /// The gripper's force grasp was on while a surface push touched its part (a grasp, not a push).
    #[error("a surface push grasped while touching {entity}/{part} at t = {time_s:.2} s")]
    PushGrasped {
        entity: String,
        part: String,
        time_s: f64,
    },
    /// The subtask's first contact comes before the previous subtask's.
    #[error("first contact at t = {time_s:.2} s, before {previous}'s at {previous_s:.2} s")]
    OutOfOrder {
        time_s: f64,
        previous: String,
        previous_s: f64,
    },
}

/// The part a surface push must not touch (unless it is the pushed part).
const HANDLE: &str = "handle";

/// A push's contact ends when the robot has not touched the entity for this long (s).
const PUSH_CONTACT_GAP_S: f64 = 0.3;

/// The first frame time from `from_s` on at which the gripper's force grasp is on while the robot touches
/// `entity`'s `part`, within the contact span that starts at `from_s` (until the robot has not touched
/// `entity` for [`PUSH_CONTACT_GAP_S`]).
fn grasped_while_touching(
    index: &SceneIndex,
    rollout: &Rollout,
    entity: &str,
    part: &str,
    from_s: f64,
) -> Option<f64> {
    let mut last_touch = from_s;
    for f in rollout.frames.iter().filter(|f| f.time_s + 1e-9 >= from_s) {
        let touches_entity = f.robot_touches(entity, None);
        if touches_entity {
            last_touch = f.time_s;
        } else if f.time_s - last_touch > PUSH_CONTACT_GAP_S {
            return None;
        }
        if f.grasping
            && f.contacts
                .iter()
                .any(|c| touches_part(index, c, entity, part))
        {
            return Some(f.time_s);
        }
    }
    None
}

/// Whether a robot contact is with `entity`'s `part` (its collision pieces; a part without named pieces is
/// its whole link).
pub fn touches_part(index: &SceneIndex, contact: &Contact, entity: &str, part: &str) -> bool {
    if !contact.a.is_robot() || contact.b.model != entity {
        return false;
    }
    let Ok(p) = index.part(entity, part) else {
        return false;
    };
    if contact.b.link != p.part.link {
        return false;
    }
    if p.part.collisions.is_empty() {
        return true;
    }
    let Some(link) = p.entity.asset.links.get(&p.part.link) else {
        return false;
    };
    p.part
        .collisions
        .iter()
        .filter_map(|k| link.collisions.get(*k))
        .any(|c| c.name == contact.b.geometry)
}

fn first_touch(
    index: &SceneIndex,
    rollout: &Rollout,
    entity: &str,
    part: Option<&str>,
    after_s: f64,
) -> Option<f64> {
    rollout
        .frames
        .iter()
        .filter(|f| f.time_s + 1e-9 >= after_s)
        .find(|f| {
            f.contacts.iter().any(|c| match part {
                Some(p) => touches_part(index, c, entity, p),
                None => c.a.is_robot() && c.b.model == entity,
            })
        })
        .map(|f| f.time_s)
}

/// Checks each subtask label against the rollout; an empty list means the labels are verified.
pub fn verify_labels(
    index: &SceneIndex,
    labels: &ExecutionLabels,
    rollout: &Rollout,
) -> Vec<PredicateFailure> {
    let mut failures = Vec::new();
    let mut fail = |subtask: &str, predicate: Predicate, failure: LabelFailure| {
        failures.push(PredicateFailure {
            subtask: subtask.to_string(),
            predicate,
            failure: failure.into(),
        })
    };
    let mut previous: Option<(String, f64)> = None;
    for label in &labels.subtasks {
        let Some(entity) = label.target_entities.first() else {
            fail(
                &label.subtask,
                Predicate::LabelTarget,
                LabelFailure::NoTarget,
            );
            continue;
        };
        // A subtask's contact is looked for from the previous subtask's first contact on, so that two
        // subtasks touching the same part (a handle opened, then closed) are told apart by time.
        let after_s = previous.as_ref().map_or(f64::NEG_INFINITY, |(_, t)| *t);
        let Some(t_entity) = first_touch(index, rollout, entity, None, after_s) else {
            match (
                &previous,
                first_touch(index, rollout, entity, None, f64::NEG_INFINITY),
            ) {
                (Some((prev, t_prev)), Some(t)) => fail(
                    &label.subtask,
                    Predicate::LabelSubtaskOrder,
                    LabelFailure::OnlyBefore {
                        entity: entity.clone(),
                        time_s: t,
                        previous: prev.clone(),
                        previous_s: *t_prev,
                    },
                ),
                _ => fail(
                    &label.subtask,
                    Predicate::LabelTarget,
                    LabelFailure::NeverTouched {
                        entity: entity.clone(),
                    },
                ),
            }
            continue;
        };
        let has_part = index.part(entity, &label.contact_part).is_ok();
        let t_part = if has_part {
            first_touch(index, rollout, entity, Some(&label.contact_part), after_s)
        } else {
            None
        };
        if has_part && t_part.is_none() {
            fail(
                &label.subtask,
                Predicate::LabelContactPart,
                LabelFailure::PartNeverTouched {
                    entity: entity.clone(),
                    part: label.contact_part.clone(),
                },
            );
        }
        if label.interaction_mode == InteractionMode::SurfacePush.name()
            && label.contact_part != HANDLE
        {
            if let Some(t) = index
                .part(entity, HANDLE)
                .ok()
                .and_then(|_| first_touch(index, rollout, entity, Some(HANDLE), after_s))
            {
                fail(
                    &label.subtask,
                    Predicate::LabelInteractionMode,
                    LabelFailure::PushTouchedHandle {
                        entity: entity.clone(),
                        time_s: t,
                    },
                );
            }
        }
        if label.interaction_mode == InteractionMode::SurfacePush.name() {
            if let Some(t) = t_part.and_then(|from| {
                grasped_while_touching(index, rollout, entity, &label.contact_part, from)
            }) {
                fail(
                    &label.subtask,
                    Predicate::LabelInteractionMode,
                    LabelFailure::PushGrasped {
                        entity: entity.clone(),
                        part: label.contact_part.clone(),
                        time_s: t,
                    },
                );
            }
        }
        let t = t_part.unwrap_or(t_entity);
        if let Some((prev, t_prev)) = &previous {
            if t + 1e-9 < *t_prev {
                fail(
                    &label.subtask,
                    Predicate::LabelSubtaskOrder,
                    LabelFailure::OutOfOrder {
                        time_s: t,
                        previous: prev.clone(),
                        previous_s: *t_prev,
                    },
                );
            }
        }
        previous = Some((label.subtask.clone(), t));
    }
    failures
}

/// The execution labels a candidate claims, from its plan request: per step in execution order, the
/// targets (a transport's object and destination entity, an articulation's entity), the contact part,
/// interaction mode and grasp strategy of its `contact.<subtask>` label (`part/mode[/strategy]`, see
/// `resolve::Alternative::label`). Steps without a contact label fall back to what the step itself says.
pub fn labels_for_request(request: &crate::plan::request::PlanRequest) -> ExecutionLabels {
    use crate::plan::request::{ArticulationMode, Step};
    let subtasks = request
        .steps
        .iter()
        .map(|step| {
            let subtask = step.subtask().to_string();
            let contact = request.labels.get(&format!("contact.{subtask}"));
            let mut parts = contact.map(|c| c.split('/')).into_iter().flatten();
            let (part, mode, strategy) = (parts.next(), parts.next(), parts.next());
            let (targets, fallback_part, fallback_mode, fallback_strategy) = match step {
                Step::Transport(t) => {
                    let mut targets = vec![t.object.clone()];
                    if let Some(d) = request.labels.get(&format!("destination.{subtask}")) {
                        let entity = d.split('/').next().unwrap_or(d).to_string();
                        if !targets.contains(&entity) {
                            targets.push(entity);
                        }
                    }
                    (
                        targets,
                        "body",
                        InteractionMode::GraspTransport.name(),
                        Some("body"),
                    )
                }
                Step::Articulate(a) => match a.mode {
                    ArticulationMode::Grasped => (
                        vec![a.entity.clone()],
                        HANDLE,
                        InteractionMode::GraspedArticulation.name(),
                        Some(HANDLE),
                    ),
                    ArticulationMode::Push => (
                        vec![a.entity.clone()],
                        "front_panel",
                        InteractionMode::SurfacePush.name(),
                        None,
                    ),
                },
            };
            SubtaskLabel {
                subtask,
                target_entities: targets,
                contact_part: part.unwrap_or(fallback_part).to_string(),
                interaction_mode: mode.unwrap_or(fallback_mode).to_string(),
                grasp_strategy: match (contact, strategy) {
                    (Some(_), s) => s.map(str::to_string),
                    (None, _) => fallback_strategy.map(str::to_string),
                },
            }
        })
        .collect();
    ExecutionLabels { subtasks }
}
