//! The antipodal grasp sampler (after Dex-Net's antipodal sampler; our own code). For each area-weighted
//! surface point `p1` with outward normal `n1`, a grasp axis is drawn in a small cone about the inward
//! normal `-n1` and cast as a ray through the mesh; every point `p2` where the ray leaves the solid within
//! the gripper's usable aperture is a candidate opposing contact. A pair is antipodal when both inward
//! normals lie in the friction cone of the axis: `angle(axis, -n1) <= atan(mu)` and
//! `angle(-axis, -n2) <= atan(mu)`. Each pair gives `rotations` gripper poses about the axis
//! (`object_from_gripper`, TCP convention: z = approach, y = closing axis from `p1` to `p2`, origin at the
//! midpoint shifted along z so the pads are centred on the contacts). All in the object's mesh frame,
//! metres.

use std::f64::consts::TAU;

use nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3,
};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::bvh::{RayHit, TriangleBvh};
use super::filter::GraspFilter;
use super::grasp::Grasp;
use super::gripper::GripperModel;
use super::{RejectReason, SamplingStats};
use crate::geometry::TriMesh;

/// Errors building a sampler.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SamplerError {
    #[error("the mesh has no triangle with a positive area ({triangles} triangles given)")]
    NoTriangles { triangles: usize },
    #[error(
        "the mesh is inside out (signed volume {signed_volume_m3:e} m^3 < 0): its triangles wind clockwise \
         seen from outside, so its normals point inwards"
    )]
    InsideOut { signed_volume_m3: f64 },
    #[error("parameter {field} = {value} is invalid: expected {expected}")]
    BadParameter {
        field: &'static str,
        value: f64,
        expected: &'static str,
    },
}

/// Sampler settings.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AntipodalParams {
    /// Coulomb friction coefficient `mu`; the friction cone's half angle is `atan(mu)`.
    pub friction_coefficient: f64,
    /// Half angle of the cone about the inward normal from which grasp axes are drawn, radians.
    pub axis_perturbation_rad: f64,
    /// Axes drawn per surface point (count).
    pub directions_per_sample: u32,
    /// Gripper poses per contact pair (count), evenly spaced about the axis from a random start angle.
    pub rotations: u32,
    /// Drop poses whose gripper boxes cut the object itself (at the grasp or along the pre-grasp retreat).
    pub check_object_collision: bool,
}

impl Default for AntipodalParams {
    /// `mu` 0.5, axes within 0.1 rad of the inward normal, 1 axis per point, 8 rotations, object check on.
    fn default() -> Self {
        AntipodalParams {
            friction_coefficient: 0.5,
            axis_perturbation_rad: 0.1,
            directions_per_sample: 1,
            rotations: 8,
            check_object_collision: true,
        }
    }
}

/// An antipodal sampler over one mesh; immutable once built, share it by `&`.
#[derive(Debug, Clone)]
pub struct AntipodalSampler {
    bvh: TriangleBvh,
    /// Cumulative triangle areas in hierarchy order.
    cdf: Vec<f64>,
    gripper: GripperModel,
    params: AntipodalParams,
    cos_friction: f64,
}

impl AntipodalSampler {
    /// Builds the triangle hierarchy and area table. Errors when the mesh has no triangle of positive area
    /// or a parameter is out of range (`mu > 0`, perturbation in `[0, pi/2)`, at least one direction and
    /// one rotation, `0 <= min_width < max_aperture - margin`).
    pub fn new(
        mesh: &TriMesh,
        gripper: GripperModel,
        params: AntipodalParams,
    ) -> Result<AntipodalSampler, SamplerError> {
        let bad = |field, value, expected| {
            Err(SamplerError::BadParameter {
                field,
                value,
                expected,
            })
        };
        if !(params.friction_coefficient > 0.0 && params.friction_coefficient.is_finite()) {
            return bad(
                "friction_coefficient",
                params.friction_coefficient,
                "a finite value > 0",
            );
        }
        if !(0.0..std::f64::consts::FRAC_PI_2).contains(&params.axis_perturbation_rad) {
            return bad(
                "axis_perturbation_rad",
                params.axis_perturbation_rad,
                "a value in [0, pi/2)",
            );
        }
        if params.directions_per_sample == 0 {
            return bad("directions_per_sample", 0.0, "at least 1");
        }
        if params.rotations == 0 {
            return bad("rotations", 0.0, "at least 1");
        }
        if !(gripper.min_width_m >= 0.0 && gripper.min_width_m < gripper.max_width_m()) {
            return bad(
                "min_width_m",
                gripper.min_width_m,
                "a value in [0, max_aperture_m - aperture_margin_m)",
            );
        }
        let bvh = TriangleBvh::new(mesh);
        let mut total = 0.0;
        let cdf: Vec<f64> = bvh
            .triangles()
            .iter()
            .map(|t| {
                total += t.area;
                total
            })
            .collect();
        if bvh.is_empty() || total.is_nan() || total <= 0.0 {
            return Err(SamplerError::NoTriangles {
                triangles: mesh.triangles.len(),
            });
        }
        // Divergence theorem: positive for a closed mesh with outward normals (open meshes give some
        // value; only a clearly negative one is refused).
        let signed_volume_m3: f64 = bvh
            .triangles()
            .iter()
            .map(|t| t.v0.coords.dot(&t.normal) * t.area / 3.0)
            .sum();
        if signed_volume_m3 < -1e-12 {
            return Err(SamplerError::InsideOut { signed_volume_m3 });
        }
        Ok(AntipodalSampler {
            bvh,
            cdf,
            gripper,
            params,
            cos_friction: params.friction_coefficient.atan().cos(),
        })
    }

    /// The gripper model the poses were built for.
    pub fn gripper(&self) -> &GripperModel {
        &self.gripper
    }

    /// The settings.
    pub fn params(&self) -> &AntipodalParams {
        &self.params
    }

    /// The triangle hierarchy (object frame).
    pub fn bvh(&self) -> &TriangleBvh {
        &self.bvh
    }

    /// Draws `n_surface_samples` surface points and returns the grasps they give, with counts.
    pub fn sample(
        &self,
        rng: &mut ChaCha8Rng,
        n_surface_samples: usize,
    ) -> (Vec<Grasp>, SamplingStats) {
        self.sample_impl(rng, n_surface_samples, None)
    }

    /// Like [`sample`](Self::sample) followed by [`filter_grasps`](super::filter::filter_grasps), but with
    /// the filter pushed into the sampler: pairs outside the contact constraint are dropped before any pose
    /// is built (counted once per pair as `region`), and the `rotations` poses of a pair are spread over
    /// the arc of rotations whose approach lies in the filter's cone (a pair with no such rotation counts
    /// once as `approach_cone`) instead of over the full circle. Each pose meets the filter's scene tests
    /// before the (costlier) test against the object itself, so a pose failing both is counted under the
    /// filter's reason. Every returned grasp passes `filter.check(grasp, world_from_object)`. Same seed,
    /// same output.
    pub fn sample_filtered(
        &self,
        rng: &mut ChaCha8Rng,
        n_surface_samples: usize,
        world_from_object: &Isometry3<f64>,
        filter: &GraspFilter<'_>,
    ) -> (Vec<Grasp>, SamplingStats) {
        self.sample_impl(rng, n_surface_samples, Some((world_from_object, filter)))
    }

    fn sample_impl(
        &self,
        rng: &mut ChaCha8Rng,
        n_surface_samples: usize,
        filter: Option<(&Isometry3<f64>, &GraspFilter<'_>)>,
    ) -> (Vec<Grasp>, SamplingStats) {
        // The cone's axis in the object frame.
        let cone_object = filter.and_then(|(world_from_object, f)| {
            f.cone.map(|c| {
                (
                    world_from_object.rotation.inverse() * c.direction.into_inner(),
                    c.half_angle_rad,
                )
            })
        });
        let mut grasps = Vec::new();
        let mut stats = SamplingStats::default();
        let mut hits: Vec<RayHit> = Vec::with_capacity(16);
        let total = self.cdf.last().copied().unwrap_or(0.0);
        let max_w = self.gripper.max_width_m();
        let min_w = self.gripper.min_width_m;
        let tris = self.bvh.triangles();
        for _ in 0..n_surface_samples {
            let r: f64 = rng.random::<f64>() * total;
            let index = self
                .cdf
                .partition_point(|&c| c < r)
                .min(tris.len().saturating_sub(1));
            let Some(tri) = tris.get(index) else {
                continue;
            };
            let s = rng.random::<f64>().sqrt();
            let b = rng.random::<f64>();
            let p1 = tri.v0 + tri.e1 * (s * (1.0 - b)) + tri.e2 * (s * b);
            let inward = -tri.normal.into_inner();
            for _ in 0..self.params.directions_per_sample {
                stats.samples += 1;
                let axis = cone_direction(&inward, self.params.axis_perturbation_rad, rng);
                self.bvh
                    .ray_hits(&p1, &axis, 1e-7, f64::INFINITY, &mut hits);
                let mut any_exit = false;
                let mut in_range = false;
                for hit in hits.iter().filter(|h| h.exits) {
                    any_exit = true;
                    if hit.t > max_w {
                        break;
                    }
                    if hit.t < min_w {
                        continue;
                    }
                    in_range = true;
                    let cos1 = axis.dot(&inward);
                    let cos2 = axis.dot(&hit.normal);
                    if cos1.min(cos2) < self.cos_friction {
                        stats.reject(RejectReason::FrictionCone);
                        continue;
                    }
                    let p2 = p1 + axis.into_inner() * hit.t;
                    let pair = Pair {
                        p1,
                        p2,
                        n1: tri.normal,
                        n2: hit.normal,
                        axis,
                        width: hit.t,
                        quality: cos1.min(cos2),
                    };
                    let arc = match (filter, cone_object) {
                        (Some((_, f)), _) if !f.contact.admits_contacts(&[p1, p2], hit.t) => {
                            stats.reject(RejectReason::Region);
                            continue;
                        }
                        (_, Some((d, alpha))) => match admissible_arc(&axis, &d, alpha) {
                            Some(arc) => arc,
                            None => {
                                stats.reject(RejectReason::ApproachCone);
                                continue;
                            }
                        },
                        _ => Arc::Full,
                    };
                    self.emit_rotations(&pair, arc, filter, rng, &mut grasps, &mut stats);
                }
                if !any_exit {
                    stats.reject(RejectReason::NoOpposingContact);
                } else if !in_range {
                    stats.reject(RejectReason::Aperture);
                }
            }
        }
        stats.accepted = grasps.len() as u64;
        (grasps, stats)
    }

    fn emit_rotations(
        &self,
        pair: &Pair,
        arc: Arc,
        filter: Option<(&Isometry3<f64>, &GraspFilter<'_>)>,
        rng: &mut ChaCha8Rng,
        out: &mut Vec<Grasp>,
        stats: &mut SamplingStats,
    ) {
        let y = pair.axis.into_inner();
        let (b1, b2) = orthonormal_basis(&y);
        let n = self.params.rotations;
        let (first, span) = match arc {
            Arc::Full => (0.0, TAU),
            Arc::Between { start, span } => (start, span),
        };
        let step = span / f64::from(n);
        let start = first + rng.random::<f64>() * step;
        let mid = nalgebra::center(&pair.p1, &pair.p2);
        for k in 0..n {
            let theta = start + step * f64::from(k);
            let z = b1 * theta.cos() + b2 * theta.sin();
            let x = y.cross(&z);
            let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
                Matrix3::from_columns(&[x, y, z]),
            ));
            let origin = mid + z * self.gripper.pad_center_depth_m;
            let pose = Isometry3::from_parts(Translation3::from(origin.coords), rotation);
            let grasp = Grasp {
                object_from_gripper: pose,
                contacts: [pair.p1, pair.p2],
                normals: [pair.n1, pair.n2],
                width_m: pair.width,
                approach: Unit::new_unchecked(z),
                axis: pair.axis,
                quality: pair.quality,
            };
            // The filter's tests (boxes against a few obstacles) are cheaper than the object's own.
            if let Some((world_from_object, f)) = filter {
                if let Some(reason) = f.check(&grasp, world_from_object) {
                    stats.reject(reason);
                    continue;
                }
            }
            if self.params.check_object_collision && self.hits_object(&pose, pair.width) {
                stats.reject(RejectReason::ObjectCollision);
                continue;
            }
            out.push(grasp);
        }
    }

    /// Whether the gripper at `object_from_tcp` (finger opening `width`, metres) or along its pre-grasp
    /// retreat meets the object's own surface (the test behind `object_collision`).
    pub fn hits_object(&self, object_from_tcp: &Isometry3<f64>, width: f64) -> bool {
        let g = &self.gripper;
        if g.boxes_at(object_from_tcp, width)
            .iter()
            .any(|b| self.bvh.overlaps_obb(b))
        {
            return true;
        }
        let open = g.pregrasp_width_m(width);
        g.pregrasp_poses(object_from_tcp).any(|pose| {
            g.boxes_at(&pose, open)
                .iter()
                .any(|b| self.bvh.overlaps_obb(b))
        })
    }
}

/// The rotations about the grasp axis to spread poses over.
#[derive(Debug, Clone, Copy)]
enum Arc {
    Full,
    /// Angles `start ..= start + span`, radians, measured from the first basis vector about the axis.
    Between {
        start: f64,
        span: f64,
    },
}

/// The rotations `theta` about unit `axis` for which the approach `z(theta) = cos(theta) b1 + sin(theta) b2`
/// satisfies `z . d >= cos(alpha)` (d unit): `None` if there are none. The arc is shrunk by 1e-9 rad at
/// each end so that rounding cannot put a pose outside the cone.
fn admissible_arc(axis: &Vector3<f64>, d: &Vector3<f64>, alpha: f64) -> Option<Arc> {
    let (b1, b2) = orthonormal_basis(axis);
    let (p, q) = (b1.dot(d), b2.dot(d));
    let amplitude = p.hypot(q);
    let c = alpha.cos();
    // z . d = amplitude * cos(theta - phi).
    if amplitude < 1e-12 {
        return (c <= 0.0).then_some(Arc::Full);
    }
    let ratio = c / amplitude;
    if ratio > 1.0 {
        return None;
    }
    if ratio <= -1.0 {
        return Some(Arc::Full);
    }
    let phi = q.atan2(p);
    let half = ratio.acos() - 1e-9;
    if half <= 0.0 {
        return None;
    }
    Some(Arc::Between {
        start: phi - half,
        span: 2.0 * half,
    })
}

struct Pair {
    p1: Point3<f64>,
    p2: Point3<f64>,
    n1: Unit<Vector3<f64>>,
    n2: Unit<Vector3<f64>>,
    axis: Unit<Vector3<f64>>,
    width: f64,
    quality: f64,
}

/// Two unit vectors completing `n` (unit) to a right-handed orthonormal basis (Duff et al., 2017).
pub(crate) fn orthonormal_basis(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let sign = 1.0f64.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (
        Vector3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        Vector3::new(b, sign + n.y * n.y * a, -n.y),
    )
}

/// A direction drawn uniformly (by solid angle) from the cone of half angle `half_angle` about unit `axis`.
fn cone_direction(
    axis: &Vector3<f64>,
    half_angle: f64,
    rng: &mut ChaCha8Rng,
) -> Unit<Vector3<f64>> {
    let u = rng.random::<f64>();
    let phi = TAU * rng.random::<f64>();
    let cos_t = 1.0 - u * (1.0 - half_angle.cos());
    let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
    let (b1, b2) = orthonormal_basis(axis);
    Unit::new_normalize(axis * cos_t + (b1 * phi.cos() + b2 * phi.sin()) * sin_t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::shapes::{closed_box, hollow_cup, CupShape};
    use rand::SeedableRng;

    #[test]
    fn basis_is_orthonormal_and_right_handed() {
        for n in [
            Vector3::z(),
            -Vector3::z(),
            Vector3::new(0.3, -0.4, 0.2).normalize(),
        ] {
            let (b1, b2) = orthonormal_basis(&n);
            assert!((b1.norm() - 1.0).abs() < 1e-12 && (b2.norm() - 1.0).abs() < 1e-12);
            assert!(
                b1.dot(&n).abs() < 1e-12 && b2.dot(&n).abs() < 1e-12 && b1.dot(&b2).abs() < 1e-12
            );
            assert!((b1.cross(&b2) - n).norm() < 1e-12);
        }
    }

    #[test]
    fn box_grasps_are_antipodal_within_aperture_with_tcp_convention() {
        // A 5 x 6 x 20 cm box: only the x and y pairs of faces fit the 7.5 cm usable aperture.
        let mesh = closed_box(Vector3::new(0.025, 0.03, 0.10));
        let sampler =
            AntipodalSampler::new(&mesh, GripperModel::panda(), AntipodalParams::default())
                .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (grasps, stats) = sampler.sample(&mut rng, 500);
        assert!(grasps.len() > 500, "{stats}");
        // The z faces (20 cm apart) are out of the aperture.
        assert!(stats.rejected_for(RejectReason::Aperture) > 20, "{stats}");
        let cos_mu = 0.5f64.atan().cos();
        for g in &grasps {
            assert!(
                g.width_m <= 0.075 && g.width_m >= 0.05 - 1e-9,
                "{}",
                g.width_m
            );
            let axis = (g.contacts[1] - g.contacts[0]).normalize();
            assert!((axis - g.axis.into_inner()).norm() < 1e-9);
            assert!(axis.dot(&-g.normals[0].into_inner()) >= cos_mu);
            assert!(axis.dot(&g.normals[1].into_inner()) >= cos_mu);
            let r = g.object_from_gripper.rotation;
            assert!((r * Vector3::y() - g.axis.into_inner()).norm() < 1e-9);
            assert!((r * Vector3::z() - g.approach.into_inner()).norm() < 1e-9);
            assert!(g.axis.dot(&g.approach).abs() < 1e-9);
            // The TCP is the midpoint (the Panda's pads are centred on its plane).
            let mid = nalgebra::center(&g.contacts[0], &g.contacts[1]);
            let tcp = Point3::from(g.object_from_gripper.translation.vector);
            assert!((tcp - mid).norm() < 1e-12);
        }
        // A gripper whose pads sit 1 cm behind its TCP: the TCP moves 1 cm past the midpoint.
        let deep = GripperModel {
            pad_center_depth_m: 0.01,
            ..GripperModel::panda()
        };
        let sampler = AntipodalSampler::new(&mesh, deep, AntipodalParams::default()).unwrap();
        let (grasps, _) = sampler.sample(&mut rng, 50);
        assert!(!grasps.is_empty());
        for g in &grasps {
            let mid = nalgebra::center(&g.contacts[0], &g.contacts[1]);
            let tcp = Point3::from(g.object_from_gripper.translation.vector);
            assert!((tcp - (mid + g.approach.into_inner() * 0.01)).norm() < 1e-12);
        }
    }

    #[test]
    fn same_seed_same_grasps_and_different_seed_different_grasps() {
        let mesh = hollow_cup(&CupShape::default());
        let sampler =
            AntipodalSampler::new(&mesh, GripperModel::panda(), AntipodalParams::default())
                .unwrap();
        let a = sampler.sample(&mut ChaCha8Rng::seed_from_u64(42), 300);
        let b = sampler.sample(&mut ChaCha8Rng::seed_from_u64(42), 300);
        let c = sampler.sample(&mut ChaCha8Rng::seed_from_u64(43), 300);
        assert!(!a.0.is_empty());
        assert_eq!(a, b);
        assert_ne!(a.0, c.0);
    }

    #[test]
    fn object_collision_check_removes_poses_that_cut_the_cup() {
        let mesh = hollow_cup(&CupShape::default());
        let unchecked = AntipodalParams {
            check_object_collision: false,
            ..AntipodalParams::default()
        };
        let raw = AntipodalSampler::new(&mesh, GripperModel::panda(), unchecked).unwrap();
        let checked =
            AntipodalSampler::new(&mesh, GripperModel::panda(), AntipodalParams::default())
                .unwrap();
        let (all, _) = raw.sample(&mut ChaCha8Rng::seed_from_u64(9), 400);
        let (kept, stats) = checked.sample(&mut ChaCha8Rng::seed_from_u64(9), 400);
        // Same draws: the checked set is the unchecked set minus the cutting poses.
        assert_eq!(
            all.len() as u64,
            kept.len() as u64 + stats.rejected_for(RejectReason::ObjectCollision)
        );
        assert!(stats.rejected_for(RejectReason::ObjectCollision) > 0);
        for g in &kept {
            let boxes = checked
                .gripper()
                .boxes_at(&g.object_from_gripper, g.width_m);
            assert!(boxes.iter().all(|b| !checked.bvh().overlaps_obb(b)));
        }
    }

    #[test]
    fn admissible_arc_is_exactly_the_set_of_rotations_inside_the_cone() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (mut some, mut none) = (0, 0);
        for _ in 0..500 {
            let axis = cone_direction(&Vector3::z(), 3.0, &mut rng).into_inner();
            let d = cone_direction(&Vector3::x(), 3.0, &mut rng).into_inner();
            let alpha = rng.random::<f64>() * 2.0;
            let (b1, b2) = orthonormal_basis(&axis);
            let inside = |theta: f64| (b1 * theta.cos() + b2 * theta.sin()).dot(&d) >= alpha.cos();
            let arc = admissible_arc(&axis, &d, alpha);
            // Check a fine grid of rotations against the arc.
            for k in 0..720 {
                let theta = TAU * f64::from(k) / 720.0;
                let in_arc = match arc {
                    None => false,
                    Some(Arc::Full) => true,
                    Some(Arc::Between { start, span }) => (theta - start).rem_euclid(TAU) <= span,
                };
                // Away from the arc's ends (1e-6 rad), membership must agree with the cone test.
                let near_end = match arc {
                    Some(Arc::Between { start, span }) => {
                        let a = (theta - start).rem_euclid(TAU);
                        a.min(TAU - a) < 1e-6 || (a - span).abs() < 1e-6
                    }
                    _ => false,
                };
                if !near_end {
                    assert_eq!(in_arc, inside(theta), "theta {theta} arc {arc:?}");
                }
            }
            match arc {
                None => none += 1,
                Some(_) => some += 1,
            }
        }
        assert!(some > 50 && none > 50, "{some} {none}");
    }

    #[test]
    fn sample_filtered_returns_only_grasps_the_filter_passes_and_more_of_them() {
        use crate::sampling::filter::{slab, ContactConstraint};
        use crate::sampling::ApproachCone;
        let shape = CupShape::default();
        let mesh = hollow_cup(&shape);
        let sampler =
            AntipodalSampler::new(&mesh, GripperModel::panda(), AntipodalParams::default())
                .unwrap();
        let world_from_object = Isometry3::translation(0.5, 0.1, 0.0);
        let obstacles = [slab((-1.0, 2.0), (-1.0, 1.0), 0.0, 0.05)];
        let aabb = mesh.aabb().unwrap();
        let filter = GraspFilter::new(*sampler.gripper())
            .with_contact(ContactConstraint::cup_rim(&aabb, 0.012, 0.006))
            .with_cone(ApproachCone::from_gravity(0.4).unwrap())
            .with_obstacles(&obstacles);
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let (inside, stats) = sampler.sample_filtered(&mut rng, 1000, &world_from_object, &filter);
        assert!(!inside.is_empty(), "{stats}");
        for g in &inside {
            assert_eq!(filter.check(g, &world_from_object), None);
        }
        let (raw, _) = sampler.sample(&mut ChaCha8Rng::seed_from_u64(8), 1000);
        let (after, _) = crate::sampling::filter_grasps(&raw, &world_from_object, &filter);
        assert!(
            inside.len() > 3 * after.len(),
            "{} vs {}",
            inside.len(),
            after.len()
        );
        let again = sampler.sample_filtered(
            &mut ChaCha8Rng::seed_from_u64(8),
            1000,
            &world_from_object,
            &filter,
        );
        assert_eq!(again, (inside, stats));
    }

    #[test]
    fn bad_parameters_and_empty_meshes_are_errors() {
        let mesh = closed_box(Vector3::new(0.02, 0.02, 0.02));
        let p = AntipodalParams {
            friction_coefficient: 0.0,
            ..AntipodalParams::default()
        };
        let err = AntipodalSampler::new(&mesh, GripperModel::panda(), p).unwrap_err();
        assert!(matches!(
            err,
            SamplerError::BadParameter {
                field: "friction_coefficient",
                ..
            }
        ));
        let empty = TriMesh {
            vertices: vec![Point3::origin(); 3],
            triangles: vec![[0, 1, 2]],
        };
        let err = AntipodalSampler::new(&empty, GripperModel::panda(), AntipodalParams::default())
            .unwrap_err();
        assert_eq!(err, SamplerError::NoTriangles { triangles: 1 });
        let mut flipped = closed_box(Vector3::new(0.02, 0.02, 0.02));
        for t in &mut flipped.triangles {
            t.swap(1, 2);
        }
        let err =
            AntipodalSampler::new(&flipped, GripperModel::panda(), AntipodalParams::default())
                .unwrap_err();
        assert!(
            matches!(err, SamplerError::InsideOut { signed_volume_m3 } if (signed_volume_m3 + 6.4e-5).abs() < 1e-12)
        );
    }
}
