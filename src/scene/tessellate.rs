//! Triangle meshes of collision shapes in their geometry frame: boxes, cylinders (32 sides) and spheres
//! (12 rings of 24) tessellated, OBJ meshes read and scaled.

use nalgebra::{Point3, Vector3};

use super::asset::GeometryShape;
use crate::geometry::TriMesh;

/// The triangle mesh of a collision shape in the geometry frame (an OBJ that cannot be read: its error).
pub(crate) fn tessellate(shape: &GeometryShape) -> Result<TriMesh, String> {
    match shape {
        GeometryShape::Box { size } => Ok(box_mesh(size)),
        GeometryShape::Cylinder { radius, length } => Ok(cylinder_mesh(*radius, *length, 32)),
        GeometryShape::Sphere { radius } => Ok(sphere_mesh(*radius, 12, 24)),
        GeometryShape::Mesh { file, scale } => {
            let m = TriMesh::load_obj(file).map_err(|e| e.to_string())?;
            Ok(TriMesh {
                vertices: m
                    .vertices
                    .iter()
                    .map(|p| Point3::from(p.coords.component_mul(scale)))
                    .collect(),
                triangles: m.triangles,
            })
        }
    }
}

fn box_mesh(size: &Vector3<f64>) -> TriMesh {
    let h = size / 2.0;
    let vertices = (0..8)
        .map(|k| {
            Point3::new(
                if k & 1 == 0 { -h.x } else { h.x },
                if k & 2 == 0 { -h.y } else { h.y },
                if k & 4 == 0 { -h.z } else { h.z },
            )
        })
        .collect();
    let triangles = vec![
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ];
    TriMesh {
        vertices,
        triangles,
    }
}

fn cylinder_mesh(radius: f64, length: f64, n: u32) -> TriMesh {
    let mut vertices = Vec::new();
    for z in [-length / 2.0, length / 2.0] {
        for k in 0..n {
            let a = std::f64::consts::TAU * f64::from(k) / f64::from(n);
            vertices.push(Point3::new(radius * a.cos(), radius * a.sin(), z));
        }
    }
    vertices.push(Point3::new(0.0, 0.0, -length / 2.0));
    vertices.push(Point3::new(0.0, 0.0, length / 2.0));
    let (bottom, top) = (2 * n, 2 * n + 1);
    let mut triangles = Vec::new();
    for k in 0..n {
        let k1 = (k + 1) % n;
        triangles.push([k, k1, n + k1]);
        triangles.push([k, n + k1, n + k]);
        triangles.push([bottom, k1, k]);
        triangles.push([top, n + k, n + k1]);
    }
    TriMesh {
        vertices,
        triangles,
    }
}

fn sphere_mesh(radius: f64, rings: u32, sides: u32) -> TriMesh {
    let mut vertices = vec![Point3::new(0.0, 0.0, -radius)];
    for i in 1..rings {
        let phi =
            std::f64::consts::PI * f64::from(i) / f64::from(rings) - std::f64::consts::FRAC_PI_2;
        for k in 0..sides {
            let a = std::f64::consts::TAU * f64::from(k) / f64::from(sides);
            vertices.push(Point3::new(
                radius * phi.cos() * a.cos(),
                radius * phi.cos() * a.sin(),
                radius * phi.sin(),
            ));
        }
    }
    vertices.push(Point3::new(0.0, 0.0, radius));
    let top = (vertices.len() - 1) as u32;
    let ring = |i: u32, k: u32| 1 + i * sides + k % sides;
    let mut triangles = Vec::new();
    for k in 0..sides {
        triangles.push([0, ring(0, k + 1), ring(0, k)]);
        triangles.push([top, ring(rings - 2, k), ring(rings - 2, k + 1)]);
    }
    for i in 0..rings - 2 {
        for k in 0..sides {
            triangles.push([ring(i, k), ring(i, k + 1), ring(i + 1, k + 1)]);
            triangles.push([ring(i, k), ring(i + 1, k + 1), ring(i + 1, k)]);
        }
    }
    TriMesh {
        vertices,
        triangles,
    }
}
