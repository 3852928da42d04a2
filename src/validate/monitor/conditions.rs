//! The conditions a candidate is verified against: those implied by its plan request's steps and the
//! explicit final goals.

use crate::plan::request::{ArticulationMode, PlanRequest, Step};

use super::{Check, Condition, Goal, FINAL_GOAL};

/// The conditions implied by a plan request's steps (grasp indices count the steps that close the gripper:
/// transports and grasped articulations, in order). A grasped articulation's grasp is checked to hold its
/// handle while the joint moves ([`Check::HandleHeld`]).
pub fn conditions_from_request(request: &PlanRequest) -> Vec<Condition> {
    let mut out = Vec::new();
    let mut grasp = 0;
    for (k, step) in request.steps.iter().enumerate() {
        match step {
            Step::Transport(t) => {
                let subtask = t.subtask.clone();
                let object = t.object.clone();
                out.push(Condition {
                    subtask: subtask.clone(),
                    check: Check::GraspHeld {
                        object: object.clone(),
                        grasp,
                    },
                });
                out.push(Condition {
                    subtask: subtask.clone(),
                    check: Check::ReleasedAfter {
                        object: object.clone(),
                        grasp,
                    },
                });
                let moves_later = request.steps.iter().skip(k + 1).any(
                    |later| matches!(later, Step::Articulate(b) if t.support.contains(&b.entity)),
                );
                out.push(Condition {
                    subtask: subtask.clone(),
                    check: Check::PlacedStable {
                        object: object.clone(),
                        world_from_object_goal: t.world_from_object_goal,
                        support: t.support.clone(),
                        support_moves_later: moves_later.then_some(grasp),
                    },
                });
                out.push(Condition {
                    subtask,
                    check: Check::Withdrawn { object },
                });
                grasp += 1;
            }
            Step::Articulate(a) => {
                let moved_again = request.steps.iter().skip(k + 1).any(|later| {
                    matches!(later, Step::Articulate(b) if b.entity == a.entity && b.joint == a.joint)
                });
                out.push(Condition {
                    subtask: a.subtask.clone(),
                    check: Check::JointReached {
                        entity: a.entity.clone(),
                        joint: a.joint.clone(),
                        target: a.joint_goal,
                        at_end: !moved_again,
                    },
                });
                if !a.allowed_contacts.is_empty() {
                    out.push(Condition {
                        subtask: a.subtask.clone(),
                        check: Check::ContactAllowed {
                            entity: a.entity.clone(),
                            allowed: a.allowed_contacts.clone(),
                        },
                    });
                }
                if a.mode == ArticulationMode::Grasped {
                    out.push(Condition {
                        subtask: a.subtask.clone(),
                        check: Check::HandleHeld {
                            entity: a.entity.clone(),
                            joint: a.joint.clone(),
                            grasp,
                            joint_start: a.joint_start,
                            joint_goal: a.joint_goal,
                        },
                    });
                    grasp += 1;
                }
            }
        }
    }
    out
}

/// `goals` as conditions of the [`FINAL_GOAL`] subtask.
pub fn goal_conditions(goals: &[Goal]) -> Vec<Condition> {
    goals
        .iter()
        .map(|g| Condition {
            subtask: FINAL_GOAL.to_string(),
            check: Check::Goal(g.clone()),
        })
        .collect()
}
