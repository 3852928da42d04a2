//! An articulation step: the contact on the moving part (a handle grasp, a push with the closed hand on a
//! handle's outer face, or a panel push at a sampled position), the joint's goal, the TCP path along the joint's motion, the approach cone and clearance
//! checks at the contact, and the layout after the joint has moved (objects riding on its links move too).

use std::collections::BTreeMap;
use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::context::{resolve_cone, Context, Riding};
use super::rejection::{Rejection, RejectionReason};
use super::run::StepSummary;
use super::tunables::{
    ARTICULATION_APPROACH_M, PRISMATIC_STEP_M, PUSH_PART_CLEARANCE_M, REVOLUTE_STEP_RAD, WITHDRAW_M,
};
use crate::geometry::Aabb;
use crate::knowledge::{ActionType, InteractionMode, Knowledge};
use crate::operators::waypoints::{articulation_path, contact_alternatives, contact_frame};
use crate::plan::request::{approach_axis, ArticulateStep, ArticulationMode, Step};
use crate::resolve::world::WorldGeometry;
use crate::resolve::{Alternative, ChoicePoint, Grounding};
use crate::sampling::{
    ContactConstraint, Grasp, GraspFilter, GripperModel, MeshObstacle, Obstacle,
};
use crate::scene::{JointKind, Layout, RegionKind, SceneIndex, Shape};

/// The joint target of an articulation: closed -> the lower limit; open -> the largest `min` any atom of
/// the knowledge asks of the joint plus 2 cm (or 0.1 rad), at least 3/4 of the range, within the limits.
fn joint_goal(
    knowledge: &Knowledge,
    grounding: &Grounding,
    entity: &str,
    joint: &str,
    kind: JointKind,
    limits: (f64, f64),
    opening: bool,
) -> f64 {
    let (lower, upper) = limits;
    if !opening {
        return lower;
    }
    let mut min_req = lower;
    for s in &knowledge.subtasks {
        let atoms = s
            .goal
            .iter()
            .chain(&s.initial)
            .chain(knowledge.conditions_of(&s.id, None).map(|c| &c.holds));
        for a in atoms {
            let Some(j) = &a.joint else { continue };
            let Some(role) = a.args.first() else { continue };
            let Some(rg) = grounding.role(&s.id, role) else {
                continue;
            };
            if rg.binding.entity == entity && rg.joint.as_deref() == Some(joint) {
                if let Some(m) = j.min {
                    min_req = min_req.max(m);
                }
            }
        }
    }
    let extra = if kind == JointKind::Revolute {
        0.1
    } else {
        0.02
    };
    (min_req + extra)
        .max(lower + 0.75 * (upper - lower))
        .min(upper)
}

/// The hand at `world_from_tcp` with the fingers `width_m` apart, as a [`Grasp`] in the world frame for
/// [`GraspFilter`]'s clearance checks (no contacts of its own).
fn hand_at(world_from_tcp: &Isometry3<f64>, width_m: f64) -> Grasp {
    Grasp {
        object_from_gripper: *world_from_tcp,
        contacts: [Point3::origin(), Point3::origin()],
        normals: [Vector3::z_axis(), Vector3::z_axis()],
        width_m,
        approach: Vector3::z_axis(),
        axis: Vector3::y_axis(),
        quality: 1.0,
    }
}

/// The first contact-patch part of `entity` other than `pushed` that moves with the same link and that
/// the hand at `world_from_tcp` (or its pre-contact retreat) comes within [`PUSH_PART_CLEARANCE_M`] of
/// (the label check would then see the push touch, say, the handle).
fn push_hits_other_part(
    index: &SceneIndex,
    layout: &Layout,
    gripper: GripperModel,
    entity: &str,
    pushed: &str,
    world_from_tcp: &Isometry3<f64>,
) -> Option<String> {
    let link = index.part(entity, pushed).ok()?.part.link.clone();
    let parts = index.parts(entity).ok()?;
    let hand = hand_at(world_from_tcp, 0.0);
    for p in parts {
        let kind = p.region().map(|r| r.kind);
        if p.part.name == pushed || p.part.link != link || kind != Some(RegionKind::ContactPatch) {
            continue;
        }
        let Ok(meshes) = index.part_collision_meshes(layout, entity, &p.part.name) else {
            continue;
        };
        let obstacles: Vec<Obstacle> = meshes
            .iter()
            .map(|m| Obstacle::Mesh(Arc::new(MeshObstacle::new(m, Isometry3::identity(), true))))
            .collect();
        let filter = GraspFilter {
            gripper,
            contact: ContactConstraint::any(),
            cone: None,
            obstacles: &obstacles,
            clearance_m: PUSH_PART_CLEARANCE_M,
            check_pregrasp: true,
        };
        if filter.check(&hand, &Isometry3::identity()).is_some() {
            return Some(p.part.name.clone());
        }
    }
    None
}

fn pose_after_joint(index: &SceneIndex, layout: &Layout, r: &Riding) -> Option<Isometry3<f64>> {
    index
        .world_from_link(layout, &r.entity, &r.link)
        .ok()
        .map(|w| w * r.link_from_object)
}

/// The articulation step of `point` under `alt` from the layout `current`, which it leaves with the joint
/// at its goal (and the objects riding on the joint's links moved along).
pub(super) fn articulate(
    ctx: &Context<'_>,
    point: &ChoicePoint,
    alt: &Alternative,
    current: &mut Layout,
    riding: &BTreeMap<String, Riding>,
    rng: &mut ChaCha8Rng,
) -> Result<(Step, StepSummary), Rejection> {
    let index = ctx.index;
    let id = point.subtask.as_str();
    let entity = point.entity.as_str();
    let fail = |reason: RejectionReason| Rejection::new(Some(id), reason);
    let Some(rg) = ctx.grounding.role(id, &point.role) else {
        return Err(fail(RejectionReason::Unbound {
            role: point.role.clone(),
        }));
    };
    let Some(joint_name) = rg.joint.clone() else {
        return Err(fail(RejectionReason::RoleWithoutJoint {
            binding: rg.binding.label(),
        }));
    };
    let Some(joint) = index
        .entity(entity)
        .and_then(|e| e.asset.joints.iter().find(|j| j.name == joint_name))
    else {
        return Err(fail(RejectionReason::NoJoint {
            entity: entity.to_string(),
            joint: joint_name,
        }));
    };
    let limits = joint.limits.map_or((0.0, 0.0), |l| (l.lower, l.upper));
    let Some(q_start) = current.joint(entity, &joint_name) else {
        return Err(fail(RejectionReason::NoJointPosition {
            entity: entity.to_string(),
            joint: joint_name,
        }));
    };
    let opening = point.action == ActionType::Open;
    let q_goal = joint_goal(
        ctx.knowledge,
        ctx.grounding,
        entity,
        &joint_name,
        joint.kind,
        limits,
        opening,
    );
    let Ok(pref) = index.part(entity, &alt.part) else {
        return Err(fail(RejectionReason::NoPart {
            entity: entity.to_string(),
            part: alt.part.clone(),
        }));
    };
    let Some(region) = pref.region() else {
        return Err(fail(RejectionReason::NoRegion {
            entity: entity.to_string(),
            part: alt.part.clone(),
        }));
    };
    let normal = region
        .normal_local()
        .map(|n| n.into_inner())
        .unwrap_or_else(Vector3::z);
    let axis = region.axis.map(|a| a.into_inner());
    let grasped = alt.mode == InteractionMode::GraspedArticulation;
    // The contact position in the region frame: the handle's centre shifted along its bar, or a point of
    // the pushed panel (sampled when the position varies).
    let contact = match region.shape {
        Shape::Box { size } if grasped => {
            let along = axis.unwrap_or_else(Vector3::y);
            let half = 0.5 * size.dot(&along.abs());
            let s = (rng.random::<f64>() * 2.0 - 1.0) * 0.3 * half;
            Point3::from(along * s)
        }
        // A push with the closed hand on a handle: the centre of the bar's outer face (the side the
        // outward normal points to), so the fingertips press on the bar along the joint's motion.
        Shape::Box { size } if axis.is_some() => {
            let half_depth = 0.5 * size.dot(&normal.abs());
            Point3::from(normal.normalize() * half_depth)
        }
        Shape::Rectangle { size_x, size_y } => {
            let (u, v) = if alt.position_varies {
                (
                    (rng.random::<f64>() * 2.0 - 1.0) * 0.3 * size_x,
                    (rng.random::<f64>() * 2.0 - 1.0) * 0.3 * size_y,
                )
            } else {
                (0.0, 0.0)
            };
            Point3::new(u, v, 0.0)
        }
        _ => Point3::origin(),
    };
    let region_from_tcp = contact_frame(&contact, &normal, axis.as_ref());
    // Fingers close across the handle (its size along the closing axis), or stay shut for a push.
    let fingers_m = match region.shape {
        Shape::Box { size } if grasped => {
            let y = region_from_tcp.rotation * Vector3::y();
            (0.5 * size.dot(&y.abs())).min(0.5 * ctx.gripper.max_aperture_m)
        }
        _ => 0.0,
    };
    let step_size = if joint.kind == JointKind::Revolute {
        REVOLUTE_STEP_RAD
    } else {
        PRISMATIC_STEP_M
    };
    let path = match articulation_path(
        index,
        current,
        entity,
        &joint_name,
        &alt.part,
        &region_from_tcp,
        q_start,
        q_goal,
        step_size,
    ) {
        Ok(p) => p,
        Err(e) => return Err(fail(RejectionReason::Path(e))),
    };
    let Some((_, first)) = path.first().copied() else {
        return Err(fail(RejectionReason::EmptyPath));
    };
    // The approach rule: the TCP approach must lie in the cone about the part's inward normal.
    let world_from_part = index
        .world_from_part(current, entity, &alt.part)
        .unwrap_or(Isometry3::identity());
    let approach = alt.approaches.first();
    let cone = approach.and_then(|a| resolve_cone(&a.rule, &world_from_part));
    if let Some(c) = &cone {
        if !c.admits(&approach_axis(&first)) {
            return Err(fail(RejectionReason::ContactApproachCone {
                alternative: alt.label(),
            }));
        }
    }
    let mut path = path;
    let mut alternatives =
        contact_alternatives(cone.as_ref().map_or(0.0, |c| c.half_angle_rad), !grasped);
    // A push touches the pushed part only: the hand keeps clear of the entity's other contact parts on
    // the same link (a drawer's handle on its front panel). The hand rides rigidly with the part, so the
    // contact pose stands for the whole push. Grips that come near such a part are dropped; when the
    // nominal one is among them, the first clear alternative becomes the nominal grip.
    if !grasped {
        let clear = |r: &UnitQuaternion<f64>| {
            let pose = first * Isometry3::from_parts(Translation3::identity(), *r);
            push_hits_other_part(index, current, ctx.gripper, entity, &alt.part, &pose)
        };
        let nominal = clear(&UnitQuaternion::identity());
        let mut kept: Vec<UnitQuaternion<f64>> = alternatives
            .iter()
            .filter(|r| clear(r).is_none())
            .copied()
            .collect();
        if let Some(part) = nominal {
            if kept.is_empty() {
                return Err(fail(RejectionReason::PushTouchesPart {
                    entity: entity.to_string(),
                    part,
                }));
            }
            let base = kept.remove(0);
            let turn = Isometry3::from_parts(Translation3::identity(), base);
            for (_, pose) in path.iter_mut() {
                *pose *= turn;
            }
            kept = kept.iter().map(|r| base.inverse() * r).collect();
        }
        alternatives = kept;
    }
    let first = path.first().map_or(first, |(_, pose)| *pose);
    // Clearance of the hand at the contact and along the approach, against other entities.
    let world = WorldGeometry::new(index, current);
    let mut except: Vec<&str> = vec![entity];
    except.extend(riding.keys().map(String::as_str));
    let at = Point3::from(first.translation.vector);
    let contact_box = Aabb { min: at, max: at };
    let others = world.grasp_obstacles(&except, Some(&contact_box));
    let width = 2.0 * fingers_m;
    let clear = GraspFilter {
        gripper: ctx.gripper,
        contact: ContactConstraint::any(),
        cone: None,
        obstacles: &others,
        clearance_m: 0.0,
        check_pregrasp: true,
    };
    if let Some(reason) = clear.check(&hand_at(&first, width), &Isometry3::identity()) {
        return Err(fail(RejectionReason::HandCollision {
            part: alt.part.clone(),
            reason,
        }));
    }
    let link = pref.part.link.clone();
    let step = ArticulateStep {
        subtask: id.to_string(),
        entity: entity.to_string(),
        joint: joint_name.clone(),
        mode: if grasped {
            ArticulationMode::Grasped
        } else {
            ArticulationMode::Push
        },
        joint_start: q_start,
        joint_goal: q_goal,
        gripper_path: path.clone(),
        approach_m: ARTICULATION_APPROACH_M,
        withdraw_m: WITHDRAW_M,
        fingers_m,
        allowed_contacts: vec![format!("{entity}/{link}")],
        contact_alternatives: alternatives,
    };
    // The joint now rests at its goal; objects riding on its links move with it.
    *current = current.with_joint(entity, &joint_name, q_goal);
    for (object, r) in riding {
        if r.entity == entity {
            if let Some(p) = pose_after_joint(index, current, r) {
                current.world_from_entity.insert(object.clone(), p);
            }
        }
    }
    let summary = StepSummary {
        subtask: id.to_string(),
        alternative: alt.label(),
        strategy: alt.strategy.map(|h| h.name().to_string()),
        approach: approach
            .map(|a| a.rule.name().to_string())
            .unwrap_or_default(),
        grasp: None,
        destination: None,
        world_from_object_goal: None,
        contact_in_part: Some(contact),
        joint: Some((q_start, q_goal)),
        waypoints: path.len(),
        waypoint_source: None,
    };
    Ok((Step::Articulate(step), summary))
}
