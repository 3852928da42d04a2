//! The motion reference of a transport: the subtask's clip when its tracks follow the carried object and
//! the destination entity, with the reference's world pose and target extent; otherwise why the transport
//! goes straight.

use nalgebra::{Isometry3, Vector3};

use super::context::Context;
use crate::motion::MotionClip;
use crate::operators::waypoints::WaypointSource;
use crate::scene::Layout;

pub(super) type ClipInput<'a> = (&'a MotionClip, Isometry3<f64>, Vector3<f64>);

/// The subtask's motion clip if it fits: its moving track follows the carried object and its reference
/// track follows the destination's entity; with the reference's world pose and target extent.
pub(super) fn fitting_clip<'a>(
    ctx: &'a Context<'_>,
    subtask: &str,
    object: &str,
    dest_entity: &str,
    layout: &Layout,
) -> (Option<ClipInput<'a>>, WaypointSource) {
    let k = ctx.knowledge;
    let Some(motion) = k.motions_of(subtask).next() else {
        return (
            None,
            WaypointSource::Straight {
                reason: "no motion reference".into(),
            },
        );
    };
    let straight = |reason: String| WaypointSource::Straight { reason };
    let (Some(moving), Some(reference)) = (k.track(&motion.moving), k.track(&motion.relative_to))
    else {
        return (None, straight("a track is missing".into()));
    };
    let bound = |obj: &str| {
        ctx.grounding
            .roles
            .values()
            .find(|r| r.object == obj)
            .map(|r| r.binding.entity.clone())
    };
    let moving_entity = bound(&moving.object);
    let reference_entity = bound(&reference.object);
    // An entity choice (a plate) binds the reference to whichever candidate was chosen.
    let reference_matches = reference_entity.as_deref() == Some(dest_entity)
        || ctx
            .grounding
            .objects
            .get(&reference.object)
            .is_some_and(|o| o.entity_choice && o.candidates.iter().any(|c| c == dest_entity));
    if moving_entity.as_deref() != Some(object) || !reference_matches {
        return (
            None,
            straight(format!(
                "reference {} moves {} relative to {}, not {object} relative to {dest_entity}",
                motion.id, moving.object, reference.object
            )),
        );
    }
    let Some(clip) = ctx.clips.iter().find(|c| c.id == motion.id) else {
        return (None, straight(format!("clip {} not loaded", motion.id)));
    };
    let Some(entity) = ctx.index.entity(dest_entity) else {
        return (None, straight("destination entity missing".into()));
    };
    let link = match &reference.part {
        Some(p) => ctx
            .index
            .part(dest_entity, p)
            .map(|r| r.part.link.clone())
            .unwrap_or_else(|_| entity.asset.root_link.clone()),
        None => entity.asset.root_link.clone(),
    };
    let Some(extent) = entity
        .asset
        .links
        .get(&link)
        .and_then(|l| l.collision_aabb())
        .map(|b| b.extent())
    else {
        return (
            None,
            straight(format!("{dest_entity}/{link} has no extent")),
        );
    };
    let Ok(world_from_reference) = ctx.index.world_from_link(layout, dest_entity, &link) else {
        return (None, straight(format!("{dest_entity}/{link} has no pose")));
    };
    (
        Some((clip, world_from_reference, extent)),
        WaypointSource::Reference {
            motion: motion.id.clone(),
        },
    )
}
