//! A transport step: grasps sampled on the carried object under the alternative's approach rules, a
//! placement on a destination entity that one of them can release at, the withdrawal, the object
//! waypoints (from the motion reference or straight) and the layout after placement.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Point3};
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use super::clip::fitting_clip;
use super::context::{resolve_cone, Context, Riding};
use super::object::contact_constraint;
use super::object::ObjectModel;
use super::place::{place_on, Kept, Later, Release, Reserved};
use super::rejection::{Rejection, RejectionReason};
use super::run::{GraspChoice, StepSummary};
use super::tunables::{
    GRASP_CLEARANCE_M, GRASP_SURFACE_SAMPLES, LIFT_M, MAX_WITHDRAW_M, WITHDRAW_M,
};
use crate::operators::waypoints::transport_waypoints;
use crate::plan::request::{approach_axis, GraspOption, Step, TransportStep};
use crate::resolve::world::WorldGeometry;
use crate::resolve::{Alternative, ChoicePoint};
use crate::sampling::{ApproachCone, ApproachRule, Grasp, GraspFilter, Obstacle, SamplingStats};
use crate::scene::{Layout, RegionKind, SceneIndex};

/// A transport later in the attempt's order: its choice point, chosen alternative and drawn approach rule
/// (guidance off).
#[derive(Clone, Copy)]
pub(super) struct LaterStep<'a> {
    pub point: &'a ChoicePoint,
    pub alt: &'a Alternative,
    pub drawn_rule: Option<usize>,
}

/// The approach rules a transport samples grasps under: all of the alternative's (guided), or the one
/// drawn (guidance off).
fn rules_of(alt: &Alternative, drawn_rule: Option<usize>) -> Vec<&ApproachRule> {
    if let Some(k) = drawn_rule {
        alt.approaches.get(k).map(|a| &a.rule).into_iter().collect()
    } else {
        alt.approaches.iter().map(|a| &a.rule).collect()
    }
}

/// Grasps of `object` at `world_from_object` on the alternative's part, in each rule's cone, clear of
/// `obstacles`, with the sampler's counts.
#[allow(clippy::too_many_arguments)]
fn sample_grasps(
    ctx: &Context<'_>,
    model: &ObjectModel,
    object: &str,
    alt: &Alternative,
    rules: &[&ApproachRule],
    world_from_object: &Isometry3<f64>,
    obstacles: &[Obstacle],
    rng: &mut ChaCha8Rng,
) -> (Vec<(Grasp, ApproachCone, ApproachRule)>, SamplingStats) {
    let contact = contact_constraint(ctx.index, object, &alt.part);
    let mut grasps: Vec<(Grasp, ApproachCone, ApproachRule)> = Vec::new();
    let mut stats = SamplingStats::default();
    for rule in rules {
        let Some(cone) = resolve_cone(rule, world_from_object) else {
            continue;
        };
        let filter = GraspFilter {
            gripper: ctx.gripper,
            contact: contact.clone(),
            cone: Some(cone),
            obstacles,
            clearance_m: GRASP_CLEARANCE_M,
            check_pregrasp: true,
        };
        let (found, s) =
            model
                .sampler
                .sample_filtered(rng, GRASP_SURFACE_SAMPLES, world_from_object, &filter);
        stats.merge(&s);
        grasps.extend(found.into_iter().map(|g| (g, cone, **rule)));
    }
    (grasps, stats)
}

/// The later transports whose destinations include an entity of `present`, with their objects' grasps
/// sampled where they stand now, in the world where the objects placed before them (`object` and the
/// earlier of these) have moved away. Later transports whose object has no model, pose or grasp are left
/// out.
fn later_on_shared<'a>(
    ctx: &'a Context<'_>,
    later: &[LaterStep<'a>],
    object: &'a str,
    present: &[&str],
    world: &WorldGeometry,
    current: &Layout,
    rng: &mut ChaCha8Rng,
) -> Vec<Later<'a>> {
    let mut out = Vec::new();
    let mut moved = vec![object];
    for ls in later {
        let subtask = ls.point.subtask.as_str();
        let Some(pc) = ctx.placements.iter().find(|p| p.subtask == subtask) else {
            continue;
        };
        if !pc
            .references
            .iter()
            .any(|b| present.contains(&b.entity.as_str()))
        {
            continue;
        }
        let later_object = ls.point.entity.as_str();
        let (Some(model), Some(world_from_object)) = (
            ctx.models.get(later_object),
            current.world_from_entity.get(later_object).copied(),
        ) else {
            continue;
        };
        moved.push(later_object);
        let object_box = world.entity_aabb(later_object);
        let obstacles = world.grasp_obstacles(&moved, object_box.as_ref());
        let (mut grasps, _) = sample_grasps(
            ctx,
            model,
            later_object,
            ls.alt,
            &rules_of(ls.alt, ls.drawn_rule),
            &world_from_object,
            &obstacles,
            rng,
        );
        if grasps.is_empty() {
            moved.pop();
            continue;
        }
        grasps.sort_by(|a, b| b.0.quality.total_cmp(&a.0.quality));
        out.push(Later {
            subtask,
            object: later_object,
            model,
            pc,
            world_from_object,
            grasps,
        });
    }
    out
}

/// The transport step of `point` under `alt` (with the drawn approach rule when guidance is off) from the
/// layout `current`, which it leaves with the object at its goal (riding on the support's link when that
/// moves). The grasp sampler's counts are added to `grasp_sampling`.
///
/// `later`: the transports after this one in the order; those that can place their objects on this
/// step's destination are looked ahead at ([`place_on`]), and the placements found for them are kept in
/// `reserved` (by subtask: the destination entity and the pose in the support's frame); this step's own
/// reservation, if an earlier step kept one, is tried first.
#[allow(clippy::too_many_arguments)]
pub(super) fn transport(
    ctx: &Context<'_>,
    point: &ChoicePoint,
    alt: &Alternative,
    drawn_rule: Option<usize>,
    later: &[LaterStep<'_>],
    current: &mut Layout,
    riding: &mut BTreeMap<String, Riding>,
    reserved: &mut BTreeMap<String, (String, Kept)>,
    rng: &mut ChaCha8Rng,
    grasp_sampling: &mut SamplingStats,
) -> Result<(Step, StepSummary), Rejection> {
    let index = ctx.index;
    let id = point.subtask.as_str();
    let object = point.entity.as_str();
    let fail = |reason: RejectionReason| Rejection::new(Some(id), reason);
    let Some(model) = ctx.models.get(object) else {
        return Err(fail(RejectionReason::NoMesh {
            object: object.to_string(),
        }));
    };
    let Some(world_from_object) = current.world_from_entity.get(object).copied() else {
        return Err(fail(RejectionReason::NotPresent {
            object: object.to_string(),
        }));
    };
    let world = WorldGeometry::new(index, current);
    let object_box = world.entity_aabb(object);
    let obstacles = world.grasp_obstacles(&[object], object_box.as_ref());
    // The approach rules: all of the alternative's (guided), or one drawn uniformly (guidance off).
    let rules = rules_of(alt, drawn_rule);
    let (mut grasps, stats) = sample_grasps(
        ctx,
        model,
        object,
        alt,
        &rules,
        &world_from_object,
        &obstacles,
        rng,
    );
    grasp_sampling.merge(&stats);
    if grasps.is_empty() {
        return Err(fail(RejectionReason::NoGrasp {
            object: object.to_string(),
            strategy: alt.strategy,
            approaches: rules.iter().map(|r| r.name()).collect(),
            stats,
        }));
    }
    let admissible = grasps.len();
    grasps.sort_by(|a, b| b.0.quality.total_cmp(&a.0.quality));

    // Placement (destination region from the bindings).
    let Some(pc) = ctx.placements.iter().find(|p| p.subtask == id) else {
        return Err(fail(RejectionReason::NoDestination));
    };
    let mut present: Vec<&str> = pc
        .references
        .iter()
        .map(|b| b.entity.as_str())
        .filter(|e| current.is_present(e))
        .collect();
    if present.is_empty() {
        return Err(fail(RejectionReason::DestinationAbsent));
    }
    let later = later_on_shared(ctx, later, object, &present, &world, current, rng);
    let mine = reserved.remove(id);
    let mine = mine
        .as_ref()
        .map(|(dest_entity, kept)| Reserved { dest_entity, kept });
    // Entity-choice destinations (plates) are tried in a seeded order; the choice is not a mode.
    present.shuffle(rng);
    let mut failures = Vec::new();
    let mut found = None;
    for dest in &present {
        match place_on(
            ctx,
            pc,
            model,
            object,
            dest,
            &world_from_object,
            &world,
            &grasps,
            current,
            &later,
            mine.as_ref(),
            rng,
        ) {
            Ok((v, kept)) => {
                for k in kept {
                    reserved.insert(k.subtask.clone(), (dest.to_string(), k));
                }
                found = Some((*dest, v));
                break;
            }
            Err(f) => failures.push(f),
        }
    }
    let Some((dest_entity, release)) = found else {
        return Err(fail(RejectionReason::NoPlacement { failures }));
    };
    let Release {
        placement,
        grasp,
        cone,
        approach,
        alternatives,
    } = release;
    let goal = placement.world_from_object;
    // Withdraw far enough to clear the destination: for a containment volume, until the fingertips are
    // `clearance_m` above its top along the retreat (opposite the approach).
    let mut withdraw_m = WITHDRAW_M;
    if let (Some(volume), Some(clearance)) = (&pc.volume_part, pc.clearance_m) {
        let top = index
            .part(dest_entity, volume)
            .ok()
            .and_then(|p| p.region().map(|r| r.shape.aabb()))
            .zip(index.world_from_part(current, dest_entity, volume).ok())
            .map(|(b, w)| b.transformed(&w).max.z);
        if let Some(top) = top {
            let tcp = goal * grasp.object_from_gripper;
            let up = -approach_axis(&tcp).z;
            let need = (top + clearance - tcp.translation.z) / up.max(0.1) + 0.01;
            withdraw_m = withdraw_m.max(need.min(MAX_WITHDRAW_M));
        }
    }

    // Waypoints: the subtask's motion reference if its reference object is the destination's entity.
    let (clip_input, source) = fitting_clip(ctx, id, object, dest_entity, current);
    let waypoints = match transport_waypoints(
        clip_input.as_ref().map(|(c, w, e)| (*c, w, e)),
        &world_from_object,
        &goal,
        LIFT_M,
    ) {
        Ok(w) => w,
        Err(e) => return Err(fail(RejectionReason::Retarget(e))),
    };
    let mut support = Vec::new();
    for e in [
        supporting_entity(index, current, object),
        Some(dest_entity.to_string()),
    ]
    .into_iter()
    .flatten()
    {
        if !support.contains(&e) {
            support.push(e);
        }
    }
    let step = TransportStep {
        subtask: id.to_string(),
        object: object.to_string(),
        object_from_gripper: grasp.object_from_gripper,
        grasp_width_m: grasp.width_m,
        world_from_object_start: world_from_object,
        world_from_object_waypoints: waypoints.clone(),
        world_from_object_goal: goal,
        lift_m: LIFT_M,
        withdraw_m,
        support,
        // The knowledge's orientation conditions hold after placement (checked in simulation), not
        // while carrying.
        upright_tolerance_rad: pc.upright_tolerance_rad,
        alternative_grasps: alternatives
            .iter()
            .map(|g| GraspOption {
                object_from_gripper: g.object_from_gripper,
                grasp_width_m: g.width_m,
            })
            .collect(),
    };
    // The object now rests at the goal; on a moving link it rides along with later joint motion.
    current.world_from_entity.insert(object.to_string(), goal);
    if let Ok(sp) = index.part(dest_entity, &pc.support_part) {
        if sp.joint().is_some() {
            if let Ok(w) = index.world_from_link(current, dest_entity, &sp.part.link) {
                riding.insert(
                    object.to_string(),
                    Riding {
                        entity: dest_entity.to_string(),
                        link: sp.part.link.clone(),
                        link_from_object: w.inverse() * goal,
                    },
                );
            }
        }
    }
    let world_from_gripper = world_from_object * grasp.object_from_gripper;
    let summary = StepSummary {
        subtask: id.to_string(),
        alternative: alt.label(),
        strategy: alt.strategy.map(|h| h.name().to_string()),
        approach: approach.name().to_string(),
        grasp: Some(GraspChoice {
            grasp,
            world_from_gripper,
            cone,
            approach_angle_rad: cone.angle_to(&grasp.approach_world(&world_from_object)),
            admissible,
        }),
        destination: Some(format!("{dest_entity}/{}", pc.support_part)),
        world_from_object_goal: Some(goal),
        contact_in_part: None,
        joint: None,
        waypoints: waypoints.len(),
        waypoint_source: Some(source),
    };
    Ok((Step::Transport(step), summary))
}

/// The entity whose support region the object rests on in the layout (its origin within 2 cm above it).
fn supporting_entity(index: &SceneIndex, layout: &Layout, object: &str) -> Option<String> {
    let origin = Point3::from(layout.world_from_entity.get(object)?.translation.vector);
    let mut best: Option<(f64, String)> = None;
    for r in index.regions(RegionKind::SupportRegion) {
        if r.entity.id == object || !layout.is_present(&r.entity.id) {
            continue;
        }
        if let Ok(Some(h)) = index.height_above_support(layout, &r.entity.id, &r.part.name, &origin)
        {
            if (-0.02..=0.02).contains(&h) && best.as_ref().is_none_or(|(b, _)| h.abs() < *b) {
                best = Some((h.abs(), r.entity.id.clone()));
            }
        }
    }
    best.map(|(_, e)| e)
}
