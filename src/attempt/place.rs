//! The placement of a transport on one destination entity: sampled poses on its support region (a
//! rectangle or a disc) clear of obstacles, each tried with the sampled grasps for a collision-free
//! release, and a goal set of further distinct grasps that release there too.

use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::context::Context;
use super::object::ObjectModel;
use super::rejection::PlaceFailure;
use super::tunables::{
    ALTERNATIVE_GRASPS, DESCENT_CHECKS, LIFT_M, LOOKAHEAD_DRAWS, PLACEMENT_DRAWS,
    PLACEMENT_DRAWS_WITH_LOOKAHEAD, PLACEMENT_TRIES, RELEASE_GRASPS, SIDE_GRASP_YAW_RAD,
};
use crate::geometry::Aabb;
use crate::resolve::world::{top_down_reach_m, WorldGeometry};
use crate::resolve::PlacementCondition;
use crate::sampling::{
    place_in_order, ApproachCone, ApproachRule, ContactConstraint, Footprint, Grasp, GraspFilter,
    Obstacle, OrientationRule, Placement, PlacementRegion, PlacementSampler, RejectReason,
    SamplingStats, YawRule,
};
use crate::scene::{Layout, Shape};

/// A placement with a collision-free release: the placement, the grasp that releases there, its cone and
/// rule, and further distinct grasps of the same rule that release there too.
#[derive(Clone)]
pub(super) struct Release {
    pub placement: Placement,
    pub grasp: Grasp,
    pub cone: ApproachCone,
    pub approach: ApproachRule,
    pub alternatives: Vec<Grasp>,
}

/// Whether `g` differs from every grasp in `chosen` by more than 2 cm (TCP position) or 0.3 rad (TCP
/// rotation), both in the object frame: a goal set of near-duplicates would fail alike.
fn distinct_from(g: &Grasp, chosen: &[Grasp]) -> bool {
    chosen.iter().all(|c| {
        let dp = (g.object_from_gripper.translation.vector
            - c.object_from_gripper.translation.vector)
            .norm();
        let dr = g
            .object_from_gripper
            .rotation
            .angle_to(&c.object_from_gripper.rotation);
        dp > 0.02 || dr > 0.3
    })
}

/// A later transport of the attempt's order that can place its object on the same destination entity:
/// looked ahead at while the current object is placed, so that the current placement leaves it room.
pub(super) struct Later<'a> {
    pub subtask: &'a str,
    pub object: &'a str,
    pub model: &'a ObjectModel,
    pub pc: &'a PlacementCondition,
    /// Where the object stands now (it has not moved yet).
    pub world_from_object: Isometry3<f64>,
    /// Its grasps, sampled at that pose under its alternative's approach rules (best quality first).
    pub grasps: Vec<(Grasp, ApproachCone, ApproachRule)>,
}

/// A placement kept for a later transport by the lookahead: the object's pose in the support's frame (so
/// that a support moved in between carries it along) and the release the lookahead found there.
#[derive(Clone)]
pub(super) struct Kept {
    pub subtask: String,
    /// The placement, its `world_from_object` in the support's frame.
    pub support_placement: Placement,
    pub release: Release,
}

/// A kept placement on its destination entity, as the later step reads it.
#[derive(Clone, Copy)]
pub(super) struct Reserved<'a> {
    pub dest_entity: &'a str,
    pub kept: &'a Kept,
}

/// What a placement draw of the current object (level 0) or of a later one stands for in the search.
enum Chosen {
    Current(Box<Release>),
    Later { index: usize, release: Box<Release> },
}

/// One object's destination on one entity: the support region, the placement sampler and the obstacles
/// of placement and release.
struct Site {
    label: String,
    world_from_support: Isometry3<f64>,
    /// The disc's radius for a disc region (`None`: a rectangle, drawn by `sampler`).
    disc: Option<f64>,
    sampler: PlacementSampler,
    rule: OrientationRule,
    footprint: Footprint,
    max_height_m: Option<f64>,
    margin_m: f64,
    place_obstacles: Vec<Obstacle>,
    release_obstacles: Vec<Obstacle>,
}

impl Site {
    /// The destination of `model` (now at `world_from_object`) on `dest_entity`'s support part in the
    /// layout `current`, with the pieces of the entities `except` (the object itself, and the objects that
    /// will have moved before it) left out of the obstacles.
    #[allow(clippy::too_many_arguments)]
    fn new(
        ctx: &Context<'_>,
        pc: &PlacementCondition,
        model: &ObjectModel,
        except: &[&str],
        dest_entity: &str,
        world_from_object: &Isometry3<f64>,
        world: &WorldGeometry,
        grasps: &[(Grasp, ApproachCone, ApproachRule)],
        current: &Layout,
    ) -> Result<Site, PlaceFailure> {
        let index = ctx.index;
        let label = format!("{dest_entity}/{}", pc.support_part);
        let Ok(world_from_support) = index.world_from_part(current, dest_entity, &pc.support_part)
        else {
            return Err(PlaceFailure::SupportPose { support: label });
        };
        let Some(shape) = index
            .part(dest_entity, &pc.support_part)
            .ok()
            .and_then(|p| p.region())
            .map(|r| r.shape)
        else {
            return Err(PlaceFailure::SupportRegion { support: label });
        };
        let (hx, hy, disc) = match shape {
            Shape::Rectangle { size_x, size_y } => (0.5 * size_x, 0.5 * size_y, None),
            Shape::Disc { radius } => (radius, radius, Some(radius)),
            other => {
                return Err(PlaceFailure::NotPlanar {
                    support: label,
                    shape: other.name(),
                })
            }
        };
        let region = PlacementRegion {
            world_from_surface: world_from_support,
            half_extents_m: Vector2::new(hx, hy),
            margin_m: pc.margin_m,
            max_height_m: pc.max_height_m,
            clearance_above_support_m: 0.002,
        };
        let footprint = Footprint::from_mesh(&model.mesh);
        // Keep the object's resting attitude (its rotation without yaw) at the goal.
        let (r, p, _) = world_from_object.rotation.euler_angles();
        // A side grasp keeps its world approach direction only if the object keeps its yaw: a free yaw
        // would turn the approach away from the robot at the goal (out of reach). So side grasps place the
        // object within SIDE_GRASP_YAW_RAD of its start yaw (in the support's frame); others turn freely.
        let side = grasps
            .iter()
            .all(|(_, _, rule)| matches!(rule, ApproachRule::Side { .. }));
        let yaw = if side {
            let (_, _, start) =
                (world_from_support.rotation.inverse() * world_from_object.rotation).euler_angles();
            YawRule::Range {
                min_rad: start - SIDE_GRASP_YAW_RAD,
                max_rad: start + SIDE_GRASP_YAW_RAD,
            }
        } else {
            YawRule::Free
        };
        let rule = OrientationRule {
            surface_from_object_rest: UnitQuaternion::from_euler_angles(r, p, 0.0),
            yaw,
        };
        let sampler = PlacementSampler::new(region, &footprint, rule).map_err(|error| {
            PlaceFailure::Sampler {
                support: label.clone(),
                error,
            }
        })?;
        let height = model.mesh.aabb().map(|b| b.extent().z).unwrap_or(0.1);
        let reach = top_down_reach_m(&ctx.gripper);
        // The support's world box, from its outline in its own frame (a turned support's box holds it).
        let near = Aabb {
            min: Point3::new(-hx, -hy, 0.0),
            max: Point3::new(hx, hy, 0.0),
        }
        .transformed(&world_from_support);
        let place_obstacles = world.placement_obstacles(
            except,
            world_from_support.translation.z,
            height + reach,
            &near,
        );
        let mut above = near;
        above.max.z += height + reach;
        let release_obstacles = world.grasp_obstacles(except, Some(&above));
        Ok(Site {
            label,
            world_from_support,
            disc,
            sampler,
            rule,
            footprint,
            max_height_m: pc.max_height_m,
            margin_m: pc.margin_m,
            place_obstacles,
            release_obstacles,
        })
    }

    /// One placement draw (up to [`PLACEMENT_TRIES`] sampler tries) clear of the site's obstacles and of
    /// `extra` (objects placed before it that the site's world does not hold).
    fn draw(
        &self,
        model: &ObjectModel,
        extra: &[Obstacle],
        rng: &mut ChaCha8Rng,
        stats: &mut SamplingStats,
    ) -> Option<Placement> {
        match self.disc {
            // A disc: the origin drawn where the whole footprint fits (its enclosing circle inside the
            // disc), then the yawed object box tested against the obstacles.
            Some(r) => sample_on_disc(
                &self.world_from_support,
                r - self.margin_m,
                model,
                &self.footprint,
                &self.rule,
                self.max_height_m,
                (&self.place_obstacles, extra),
                rng,
                stats,
            ),
            None => {
                for _ in 0..PLACEMENT_TRIES {
                    let (p, s) = self.sampler.sample(&[], rng, 1);
                    stats.merge(&s);
                    let Some(p) = p else { continue };
                    if model.overlaps(&p.world_from_object, &self.place_obstacles)
                        || model.overlaps(&p.world_from_object, extra)
                    {
                        stats.accepted = stats.accepted.saturating_sub(1);
                        stats.reject(RejectReason::Overlap);
                        continue;
                    }
                    return Some(p);
                }
                None
            }
        }
    }

    /// The reserved placement, when the object there is still clear of the site's obstacles.
    fn reserved(&self, model: &ObjectModel, reserved: &Reserved<'_>) -> Option<Placement> {
        let p = reserved.kept.support_placement;
        let world_from_object = self.world_from_support * p.world_from_object;
        (!model.overlaps(&world_from_object, &self.place_obstacles)).then_some(Placement {
            world_from_object,
            ..p
        })
    }

    /// The first of the grasps (best quality first, up to [`RELEASE_GRASPS`]) whose release at `p` is
    /// collision-free, with the goal set of further distinct grasps of its rule that release there too;
    /// `Err` with the number of grasps blocked. `extra`: obstacles the site's world does not hold.
    /// `descent`: for a later object's release in the lookahead, the gripper's boxes are also checked
    /// along the place descent ([`DESCENT_CHECKS`] poses of the object lifted straight up by up to
    /// [`LIFT_M`], to the pre-place pose above it), next to the objects placed before it.
    fn release(
        &self,
        ctx: &Context<'_>,
        p: &Placement,
        grasps: &[(Grasp, ApproachCone, ApproachRule)],
        extra: &[Obstacle],
        descent: bool,
    ) -> Result<Release, usize> {
        let joined: Vec<Obstacle>;
        let obstacles = if extra.is_empty() {
            &self.release_obstacles
        } else {
            joined = self
                .release_obstacles
                .iter()
                .chain(extra)
                .cloned()
                .collect();
            &joined
        };
        let release_filter = GraspFilter {
            gripper: ctx.gripper,
            contact: ContactConstraint::any(),
            cone: None,
            obstacles,
            clearance_m: 0.0,
            check_pregrasp: true,
        };
        let descent_filter = GraspFilter {
            check_pregrasp: false,
            ..release_filter.clone()
        };
        let lifted: Vec<Isometry3<f64>> = if descent {
            (1..=DESCENT_CHECKS)
                .map(|j| {
                    let dz = LIFT_M * j as f64 / DESCENT_CHECKS as f64;
                    Isometry3::translation(0.0, 0.0, dz) * p.world_from_object
                })
                .collect()
        } else {
            Vec::new()
        };
        let releases = |g: &Grasp| {
            release_filter.check(g, &p.world_from_object).is_none()
                && lifted.iter().all(|w| descent_filter.check(g, w).is_none())
        };
        let mut blocked = 0usize;
        for (k, (g, cone, rule)) in grasps.iter().take(RELEASE_GRASPS).enumerate() {
            if releases(g) {
                // A goal set: further distinct grasps of the same rule that release here too.
                let mut chosen = vec![*g];
                for (h, _, other) in grasps.iter().skip(k + 1) {
                    if chosen.len() > ALTERNATIVE_GRASPS {
                        break;
                    }
                    if !other.same_kind(rule) || !distinct_from(h, &chosen) {
                        continue;
                    }
                    if releases(h) {
                        chosen.push(*h);
                    }
                }
                chosen.remove(0);
                return Ok(Release {
                    placement: *p,
                    grasp: *g,
                    cone: *cone,
                    approach: *rule,
                    alternatives: chosen,
                });
            }
            blocked += 1;
        }
        Err(blocked)
    }
}

/// Samples a placement of `object` on `dest`'s support region whose release is collision-free for one of
/// the grasps (best quality first).
///
/// With `later` transports that can place their objects on the same entity, a placement stands only when
/// those objects can still be placed after it, in order, each with a collision-free release for one of
/// its grasps ([`place_in_order`]: the current object's draws, each followed by up to
/// [`LOOKAHEAD_DRAWS`] draws per later object, clear of the objects placed before it); the later
/// objects' placements found are returned to be reserved for their steps. When no draw leaves room, the
/// first placement with a release stands (as without lookahead) and nothing is reserved. A `reserved`
/// placement (kept for this object by an earlier step) is tried before any draw.
#[allow(clippy::too_many_arguments)]
pub(super) fn place_on(
    ctx: &Context<'_>,
    pc: &PlacementCondition,
    model: &ObjectModel,
    object: &str,
    dest_entity: &str,
    world_from_object: &Isometry3<f64>,
    world: &WorldGeometry,
    grasps: &[(Grasp, ApproachCone, ApproachRule)],
    current: &Layout,
    later: &[Later<'_>],
    reserved: Option<&Reserved<'_>>,
    rng: &mut ChaCha8Rng,
) -> Result<(Release, Vec<Kept>), PlaceFailure> {
    let site = Site::new(
        ctx,
        pc,
        model,
        &[object],
        dest_entity,
        world_from_object,
        world,
        grasps,
        current,
    )?;
    let reserved = reserved.filter(|r| r.dest_entity == dest_entity);
    // The later objects that may come to this entity, with their sites in the world where the objects
    // before them (this one included) have moved away; those placements are added as obstacles.
    let later: Vec<&Later<'_>> = later
        .iter()
        .filter(|l| l.pc.references.iter().any(|b| b.entity == dest_entity))
        .collect();
    let mut moved: Vec<&str> = vec![object];
    let mut sites = Vec::with_capacity(later.len());
    for l in &later {
        moved.push(l.object);
        let Ok(site) = Site::new(
            ctx,
            l.pc,
            l.model,
            &moved,
            dest_entity,
            &l.world_from_object,
            world,
            &l.grasps,
            current,
        ) else {
            // A later object that has no site here cannot be given room here.
            sites.clear();
            break;
        };
        sites.push(site);
    }
    let later = if sites.len() == later.len() {
        later
    } else {
        Vec::new()
    };
    let mut draws = vec![
        if later.is_empty() {
            PLACEMENT_DRAWS
        } else {
            PLACEMENT_DRAWS_WITH_LOOKAHEAD
        } + usize::from(reserved.is_some()),
    ];
    draws.extend(later.iter().map(|_| LOOKAHEAD_DRAWS));
    let mut stats = SamplingStats::default();
    let mut release_blocked = 0usize;
    let mut first_release: Option<Release> = None;
    let found = place_in_order(&draws, rng, &mut |level, k, chosen: &[Chosen], rng| {
        // The objects placed before this level, as obstacles.
        let extra: Vec<Obstacle> = chosen
            .iter()
            .flat_map(|c| match c {
                Chosen::Current(r) => model.obstacles_at(&r.placement.world_from_object),
                Chosen::Later { index, release } => later
                    .get(*index)
                    .map(|l| l.model.obstacles_at(&release.placement.world_from_object))
                    .unwrap_or_default(),
            })
            .collect();
        if level == 0 {
            // The reserved placement is tried with the release the lookahead found there first.
            let reserved_grasps: Vec<(Grasp, ApproachCone, ApproachRule)>;
            let (p, grasps) = match reserved {
                Some(r) if k == 0 => {
                    let kept = &r.kept.release;
                    reserved_grasps = std::iter::once(kept.grasp)
                        .chain(kept.alternatives.iter().copied())
                        .map(|g| (g, kept.cone, kept.approach))
                        .chain(grasps.iter().copied())
                        .collect();
                    (site.reserved(model, r)?, reserved_grasps.as_slice())
                }
                _ => (site.draw(model, &[], rng, &mut stats)?, grasps),
            };
            return match site.release(ctx, &p, grasps, &[], false) {
                Ok(release) => {
                    if first_release.is_none() && !later.is_empty() {
                        first_release = Some(release.clone());
                    }
                    Some(Chosen::Current(Box::new(release)))
                }
                Err(blocked) => {
                    release_blocked += blocked;
                    None
                }
            };
        }
        let index = level - 1;
        let (l, s) = (later.get(index)?, sites.get(index)?);
        let p = s.draw(l.model, &extra, rng, &mut SamplingStats::default())?;
        let release = s.release(ctx, &p, &l.grasps, &extra, true).ok()?;
        Some(Chosen::Later {
            index,
            release: Box::new(release),
        })
    });
    let mut release = None;
    let mut kept = Vec::new();
    for c in found.into_iter().flatten() {
        match c {
            Chosen::Current(r) => release = Some(*r),
            Chosen::Later { index, release } => {
                if let (Some(l), Some(s)) = (later.get(index), sites.get(index)) {
                    let p = release.placement;
                    kept.push(Kept {
                        subtask: l.subtask.to_string(),
                        support_placement: Placement {
                            world_from_object: s.world_from_support.inverse() * p.world_from_object,
                            ..p
                        },
                        release: *release,
                    });
                }
            }
        }
    }
    match release.or(first_release) {
        Some(r) => Ok((r, kept)),
        None => Err(PlaceFailure::Exhausted {
            support: site.label,
            stats,
            release_blocked,
        }),
    }
}

/// Up to [`PLACEMENT_TRIES`] draws on a disc of radius `radius` (the support frame's xy plane): a free yaw,
/// the footprint's enclosing circle (approximated by Badoiu-Clarkson iterations) placed uniformly inside
/// the disc, the object resting on the surface; rejected when it is taller than `max_height_m` or its box
/// meets an obstacle (of `obstacles` or `extra`).
#[allow(clippy::too_many_arguments)]
fn sample_on_disc(
    world_from_surface: &Isometry3<f64>,
    radius: f64,
    model: &ObjectModel,
    footprint: &Footprint,
    rule: &OrientationRule,
    max_height_m: Option<f64>,
    (obstacles, extra): (&[Obstacle], &[Obstacle]),
    rng: &mut ChaCha8Rng,
    stats: &mut SamplingStats,
) -> Option<Placement> {
    let rested: Vec<Point3<f64>> = footprint
        .points
        .iter()
        .map(|p| rule.surface_from_object_rest * p)
        .collect();
    let aabb = Aabb::from_points(&rested)?;
    let height = aabb.max.z - aabb.min.z;
    // Enclosing circle of the rested footprint in the plane.
    let mut c = Vector2::new(aabb.center().x, aabb.center().y);
    for k in 1..200 {
        let far = rested
            .iter()
            .map(|p| Vector2::new(p.x, p.y))
            .max_by(|a, b| (a - c).norm().total_cmp(&(b - c).norm()))?;
        c += (far - c) / (f64::from(k) + 1.0);
    }
    let rho = rested
        .iter()
        .map(|p| (Vector2::new(p.x, p.y) - c).norm())
        .fold(0.0, f64::max);
    for _ in 0..PLACEMENT_TRIES {
        stats.samples += 1;
        if max_height_m.is_some_and(|h| height > h) {
            stats.reject(RejectReason::TooTall);
            continue;
        }
        let room = radius - rho;
        if room < 0.0 {
            stats.reject(RejectReason::OutsideRegion);
            continue;
        }
        let yaw = rng.random::<f64>() * std::f64::consts::TAU - std::f64::consts::PI;
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
        let cr = rot * Vector3::new(c.x, c.y, 0.0);
        let a = rng.random::<f64>() * std::f64::consts::TAU;
        let d = room * rng.random::<f64>().sqrt();
        let x = d * a.cos() - cr.x;
        let y = d * a.sin() - cr.y;
        let surface_from_rest =
            Isometry3::from_parts(Translation3::new(x, y, 0.002 - aabb.min.z), rot);
        let world_from_rest = world_from_surface * surface_from_rest;
        let world_from_object = world_from_rest
            * Isometry3::from_parts(Translation3::identity(), rule.surface_from_object_rest);
        if model.overlaps(&world_from_object, obstacles)
            || model.overlaps(&world_from_object, extra)
        {
            stats.reject(RejectReason::Overlap);
            continue;
        }
        stats.accepted += 1;
        return Some(Placement {
            world_from_object,
            yaw_rad: yaw,
            surface_xy_m: Point2::new(x, y),
        });
    }
    None
}
