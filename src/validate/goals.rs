//! The knowledge's goal conditions as simulation monitors: each subtask's goal atoms and `after`
//! conditions, bound to scene entities through the grounding, become [`Goal`]s of the [`FINAL_GOAL`]
//! subtask (see [`goals_for_request`]).
//!
//! Which atoms are final: those of every subtask that no later subtask of the observed order restates
//! for the same predicate and the same entities (an opened drawer that a later subtask closes is not a
//! final goal: the closing's goal replaces it). Where the candidate chose another entity than the
//! grounding's primary one for a transport's destination (which plate), its choice is used.
//!
//! The mapping: `containment(o, r)` and `relative_placement(o, r, in)` -> [`Goal::Contained`];
//! `relative_placement(o, r, on)` -> [`Goal::OnSupport`]; `joint_state(j)` -> [`Goal::JointRange`] (the
//! atom's `min`/`max`, else 10 % / 2 % of the joint's range for open / closed); `orientation(o,
//! upright)` -> [`Goal::Upright`]; `release(o)` -> [`Goal::Released`]; `gripper_clearance(gripper, r)`
//! -> [`Goal::GripperClear`] (a part) or [`Goal::GripperClearOf`] (a whole object). The other relations
//! (`above`, `below`, `near`) and non-upright orientations have no final-state monitor and are left to
//! the per-step conditions ([`super::conditions_from_request`]).
//!
//! [`FINAL_GOAL`]: super::FINAL_GOAL

use std::collections::BTreeMap;

use crate::knowledge::{
    Atom, JointState, Knowledge, OrientationKind, Predicate, SpatialRelation, Subtask, GRIPPER_ROLE,
};
use crate::plan::request::{PlanRequest, Step};
use crate::resolve::{Binding, Grounding};
use crate::scene::SceneIndex;

use super::monitor::Goal;

/// Fraction of a joint's range above which an `open` joint without a `min` counts as open.
pub const OPEN_FRACTION: f64 = 0.1;
/// Fraction of a joint's range below which a `closed` joint without a `max` counts as closed.
pub const CLOSED_FRACTION: f64 = 0.02;

/// Role bindings of one candidate: the grounding's, with the entities the candidate chose as destinations.
fn candidate_bindings(
    knowledge: &Knowledge,
    grounding: &Grounding,
    request: &PlanRequest,
) -> BTreeMap<(String, String), Binding> {
    let mut out: BTreeMap<(String, String), Binding> = grounding
        .roles
        .values()
        .map(|rg| ((rg.subtask.clone(), rg.role.clone()), rg.binding.clone()))
        .collect();
    for step in &request.steps {
        let Step::Transport(t) = step else { continue };
        let Some(chosen) = request.labels.get(&format!("destination.{}", t.subtask)) else {
            continue;
        };
        let Some(reference) = knowledge
            .subtask(&t.subtask)
            .and_then(|s| s.action.destination.as_ref())
            .map(|d| d.reference.clone())
        else {
            continue;
        };
        // The destination label names the entity chosen and the region the object was placed on (for
        // `in`, the support inside the container); the role keeps its own region (the volume).
        let entity = chosen.split('/').next().unwrap_or(chosen).to_string();
        if let Some(binding) = out.get_mut(&(t.subtask.clone(), reference)) {
            binding.entity = entity;
        }
    }
    out
}

/// The key that decides whether a later subtask restates an atom: the predicate and its bound entities.
fn restatement_key(
    atom: &Atom,
    subtask: &Subtask,
    bindings: &BTreeMap<(String, String), Binding>,
) -> (String, Vec<String>) {
    let entities = atom
        .args
        .iter()
        .map(|role| {
            if role == GRIPPER_ROLE {
                GRIPPER_ROLE.to_string()
            } else {
                bindings
                    .get(&(subtask.id.clone(), role.clone()))
                    .map(|b| b.entity.clone())
                    .unwrap_or_else(|| role.clone())
            }
        })
        .collect();
    (atom.predicate.name().to_string(), entities)
}

/// The final goals of one candidate, in observed-order then file order, without repeats. Atoms whose roles
/// are not bound (or whose joint is unknown) are skipped: the grounding reports those.
pub fn goals_for_request(
    knowledge: &Knowledge,
    grounding: &Grounding,
    index: &SceneIndex,
    request: &PlanRequest,
) -> Vec<Goal> {
    let bindings = candidate_bindings(knowledge, grounding, request);
    let subtasks: Vec<&Subtask> = knowledge
        .observed_order()
        .iter()
        .filter_map(|id| knowledge.subtask(id))
        .collect();
    let mut out: Vec<Goal> = Vec::new();
    for (i, subtask) in subtasks.iter().enumerate() {
        for atom in knowledge.goal_atoms(subtask) {
            let key = restatement_key(atom, subtask, &bindings);
            let restated = subtasks.iter().skip(i + 1).any(|later| {
                knowledge
                    .goal_atoms(later)
                    .any(|a| restatement_key(a, later, &bindings) == key)
            });
            if restated {
                continue;
            }
            if let Some(goal) = goal_of(atom, subtask, grounding, &bindings, index) {
                if !out.contains(&goal) {
                    out.push(goal);
                }
            }
        }
    }
    out
}

fn goal_of(
    atom: &Atom,
    subtask: &Subtask,
    grounding: &Grounding,
    bindings: &BTreeMap<(String, String), Binding>,
    index: &SceneIndex,
) -> Option<Goal> {
    let bound = |i: usize| -> Option<&Binding> {
        bindings.get(&(subtask.id.clone(), atom.args.get(i)?.clone()))
    };
    match atom.predicate {
        Predicate::Containment => contained(bound(0)?, bound(1)?),
        Predicate::RelativePlacement => match atom.relation? {
            SpatialRelation::In => contained(bound(0)?, bound(1)?),
            SpatialRelation::On => {
                let (object, support) = (bound(0)?, bound(1)?);
                Some(Goal::OnSupport {
                    object: object.entity.clone(),
                    entity: support.entity.clone(),
                    part: support.region.clone()?,
                })
            }
            _ => None,
        },
        Predicate::JointState => {
            let rg = grounding.role(&subtask.id, atom.args.first()?)?;
            let joint = rg.joint.clone()?;
            let requirement = atom.joint.as_ref()?;
            let entity = index.entity(&rg.binding.entity)?;
            let limits = entity
                .asset
                .joints
                .iter()
                .find(|j| j.name == joint)?
                .limits
                .as_ref()?;
            let (lower, range) = (limits.lower, limits.upper - limits.lower);
            let (min, max) = match requirement.state {
                JointState::Open => (
                    Some(requirement.min.unwrap_or(lower + OPEN_FRACTION * range)),
                    requirement.max,
                ),
                JointState::Closed => (
                    requirement.min,
                    Some(requirement.max.unwrap_or(lower + CLOSED_FRACTION * range)),
                ),
            };
            Some(Goal::JointRange {
                entity: rg.binding.entity.clone(),
                joint,
                min,
                max,
            })
        }
        Predicate::Orientation => {
            let o = atom.orientation.as_ref()?;
            match o.kind {
                OrientationKind::Upright => Some(Goal::Upright {
                    object: bound(0)?.entity.clone(),
                    tolerance_rad: o.tolerance_rad,
                }),
            }
        }
        Predicate::Release => Some(Goal::Released {
            object: bound(0)?.entity.clone(),
        }),
        Predicate::GripperClearance => {
            if atom.args.first().map(String::as_str) != Some(GRIPPER_ROLE) {
                return None;
            }
            let target = bound(1)?;
            let distance_m = atom.clearance_m.unwrap_or(0.0);
            Some(match &target.region {
                Some(part) => Goal::GripperClear {
                    entity: target.entity.clone(),
                    part: part.clone(),
                    distance_m,
                },
                None => Goal::GripperClearOf {
                    entity: target.entity.clone(),
                    distance_m,
                },
            })
        }
    }
}

fn contained(object: &Binding, container: &Binding) -> Option<Goal> {
    Some(Goal::Contained {
        object: object.entity.clone(),
        entity: container.entity.clone(),
        volume_part: container.region.clone()?,
    })
}
