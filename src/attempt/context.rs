//! What the steps of an attempt share: the resolved task and scene, the grasp models of the carried
//! objects and the motion clips (read-only), and the objects riding on moving links (carried from step to
//! step).

use std::collections::BTreeMap;

use nalgebra::Isometry3;

use super::object::ObjectModel;
use crate::knowledge::Knowledge;
use crate::motion::MotionClip;
use crate::resolve::{ChoicePoint, Grounding, PlacementCondition};
use crate::sampling::{ApproachCone, ApproachRule, GripperModel};
use crate::scene::SceneIndex;

/// The read-only inputs of every attempt of a run.
pub(super) struct Context<'a> {
    pub knowledge: &'a Knowledge,
    pub index: &'a SceneIndex,
    pub grounding: &'a Grounding,
    pub points: &'a [ChoicePoint],
    pub placements: &'a [PlacementCondition],
    pub clips: &'a [MotionClip],
    /// The grasp models of the carried objects, by entity.
    pub models: BTreeMap<String, ObjectModel>,
    pub gripper: GripperModel,
}

/// Where an object rides after placement: on a link of an entity (so it moves with that link's joint).
#[derive(Debug, Clone)]
pub(super) struct Riding {
    pub entity: String,
    pub link: String,
    pub link_from_object: Isometry3<f64>,
}

/// The rule's cone at the target's pose, `None` when it cannot be resolved there.
pub(super) fn resolve_cone(
    rule: &ApproachRule,
    world_from_target: &Isometry3<f64>,
) -> Option<ApproachCone> {
    rule.resolve(world_from_target).ok()
}
