//! Oriented boxes and the exact overlap tests the samplers use: box-box by the separating-axis theorem
//! (15 axes) and box-triangle (the 13 axes of Akenine-Möller's test). Lengths in metres; a box's frame is
//! whatever frame its centre and axes are given in (the caller keeps both operands in one frame).

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};

use crate::geometry::Aabb;

/// An oriented box: centre, rotation (columns = the box's unit axes, in the enclosing frame) and half
/// extents along those axes. Touching boxes (separation exactly zero) do not overlap.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Obb {
    pub center: Point3<f64>,
    pub axes: Matrix3<f64>,
    pub half_extents: Vector3<f64>,
}

impl Obb {
    /// A box with its centre and axes given by `frame_from_box` (the box frame's origin is the centre).
    pub fn new(frame_from_box: &Isometry3<f64>, half_extents: Vector3<f64>) -> Obb {
        Obb {
            center: Point3::from(frame_from_box.translation.vector),
            axes: frame_from_box.rotation.to_rotation_matrix().into_inner(),
            half_extents,
        }
    }

    /// The same region as an axis-aligned box.
    pub fn from_aabb(aabb: &Aabb) -> Obb {
        Obb {
            center: aabb.center(),
            axes: Matrix3::identity(),
            half_extents: aabb.extent() * 0.5,
        }
    }

    /// The box seen from another frame: `other_from_frame * self`.
    pub fn transformed(&self, other_from_frame: &Isometry3<f64>) -> Obb {
        Obb {
            center: other_from_frame * self.center,
            axes: other_from_frame.rotation.to_rotation_matrix().into_inner() * self.axes,
            half_extents: self.half_extents,
        }
    }

    /// The box grown by `margin` on every side (a negative margin shrinks it, never below zero).
    pub fn inflated(&self, margin: f64) -> Obb {
        Obb {
            half_extents: self.half_extents.map(|h| (h + margin).max(0.0)),
            ..*self
        }
    }

    /// The axis-aligned box that holds this box.
    pub fn aabb(&self) -> Aabb {
        let r = self.axes.abs() * self.half_extents;
        Aabb {
            min: self.center - r,
            max: self.center + r,
        }
    }

    /// The eight corners.
    pub fn corners(&self) -> [Point3<f64>; 8] {
        let mut out = [self.center; 8];
        for (k, c) in out.iter_mut().enumerate() {
            let s = Vector3::new(
                if k & 1 == 0 { -1.0 } else { 1.0 },
                if k & 2 == 0 { -1.0 } else { 1.0 },
                if k & 4 == 0 { -1.0 } else { 1.0 },
            );
            *c = self.center + self.axes * s.component_mul(&self.half_extents);
        }
        out
    }

    /// Whether the point lies inside or on the boundary.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        let local = self.axes.transpose() * (p - self.center);
        (0..3).all(|i| local[i].abs() <= self.half_extents[i])
    }

    /// Whether the two boxes overlap (separating-axis test over the 15 candidate axes).
    pub fn overlaps(&self, other: &Obb) -> bool {
        // Quick reject by bounding spheres.
        let d = other.center - self.center;
        let reach = self.half_extents.norm() + other.half_extents.norm();
        if d.norm_squared() > reach * reach {
            return false;
        }
        let rot = self.axes.transpose() * other.axes;
        let t = self.axes.transpose() * d;
        let r: [[f64; 3]; 3] = rot.transpose().into();
        let t = [t.x, t.y, t.z];
        // Epsilon guards the cross-product axes when edges are parallel.
        let abs_r = r.map(|row| row.map(|v| v.abs() + 1e-12));
        let a = [
            self.half_extents.x,
            self.half_extents.y,
            self.half_extents.z,
        ];
        let b = [
            other.half_extents.x,
            other.half_extents.y,
            other.half_extents.z,
        ];
        for i in 0..3 {
            let rb = b[0] * abs_r[i][0] + b[1] * abs_r[i][1] + b[2] * abs_r[i][2];
            if t[i].abs() > a[i] + rb {
                return false;
            }
        }
        for j in 0..3 {
            let ra = a[0] * abs_r[0][j] + a[1] * abs_r[1][j] + a[2] * abs_r[2][j];
            let dist = t[0] * r[0][j] + t[1] * r[1][j] + t[2] * r[2][j];
            if dist.abs() > ra + b[j] {
                return false;
            }
        }
        for i in 0..3 {
            let (i1, i2) = ((i + 1) % 3, (i + 2) % 3);
            for j in 0..3 {
                let (j1, j2) = ((j + 1) % 3, (j + 2) % 3);
                let ra = a[i1] * abs_r[i2][j] + a[i2] * abs_r[i1][j];
                let rb = b[j1] * abs_r[i][j2] + b[j2] * abs_r[i][j1];
                let dist = t[i2] * r[i1][j] - t[i1] * r[i2][j];
                if dist.abs() > ra + rb {
                    return false;
                }
            }
        }
        true
    }

    /// Whether the box and the triangle (corners in the box's enclosing frame) overlap.
    pub fn overlaps_triangle(&self, tri: &[Point3<f64>; 3]) -> bool {
        let to_local = self.axes.transpose();
        let v = tri.map(|p| to_local * (p - self.center));
        box_triangle_local(&self.half_extents, &v)
    }
}

/// Akenine-Möller's box-triangle test for a box centred at the origin, axis-aligned, with half extents `h`;
/// the triangle's corners are given in the box frame.
pub(crate) fn box_triangle_local(h: &Vector3<f64>, v: &[Vector3<f64>; 3]) -> bool {
    let [v0, v1, v2] = v;
    // 1. The box's face normals: the triangle's bounds against the box.
    for k in 0..3 {
        let lo = v0[k].min(v1[k]).min(v2[k]);
        let hi = v0[k].max(v1[k]).max(v2[k]);
        if lo > h[k] || hi < -h[k] {
            return false;
        }
    }
    let e = [v1 - v0, v2 - v1, v0 - v2];
    // 2. The triangle's plane.
    let n = e[0].cross(&e[1]);
    let r = h.x * n.x.abs() + h.y * n.y.abs() + h.z * n.z.abs();
    if n.dot(v0).abs() > r {
        return false;
    }
    // 3. The nine edge cross box-axis directions.
    for edge in &e {
        let axes = [
            Vector3::new(0.0, -edge.z, edge.y),
            Vector3::new(edge.z, 0.0, -edge.x),
            Vector3::new(-edge.y, edge.x, 0.0),
        ];
        for a in &axes {
            let p0 = a.dot(v0);
            let p1 = a.dot(v1);
            let p2 = a.dot(v2);
            let r = h.x * a.x.abs() + h.y * a.y.abs() + h.z * a.z.abs();
            if p0.min(p1).min(p2) > r || p0.max(p1).max(p2) < -r {
                return false;
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    fn cube(center: Vector3<f64>, rot: UnitQuaternion<f64>, h: f64) -> Obb {
        Obb::new(
            &Isometry3::from_parts(Translation3::from(center), rot),
            Vector3::new(h, h, h),
        )
    }

    #[test]
    fn axis_aligned_boxes_overlap_only_when_intervals_do() {
        let a = cube(Vector3::zeros(), UnitQuaternion::identity(), 0.5);
        assert!(a.overlaps(&cube(
            Vector3::new(0.9, 0.0, 0.0),
            UnitQuaternion::identity(),
            0.5
        )));
        assert!(!a.overlaps(&cube(
            Vector3::new(1.1, 0.0, 0.0),
            UnitQuaternion::identity(),
            0.5
        )));
    }

    #[test]
    fn rotated_box_separated_only_by_its_own_face_axis() {
        // A unit cube and a cube rotated 45 degrees about z: its corner reaches 0.5 * sqrt(2) ~ 0.707.
        let a = cube(Vector3::zeros(), UnitQuaternion::identity(), 0.5);
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_4);
        assert!(a.overlaps(&cube(Vector3::new(1.15, 0.0, 0.0), rot, 0.5)));
        assert!(!a.overlaps(&cube(Vector3::new(1.25, 0.0, 0.0), rot, 0.5)));
    }

    #[test]
    fn edge_edge_separation_needs_a_cross_axis() {
        // Two long thin boxes crossing like an X in different z layers, but rotated so that only an edge
        // cross-product axis separates them.
        let rx = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_4);
        let ry = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_4);
        let a = cube(Vector3::zeros(), rx, 0.5);
        let b_near = cube(Vector3::new(0.0, 0.0, 1.3), ry, 0.5);
        let b_far = cube(Vector3::new(0.0, 0.0, 1.5), ry, 0.5);
        // Edge-to-edge distance: the two edges sit at 0.707 from each centre, so contact at 1.414.
        assert!(a.overlaps(&b_near));
        assert!(!a.overlaps(&b_far));
    }

    /// The 12 surface triangles of a box.
    fn box_triangles(b: &Obb) -> Vec<[Point3<f64>; 3]> {
        let c = b.corners();
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        quads
            .iter()
            .flat_map(|q| [[c[q[0]], c[q[1]], c[q[2]]], [c[q[0]], c[q[2]], c[q[3]]]])
            .collect()
    }

    #[test]
    fn box_box_agrees_with_surface_triangles_on_random_cases() {
        // Two solid boxes overlap iff a surface triangle of one meets the other, or one holds the other.
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut hits = 0;
        for _ in 0..2000 {
            let random_box = |rng: &mut rand_chacha::ChaCha8Rng| {
                let rot = UnitQuaternion::from_euler_angles(
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-3.0..3.0),
                );
                let c = Vector3::new(
                    rng.random_range(-0.5..0.5),
                    rng.random_range(-0.5..0.5),
                    rng.random_range(-0.5..0.5),
                );
                Obb::new(
                    &Isometry3::from_parts(Translation3::from(c), rot),
                    Vector3::new(
                        rng.random_range(0.02..0.4),
                        rng.random_range(0.02..0.4),
                        rng.random_range(0.02..0.4),
                    ),
                )
            };
            let a = random_box(&mut rng);
            let b = random_box(&mut rng);
            let reference = box_triangles(&b).iter().any(|t| a.overlaps_triangle(t))
                || b.contains(&a.center)
                || a.contains(&b.center);
            assert_eq!(a.overlaps(&b), reference, "{a:?} {b:?}");
            assert_eq!(b.overlaps(&a), reference);
            hits += usize::from(reference);
        }
        assert!(hits > 200 && hits < 1800, "{hits}");
    }

    #[test]
    fn box_triangle_cases() {
        let b = cube(Vector3::zeros(), UnitQuaternion::identity(), 0.5);
        let far = [
            Point3::new(2.0, 0.0, 0.0),
            Point3::new(3.0, 0.0, 0.0),
            Point3::new(2.0, 1.0, 0.0),
        ];
        assert!(!b.overlaps_triangle(&far));
        // A large triangle passing through the box's middle, corners all outside.
        let through = [
            Point3::new(-5.0, -5.0, 0.0),
            Point3::new(5.0, -5.0, 0.0),
            Point3::new(0.0, 5.0, 0.0),
        ];
        assert!(b.overlaps_triangle(&through));
        // A plane triangle at z = 0.6 above the box.
        let above = through.map(|p| p + Vector3::new(0.0, 0.0, 0.6));
        assert!(!b.overlaps_triangle(&above));
        // Triangle whose bounding box overlaps the box corner but whose plane misses it.
        let corner_miss = [
            Point3::new(0.8, 0.0, 0.0),
            Point3::new(0.0, 0.8, 0.0),
            Point3::new(0.0, 0.0, 0.8 * 3.0),
        ];
        let corner_miss = corner_miss.map(|p| p + Vector3::new(0.45, 0.45, -0.9));
        let hit = b.overlaps_triangle(&corner_miss);
        // Brute force: sample the triangle densely and test containment in a slightly grown box.
        let mut any_inside = false;
        for i in 0..=200 {
            for j in 0..=(200 - i) {
                let (u, v) = (i as f64 / 200.0, j as f64 / 200.0);
                let p = corner_miss[0]
                    + (corner_miss[1] - corner_miss[0]) * u
                    + (corner_miss[2] - corner_miss[0]) * v;
                any_inside |= b.contains(&p);
            }
        }
        assert_eq!(hit, any_inside);
    }

    #[test]
    fn box_triangle_agrees_with_dense_sampling_on_random_cases() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut disagreements = 0;
        let mut hits = 0;
        for _ in 0..300 {
            let rot = UnitQuaternion::from_euler_angles(
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
            );
            let b = Obb::new(
                &Isometry3::from_parts(Translation3::identity(), rot),
                Vector3::new(0.3, 0.2, 0.1),
            );
            let c = Vector3::new(
                rng.random_range(-0.6..0.6),
                rng.random_range(-0.6..0.6),
                rng.random_range(-0.6..0.6),
            );
            let tri: [Point3<f64>; 3] = std::array::from_fn(|_| {
                Point3::from(
                    c + Vector3::new(
                        rng.random_range(-0.3..0.3),
                        rng.random_range(-0.3..0.3),
                        rng.random_range(-0.3..0.3),
                    ),
                )
            });
            let exact = b.overlaps_triangle(&tri);
            let shrunk = b.inflated(-0.01);
            let grown = b.inflated(0.01);
            let n = 60;
            let (mut in_shrunk, mut in_grown) = (false, false);
            for i in 0..=n {
                for j in 0..=(n - i) {
                    let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                    let p = tri[0] + (tri[1] - tri[0]) * u + (tri[2] - tri[0]) * v;
                    in_shrunk |= shrunk.contains(&p);
                    in_grown |= grown.contains(&p);
                }
            }
            hits += usize::from(exact);
            // Exact overlap must lie between "sampled points inside the shrunk box" and "inside the grown box".
            if (in_shrunk && !exact) || (exact && !in_grown) {
                disagreements += 1;
            }
        }
        assert_eq!(disagreements, 0);
        assert!(hits > 30 && hits < 270, "{hits}");
    }
}
