//! The clearance family: the TCP away from an object, an entity or an entity's part at the end
//! (`gripper_withdrawn` per transport, `gripper_clear` as a final goal).

use nalgebra::Point3;

use super::failure::Failure;
use super::{layout_with, Context};
use crate::geometry::Aabb;
use crate::scene::{Layout, SceneIndex};

/// Why a clearance condition failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClearanceFailure {
    /// The TCP ends within the required distance of `entity` (or of its `part`).
    #[error(
        "the TCP ends {:.1} mm from {} (needs > {:.1} mm)",
        .distance_m * 1e3, target(.entity, .part), .required_m * 1e3
    )]
    TooClose {
        entity: String,
        part: Option<String>,
        distance_m: f64,
        required_m: f64,
    },
    #[error("{entity} has no collision pieces")]
    NoCollisionPieces { entity: String },
    #[error("{entity}/{part} has no region and no collision pieces")]
    NoPartGeometry { entity: String, part: String },
}

fn target(entity: &str, part: &Option<String>) -> String {
    match part {
        Some(p) => format!("{entity}/{p}"),
        None => entity.to_string(),
    }
}

fn distance_to_aabb(p: &Point3<f64>, b: &Aabb) -> f64 {
    let d = (b.min.coords - p.coords)
        .sup(&(p.coords - b.max.coords))
        .sup(&nalgebra::Vector3::zeros());
    d.norm()
}

fn union(mut aabbs: impl Iterator<Item = Aabb>) -> Option<Aabb> {
    let first = aabbs.next()?;
    Some(aabbs.fold(first, |a, b| Aabb {
        min: a.min.inf(&b.min),
        max: a.max.sup(&b.max),
    }))
}

/// The world bounding box of an entity's part at a layout: its volume/planar region's box, else its
/// collision pieces' box.
fn part_aabb(
    index: &SceneIndex,
    layout: &Layout,
    entity: &str,
    part: &str,
) -> Result<Aabb, Failure> {
    if let Ok(region) = index.world_region(layout, entity, part) {
        return Ok(region.aabb());
    }
    let meshes = index.part_collision_meshes(layout, entity, part)?;
    union(meshes.iter().filter_map(|m| m.aabb())).ok_or_else(|| {
        ClearanceFailure::NoPartGeometry {
            entity: entity.to_string(),
            part: part.to_string(),
        }
        .into()
    })
}

/// The world bounding box of all of an entity's collision pieces at a layout.
pub(super) fn entity_aabb(
    index: &SceneIndex,
    layout: &Layout,
    entity: &str,
) -> Result<Aabb, Failure> {
    let meshes = index.entity_collision_meshes(layout, entity)?;
    union(meshes.iter().filter_map(|(_, m)| m.aabb())).ok_or_else(|| {
        ClearanceFailure::NoCollisionPieces {
            entity: entity.to_string(),
        }
        .into()
    })
}

/// The TCP more than `distance_m` away from the bounding box of `entity` (all its collision pieces) or,
/// with `part`, of that part (its region, else its collision pieces) at the end.
pub(super) fn clear_of(
    cx: &Context<'_>,
    entity: &str,
    part: Option<&str>,
    distance_m: f64,
) -> Result<(), Failure> {
    let layout = layout_with(cx.final_layout, entity, cx.last)?;
    let aabb = match part {
        Some(part) => part_aabb(cx.index, &layout, entity, part)?,
        None => entity_aabb(cx.index, &layout, entity)?,
    };
    let d = distance_to_aabb(&cx.last.tcp_point(), &aabb);
    if d <= distance_m {
        return Err(ClearanceFailure::TooClose {
            entity: entity.to_string(),
            part: part.map(str::to_string),
            distance_m: d,
            required_m: distance_m,
        }
        .into());
    }
    Ok(())
}
