//! Procedural closed meshes for tests and benchmarks: a box and a handleless hollow cup (outer wall, inner
//! wall, rim annulus, bottom and cavity floor), both watertight with outward normals (counter-clockwise
//! triangles seen from outside). Metres, in the shape's own frame.

use std::f64::consts::TAU;

use nalgebra::{Point3, Vector3};

use crate::geometry::TriMesh;

/// A closed box centred at the origin, 12 triangles.
pub fn closed_box(half_extents: Vector3<f64>) -> TriMesh {
    let vertices = (0..8)
        .map(|k| {
            Point3::new(
                if k & 1 == 0 {
                    -half_extents.x
                } else {
                    half_extents.x
                },
                if k & 2 == 0 {
                    -half_extents.y
                } else {
                    half_extents.y
                },
                if k & 4 == 0 {
                    -half_extents.z
                } else {
                    half_extents.z
                },
            )
        })
        .collect();
    let quads: [[u32; 4]; 6] = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let triangles = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    TriMesh {
        vertices,
        triangles,
    }
}

/// Dimensions of [`hollow_cup`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CupShape {
    /// Outer radius of the wall, metres.
    pub outer_radius_m: f64,
    /// Total height (the rim's top), metres.
    pub height_m: f64,
    /// Wall thickness, metres (inner radius = outer radius - wall).
    pub wall_m: f64,
    /// Bottom thickness, metres (the cavity floor's height).
    pub bottom_m: f64,
    /// Polygon segments around the axis.
    pub segments: u32,
}

impl Default for CupShape {
    /// A 72 mm x 100 mm cup with a 4 mm wall and a 6 mm bottom, 64 segments.
    fn default() -> Self {
        CupShape {
            outer_radius_m: 0.036,
            height_m: 0.10,
            wall_m: 0.004,
            bottom_m: 0.006,
            segments: 64,
        }
    }
}

impl CupShape {
    /// The inner (cavity) radius.
    pub fn inner_radius_m(&self) -> f64 {
        self.outer_radius_m - self.wall_m
    }
}

/// A hollow cylindrical cup standing on z = 0 with its axis along z, open at the top (z = height).
/// Fewer than 3 segments are raised to 3.
pub fn hollow_cup(shape: &CupShape) -> TriMesh {
    let n = shape.segments.max(3);
    let ro = shape.outer_radius_m;
    let ri = shape.inner_radius_m();
    let (h, b) = (shape.height_m, shape.bottom_m);
    let ring = |r: f64, z: f64| {
        (0..n).map(move |i| {
            let a = TAU * f64::from(i) / f64::from(n);
            Point3::new(r * a.cos(), r * a.sin(), z)
        })
    };
    let mut vertices: Vec<Point3<f64>> = Vec::with_capacity(4 * n as usize + 2);
    vertices.extend(ring(ro, 0.0)); // outer bottom: 0..n
    vertices.extend(ring(ro, h)); // outer top: n..2n
    vertices.extend(ring(ri, h)); // inner top: 2n..3n
    vertices.extend(ring(ri, b)); // inner bottom: 3n..4n
    vertices.push(Point3::new(0.0, 0.0, 0.0)); // 4n: bottom centre
    vertices.push(Point3::new(0.0, 0.0, b)); // 4n + 1: cavity floor centre
    let (o0, o1, i1, i0, c0, c1) = (0, n, 2 * n, 3 * n, 4 * n, 4 * n + 1);
    let mut triangles = Vec::with_capacity(8 * n as usize);
    for i in 0..n {
        let j = (i + 1) % n;
        // Outer wall, normal away from the axis.
        triangles.push([o0 + i, o0 + j, o1 + j]);
        triangles.push([o0 + i, o1 + j, o1 + i]);
        // Inner wall, normal towards the axis (out of the material, into the cavity).
        triangles.push([i0 + i, i1 + j, i0 + j]);
        triangles.push([i0 + i, i1 + i, i1 + j]);
        // Rim annulus, normal +z.
        triangles.push([o1 + i, o1 + j, i1 + j]);
        triangles.push([o1 + i, i1 + j, i1 + i]);
        // Outer bottom, normal -z.
        triangles.push([c0, o0 + j, o0 + i]);
        // Cavity floor, normal +z.
        triangles.push([c1, i0 + i, i0 + j]);
    }
    TriMesh {
        vertices,
        triangles,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    /// Signed volume by the divergence theorem: positive for outward normals on a closed surface.
    fn volume(m: &TriMesh) -> f64 {
        (0..m.triangles.len())
            .map(|i| {
                let [a, b, c] = m.triangle(i).unwrap();
                a.coords.dot(&b.coords.cross(&c.coords)) / 6.0
            })
            .sum()
    }

    /// Every directed edge appears once and its reverse once: closed and consistently oriented.
    fn is_closed_and_oriented(m: &TriMesh) -> bool {
        let mut edges: BTreeMap<(u32, u32), i32> = BTreeMap::new();
        for t in &m.triangles {
            for k in 0..3 {
                *edges.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
            }
        }
        edges
            .iter()
            .all(|(&(a, b), &c)| c == 1 && edges.get(&(b, a)) == Some(&1))
    }

    #[test]
    fn box_is_closed_with_outward_normals() {
        let m = closed_box(Vector3::new(0.1, 0.2, 0.3));
        assert!(is_closed_and_oriented(&m));
        assert!((volume(&m) - 0.2 * 0.4 * 0.6).abs() < 1e-12);
    }

    #[test]
    fn cup_is_closed_with_outward_normals_and_the_right_volume() {
        let s = CupShape::default();
        let m = hollow_cup(&s);
        assert!(is_closed_and_oriented(&m));
        // Volume of the polygonal solid: regular n-gon area = n/2 r^2 sin(2 pi / n).
        let n = f64::from(s.segments);
        let area = |r: f64| 0.5 * n * r * r * (TAU / n).sin();
        let want = area(s.outer_radius_m) * s.height_m
            - area(s.inner_radius_m()) * (s.height_m - s.bottom_m);
        assert!(
            (volume(&m) - want).abs() < 1e-12,
            "{} vs {want}",
            volume(&m)
        );
        let bb = m.aabb().unwrap();
        assert!((bb.max.z - 0.10).abs() < 1e-12 && bb.min.z.abs() < 1e-12);
    }
}
