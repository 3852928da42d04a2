//! The placement sampler: object poses `world_from_object` on a destination's support surface (a plate, the
//! cabinet top, the drawer bottom) such that the object's footprint lies inside the destination rectangle
//! less a margin, the object rests on the surface (its lowest point at the support height) in its resting
//! orientation with a free or bounded yaw, and its box clears the given obstacle boxes. Metres, radians.
//!
//! Frames: `S` the support surface (origin at the rectangle's centre, z up out of the surface, the
//! rectangle `|x| <= hx, |y| <= hy` in its z = 0 plane); `O` the object's mesh frame. The resting
//! orientation `surface_from_object_rest` is applied first, then the yaw about the surface normal.
//!
//! The boundary test uses the convex hull of the footprint's points projected onto the surface (exact for
//! the points given); the obstacle test uses the object's bounding box in its rested frame (conservative).

use std::f64::consts::{PI, TAU};

use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::collide::Obb;
use super::{RejectReason, SamplingStats};
use crate::geometry::{Aabb, TriMesh};

/// Errors building a placement sampler.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlacementError {
    #[error("placement region field {field} = {value} is invalid: expected {expected}")]
    BadRegion {
        field: &'static str,
        value: f64,
        expected: &'static str,
    },
    #[error("the footprint has no points (or a point is not finite)")]
    EmptyFootprint,
    #[error("yaw range [{min_rad}, {max_rad}] rad is empty or not finite")]
    BadYawRange { min_rad: f64, max_rad: f64 },
}

/// A destination: a rectangle on a support surface, in the world.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlacementRegion {
    /// The support surface frame `S` in the world; its z = 0 plane is the support height.
    pub world_from_surface: Isometry3<f64>,
    /// Half extents of the rectangle along `S`'s x and y, metres.
    pub half_extents_m: Vector2<f64>,
    /// The footprint must stay this far inside the rectangle's edges, metres.
    pub margin_m: f64,
    /// If set, the object's top must lie at most this high above the surface, metres (a drawer's interior).
    pub max_height_m: Option<f64>,
    /// The object's lowest point is put this far above the surface, metres (0 = resting on it).
    pub clearance_above_support_m: f64,
}

impl PlacementRegion {
    /// A rectangle at `world_from_surface` with half extents `(hx, hy)` and a margin; no height limit,
    /// resting on the surface.
    pub fn rectangle(
        world_from_surface: Isometry3<f64>,
        hx: f64,
        hy: f64,
        margin_m: f64,
    ) -> PlacementRegion {
        PlacementRegion {
            world_from_surface,
            half_extents_m: Vector2::new(hx, hy),
            margin_m,
            max_height_m: None,
            clearance_above_support_m: 0.0,
        }
    }

    /// The top face of a world box `top_of` (e.g. the cabinet's top surface): the surface frame at the
    /// centre of its upper face, axes aligned with the world.
    pub fn top_of(top_of: &Aabb, margin_m: f64) -> PlacementRegion {
        let c = top_of.center();
        let e = top_of.extent();
        PlacementRegion::rectangle(
            Isometry3::translation(c.x, c.y, top_of.max.z),
            0.5 * e.x,
            0.5 * e.y,
            margin_m,
        )
    }
}

/// The object's shape for placement: points in the object frame (mesh vertices or box corners).
#[derive(Debug, Clone, PartialEq)]
pub struct Footprint {
    pub points: Vec<Point3<f64>>,
}

impl Footprint {
    /// The mesh's vertices.
    pub fn from_mesh(mesh: &TriMesh) -> Footprint {
        Footprint {
            points: mesh.vertices.clone(),
        }
    }

    /// The box's eight corners.
    pub fn from_aabb(aabb: &Aabb) -> Footprint {
        Footprint {
            points: Obb::from_aabb(aabb).corners().to_vec(),
        }
    }
}

/// How the yaw about the surface normal is chosen.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "yaw", rename_all = "snake_case")]
pub enum YawRule {
    /// Uniform over `[-pi, pi)`.
    Free,
    /// Uniform over `[min_rad, max_rad]`.
    Range { min_rad: f64, max_rad: f64 },
    /// Exactly `rad`.
    Fixed { rad: f64 },
}

/// The object's orientation on the surface: a resting orientation, then a yaw.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OrientationRule {
    /// Rotation from the object frame to the surface frame before the yaw (identity: upright, the
    /// object's z along the surface normal).
    pub surface_from_object_rest: UnitQuaternion<f64>,
    pub yaw: YawRule,
}

impl OrientationRule {
    /// Upright (object z along the surface normal) with the given yaw rule.
    pub fn upright(yaw: YawRule) -> OrientationRule {
        OrientationRule {
            surface_from_object_rest: UnitQuaternion::identity(),
            yaw,
        }
    }
}

/// A sampled placement.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Placement {
    pub world_from_object: Isometry3<f64>,
    /// The yaw about the surface normal, radians.
    pub yaw_rad: f64,
    /// Where the object's rest-frame origin projects in the surface rectangle, metres.
    pub surface_xy_m: Point2<f64>,
}

/// A placement sampler for one destination, footprint and orientation rule; immutable, share by `&`.
#[derive(Debug, Clone)]
pub struct PlacementSampler {
    region: PlacementRegion,
    rule: OrientationRule,
    /// Convex hull of the rested footprint projected onto the surface plane (counter-clockwise).
    hull: Vec<Point2<f64>>,
    /// The rested footprint's box (after the resting rotation, before yaw and translation).
    rest_aabb: Aabb,
}

impl PlacementSampler {
    /// Checks the inputs and precomputes the rested footprint. Errors for non-finite poses, non-positive
    /// half extents, negative margins or clearances, an empty footprint or an empty yaw range.
    pub fn new(
        region: PlacementRegion,
        footprint: &Footprint,
        rule: OrientationRule,
    ) -> Result<PlacementSampler, PlacementError> {
        let bad = |field, value, expected| {
            Err(PlacementError::BadRegion {
                field,
                value,
                expected,
            })
        };
        let pose = region.world_from_surface;
        let pose_finite = pose.translation.vector.iter().all(|v| v.is_finite())
            && pose.rotation.coords.iter().all(|v| v.is_finite());
        if !pose_finite {
            return bad("world_from_surface", f64::NAN, "a finite pose");
        }
        for (field, value) in [
            ("half_extents_m.x", region.half_extents_m.x),
            ("half_extents_m.y", region.half_extents_m.y),
        ] {
            if !(value > 0.0 && value.is_finite()) {
                return bad(field, value, "a finite value > 0");
            }
        }
        if !(region.margin_m >= 0.0 && region.margin_m.is_finite()) {
            return bad("margin_m", region.margin_m, "a finite value >= 0");
        }
        if !(region.clearance_above_support_m >= 0.0
            && region.clearance_above_support_m.is_finite())
        {
            return bad(
                "clearance_above_support_m",
                region.clearance_above_support_m,
                "a finite value >= 0",
            );
        }
        if let Some(h) = region.max_height_m {
            if h.is_nan() || h <= 0.0 {
                return bad("max_height_m", h, "a value > 0");
            }
        }
        match rule.yaw {
            YawRule::Range { min_rad, max_rad }
                if !(min_rad <= max_rad && (max_rad - min_rad).is_finite()) =>
            {
                return Err(PlacementError::BadYawRange { min_rad, max_rad });
            }
            YawRule::Fixed { rad } if !rad.is_finite() => {
                return Err(PlacementError::BadYawRange {
                    min_rad: rad,
                    max_rad: rad,
                });
            }
            _ => {}
        }
        let rested: Vec<Point3<f64>> = footprint
            .points
            .iter()
            .map(|p| rule.surface_from_object_rest * p)
            .collect();
        if rested
            .iter()
            .any(|p| !p.coords.iter().all(|v| v.is_finite()))
        {
            return Err(PlacementError::EmptyFootprint);
        }
        let Some(rest_aabb) = Aabb::from_points(&rested) else {
            return Err(PlacementError::EmptyFootprint);
        };
        let hull = convex_hull(rested.iter().map(|p| Point2::new(p.x, p.y)).collect());
        Ok(PlacementSampler {
            region,
            rule,
            hull,
            rest_aabb,
        })
    }

    /// Up to `attempts` draws; the first placement that passes every test, with counts (`samples` =
    /// attempts made). `obstacles` are world-frame boxes (other objects already on the surface, walls).
    pub fn sample(
        &self,
        obstacles: &[Obb],
        rng: &mut ChaCha8Rng,
        attempts: usize,
    ) -> (Option<Placement>, SamplingStats) {
        let mut stats = SamplingStats::default();
        let r = &self.region;
        let (hx, hy) = (
            r.half_extents_m.x - r.margin_m,
            r.half_extents_m.y - r.margin_m,
        );
        let height = self.rest_aabb.max.z - self.rest_aabb.min.z + r.clearance_above_support_m;
        for _ in 0..attempts {
            stats.samples += 1;
            let yaw = match self.rule.yaw {
                YawRule::Free => rng.random::<f64>() * TAU - PI,
                YawRule::Range { min_rad, max_rad } => {
                    min_rad + rng.random::<f64>() * (max_rad - min_rad)
                }
                YawRule::Fixed { rad } => rad,
            };
            // Uniform over the shrunk rectangle (collapsed to its centre line when it has no width).
            let x = (2.0 * rng.random::<f64>() - 1.0) * hx.max(0.0);
            let y = (2.0 * rng.random::<f64>() - 1.0) * hy.max(0.0);
            if r.max_height_m.is_some_and(|h| height > h) {
                stats.reject(RejectReason::TooTall);
                continue;
            }
            let (s, c) = yaw.sin_cos();
            let inside = self.hull.iter().all(|p| {
                let qx = c * p.x - s * p.y + x;
                let qy = s * p.x + c * p.y + y;
                qx.abs() <= hx && qy.abs() <= hy
            });
            if !inside {
                stats.reject(RejectReason::OutsideRegion);
                continue;
            }
            let yaw_rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
            let lift = r.clearance_above_support_m - self.rest_aabb.min.z;
            let surface_from_rest = Isometry3::from_parts(Translation3::new(x, y, lift), yaw_rot);
            let world_from_rest = r.world_from_surface * surface_from_rest;
            let body = Obb::from_aabb(&self.rest_aabb).transformed(&world_from_rest);
            if obstacles.iter().any(|o| o.overlaps(&body)) {
                stats.reject(RejectReason::Overlap);
                continue;
            }
            stats.accepted = 1;
            let world_from_object = world_from_rest
                * Isometry3::from_parts(
                    Translation3::identity(),
                    self.rule.surface_from_object_rest,
                );
            return (
                Some(Placement {
                    world_from_object,
                    yaw_rad: yaw,
                    surface_xy_m: Point2::new(x, y),
                }),
                stats,
            );
        }
        (None, stats)
    }

    /// The object's box in the world for a placement it returned (for use as the next obstacle).
    pub fn placed_box(&self, placement: &Placement) -> Obb {
        let world_from_rest = placement.world_from_object
            * Isometry3::from_parts(
                Translation3::identity(),
                self.rule.surface_from_object_rest.inverse(),
            );
        Obb::from_aabb(&self.rest_aabb).transformed(&world_from_rest)
    }
}

/// One-shot form of [`PlacementSampler::new`] + [`PlacementSampler::sample`], for a single draw.
pub fn sample_placement(
    region: &PlacementRegion,
    footprint: &Footprint,
    rule: &OrientationRule,
    obstacles: &[Obb],
    rng: &mut ChaCha8Rng,
    attempts: usize,
) -> Result<(Option<Placement>, SamplingStats), PlacementError> {
    Ok(PlacementSampler::new(*region, footprint, *rule)?.sample(obstacles, rng, attempts))
}

/// One draw of [`place_in_order`]: `(level, try_index, chosen, rng)` to a placement of that level's object,
/// or `None` when the draw found none.
pub type OrderedDraw<'a, P> = dyn FnMut(usize, usize, &[P], &mut ChaCha8Rng) -> Option<P> + 'a;

/// Placements of several objects in one destination, in order, by a depth-first search with lookahead:
/// level `k` (the `k`-th object of the order) makes up to `draws[k]` draws, each given the placements
/// chosen for the levels before it (`draw(k, try_index, chosen, rng)`), and a draw stands only when every
/// later level can still be placed after it; otherwise the next draw of the same level is tried. The
/// first complete assignment, or `None` once level 0's draws are used up. One `rng` in a fixed order of
/// draws: the same seed gives the same layout. With one level this is a plain loop of up to `draws[0]`
/// draws.
///
/// Greedy placement (each object on its own, in order) can put an early object where a later one no
/// longer fits; this search rejects such a placement as soon as a later level finds no room after it.
/// Its cost is at most the product of the levels' draws.
pub fn place_in_order<P>(
    draws: &[usize],
    rng: &mut ChaCha8Rng,
    draw: &mut OrderedDraw<'_, P>,
) -> Option<Vec<P>> {
    fn search<P>(
        chosen: &mut Vec<P>,
        draws: &[usize],
        rng: &mut ChaCha8Rng,
        draw: &mut OrderedDraw<'_, P>,
    ) -> bool {
        let level = chosen.len();
        let Some(&n) = draws.get(level) else {
            return true;
        };
        for k in 0..n {
            let Some(p) = draw(level, k, chosen, rng) else {
                continue;
            };
            chosen.push(p);
            if search(chosen, draws, rng, draw) {
                return true;
            }
            chosen.pop();
        }
        false
    }
    let mut chosen = Vec::with_capacity(draws.len());
    search(&mut chosen, draws, rng, draw).then_some(chosen)
}

/// Placements of several objects in one region (one sampler per object, in the order they are placed)
/// that clear the `obstacles` and each other's boxes, by [`place_in_order`]: `draws` draws per object, each
/// up to `tries` sampler tries. The counts of every try go into the returned stats.
pub fn sample_jointly(
    samplers: &[PlacementSampler],
    obstacles: &[Obb],
    rng: &mut ChaCha8Rng,
    draws: usize,
    tries: usize,
) -> (Option<Vec<Placement>>, SamplingStats) {
    let mut stats = SamplingStats::default();
    let per_level = vec![draws; samplers.len()];
    let found = place_in_order(
        &per_level,
        rng,
        &mut |level, _, chosen: &[Placement], rng| {
            let sampler = samplers.get(level)?;
            let mut blocking: Vec<Obb> = obstacles.to_vec();
            blocking.extend(samplers.iter().zip(chosen).map(|(s, p)| s.placed_box(p)));
            let (p, s) = sampler.sample(&blocking, rng, tries);
            stats.merge(&s);
            p
        },
    );
    (found, stats)
}

/// Andrew's monotone chain; counter-clockwise, without repeated points. Fewer than three distinct points
/// are returned as they are.
fn convex_hull(mut pts: Vec<Point2<f64>>) -> Vec<Point2<f64>> {
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>| (a - o).perp(&(b - o));
    let mut hull: Vec<Point2<f64>> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Point2<f64>>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for p in iter {
            while hull.len() >= start + 2 {
                let (Some(a), Some(b)) = (hull.get(hull.len() - 2), hull.last()) else {
                    break;
                };
                if cross(a, b, p) <= 0.0 {
                    hull.pop();
                } else {
                    break;
                }
            }
            hull.push(*p);
        }
        hull.pop();
    }
    hull
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn hull_of_a_square_with_interior_points() {
        let pts = vec![
            Point2::new(0.0, 0.0),
            Point2::new(1.0, 0.0),
            Point2::new(0.5, 0.5),
            Point2::new(1.0, 1.0),
            Point2::new(0.0, 1.0),
            Point2::new(0.5, 0.0),
        ];
        let h = convex_hull(pts);
        assert_eq!(h.len(), 4, "{h:?}");
        assert!(!h.contains(&Point2::new(0.5, 0.5)));
    }

    #[test]
    fn bad_inputs_are_errors() {
        let fp = Footprint::from_aabb(&Aabb {
            min: Point3::new(-0.01, -0.01, 0.0),
            max: Point3::new(0.01, 0.01, 0.02),
        });
        let region = PlacementRegion::rectangle(Isometry3::identity(), 0.1, 0.0, 0.0);
        let err = PlacementSampler::new(region, &fp, OrientationRule::upright(YawRule::Free))
            .unwrap_err();
        assert!(matches!(
            err,
            PlacementError::BadRegion {
                field: "half_extents_m.y",
                ..
            }
        ));
        let region = PlacementRegion::rectangle(Isometry3::identity(), 0.1, 0.1, 0.0);
        let rule = OrientationRule::upright(YawRule::Range {
            min_rad: 1.0,
            max_rad: 0.0,
        });
        assert!(matches!(
            PlacementSampler::new(region, &fp, rule),
            Err(PlacementError::BadYawRange { .. })
        ));
        let empty = Footprint { points: vec![] };
        assert_eq!(
            PlacementSampler::new(region, &empty, OrientationRule::upright(YawRule::Free))
                .unwrap_err(),
            PlacementError::EmptyFootprint
        );
    }

    /// A long "banana" and a square "orange" in a strip 20 cm x 11.6 cm, the orange first: the banana
    /// spans the strip's length, so it fits only beside an orange placed near one long edge. Greedy
    /// placement mostly leaves no room; the joint search always finds a layout, and the same one for the
    /// same seed.
    #[test]
    fn joint_placement_leaves_room_for_the_later_object() {
        let boxed = |hx: f64, hy: f64, h: f64| {
            Footprint::from_aabb(&Aabb {
                min: Point3::new(-hx, -hy, 0.0),
                max: Point3::new(hx, hy, h),
            })
        };
        let region = PlacementRegion::rectangle(Isometry3::identity(), 0.1, 0.058, 0.0);
        let fixed = OrientationRule::upright(YawRule::Fixed { rad: 0.0 });
        let orange = PlacementSampler::new(region, &boxed(0.035, 0.035, 0.07), fixed).unwrap();
        let banana = PlacementSampler::new(region, &boxed(0.09, 0.02, 0.03), fixed).unwrap();
        let samplers = [orange, banana];
        let mut greedy_failed = 0;
        for seed in 0..20 {
            // Greedy: the orange on its own, then the banana beside it.
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let (o, _) = samplers[0].sample(&[], &mut rng, 40);
            let o = o.unwrap();
            let (b, _) = samplers[1].sample(&[samplers[0].placed_box(&o)], &mut rng, 40 * 5);
            if b.is_none() {
                greedy_failed += 1;
            }
            // Joint: every seed gives a layout, both inside the region and clear of each other.
            let (layout, stats) =
                sample_jointly(&samplers, &[], &mut ChaCha8Rng::seed_from_u64(seed), 60, 40);
            let layout = layout.unwrap_or_else(|| panic!("seed {seed}: no layout ({stats})"));
            assert_eq!(layout.len(), 2);
            let boxes: Vec<Obb> = samplers
                .iter()
                .zip(&layout)
                .map(|(s, p)| s.placed_box(p))
                .collect();
            assert!(!boxes[0].overlaps(&boxes[1]), "seed {seed}: {layout:?}");
            for (b, (hx, hy)) in boxes.iter().zip([(0.035, 0.035), (0.09, 0.02)]) {
                assert!(b.center.x.abs() + hx <= 0.1 + 1e-9, "seed {seed}: {b:?}");
                assert!(b.center.y.abs() + hy <= 0.058 + 1e-9, "seed {seed}: {b:?}");
            }
            // Room for the banana means the orange sits near a long edge.
            assert!(layout[0].surface_xy_m.y.abs() >= 0.017 - 1e-9, "{layout:?}");
            let (again, _) =
                sample_jointly(&samplers, &[], &mut ChaCha8Rng::seed_from_u64(seed), 60, 40);
            assert_eq!(again, Some(layout));
        }
        assert!(
            greedy_failed >= 10,
            "greedy placement failed on {greedy_failed} of 20 seeds"
        );
    }

    #[test]
    fn one_level_is_a_plain_loop_of_draws() {
        let mut calls = Vec::new();
        let found = place_in_order(
            &[5],
            &mut ChaCha8Rng::seed_from_u64(0),
            &mut |level, k, _: &[usize], _| {
                calls.push((level, k));
                (k == 3).then_some(k)
            },
        );
        assert_eq!(found, Some(vec![3]));
        assert_eq!(calls, vec![(0, 0), (0, 1), (0, 2), (0, 3)]);
        // A later level that never fits exhausts every draw of the first.
        let mut first = 0;
        let none = place_in_order(
            &[4, 2],
            &mut ChaCha8Rng::seed_from_u64(0),
            &mut |level, k, _: &[usize], _| {
                if level == 0 {
                    first += 1;
                    Some(k)
                } else {
                    None
                }
            },
        );
        assert_eq!(none, None);
        assert_eq!(first, 4);
    }

    #[test]
    fn too_big_a_footprint_is_never_placed() {
        let fp = Footprint::from_aabb(&Aabb {
            min: Point3::new(-0.2, -0.2, 0.0),
            max: Point3::new(0.2, 0.2, 0.05),
        });
        let region = PlacementRegion::rectangle(Isometry3::identity(), 0.1, 0.1, 0.0);
        let s =
            PlacementSampler::new(region, &fp, OrientationRule::upright(YawRule::Free)).unwrap();
        let (p, stats) = s.sample(&[], &mut ChaCha8Rng::seed_from_u64(0), 50);
        assert!(p.is_none());
        assert_eq!(stats.rejected_for(RejectReason::OutsideRegion), 50);
    }
}
