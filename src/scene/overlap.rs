//! Overlaps between entities at a layout: their convex collision pieces in the world frame tested on a
//! fixed set of separating axes.

use nalgebra::{Point3, Vector3};

use super::index::{Entity, SceneIndex, OVERLAP_TOLERANCE_M};
use super::layout::Layout;
use crate::geometry::Aabb;

/// A convex collision piece in the world frame, for overlap tests.
struct Piece {
    name: String,
    vertices: Vec<Point3<f64>>,
    aabb: Aabb,
    centroid: Point3<f64>,
}

impl Piece {
    fn new(name: String, vertices: Vec<Point3<f64>>) -> Option<Piece> {
        let aabb = Aabb::from_points(&vertices)?;
        let sum: Vector3<f64> = vertices.iter().map(|p| p.coords).sum();
        let centroid = Point3::from(sum / vertices.len() as f64);
        Some(Piece {
            name,
            vertices,
            aabb,
            centroid,
        })
    }

    fn extent_along(&self, axis: &Vector3<f64>) -> (f64, f64) {
        self.vertices
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                let d = p.coords.dot(axis);
                (lo.min(d), hi.max(d))
            })
    }

    /// Whether the pieces' hulls overlap by more than `tolerance` along every candidate axis.
    fn overlaps(&self, other: &Piece, tolerance: f64) -> bool {
        if !self.aabb.overlaps(&other.aabb, tolerance) {
            return false;
        }
        let between = other.centroid - self.centroid;
        let mut axes: Vec<Vector3<f64>> = Vec::with_capacity(18);
        axes.extend(between.try_normalize(1e-12));
        axes.extend(Vector3::new(between.x, between.y, 0.0).try_normalize(1e-12));
        for k in 0..16 {
            let a = std::f64::consts::PI * f64::from(k) / 16.0;
            axes.push(Vector3::new(a.cos(), a.sin(), 0.0));
        }
        axes.iter().all(|axis| {
            let (a0, a1) = self.extent_along(axis);
            let (b0, b1) = other.extent_along(axis);
            a0 + tolerance < b1 && b0 + tolerance < a1
        })
    }
}

impl SceneIndex {
    /// Pairs of present entities whose collision pieces overlap by more than [`OVERLAP_TOLERANCE_M`]:
    /// `(entity_a, entity_b, "piece_a vs piece_b")`, `a` before `b` in file order. Two pieces overlap when
    /// their world bounding boxes do and no separating axis is found among the world axes, the direction
    /// between their centroids and 16 horizontal directions (conservative: a reported overlap may be a
    /// near miss of curved pieces; a real overlap is never missed).
    pub fn overlaps(&self, layout: &Layout) -> Vec<(String, String, String)> {
        let pieces: Vec<(&Entity, Vec<Piece>)> = self
            .entities
            .iter()
            .filter(|e| layout.is_present(&e.id))
            .map(|e| {
                let list = self
                    .entity_collision_meshes(layout, &e.id)
                    .unwrap_or_default()
                    .into_iter()
                    .filter_map(|(name, m)| Piece::new(name, m.vertices))
                    .collect();
                (e, list)
            })
            .collect();
        let mut out = Vec::new();
        for (i, (ea, pa)) in pieces.iter().enumerate() {
            for (eb, pb) in pieces.iter().skip(i + 1) {
                let hit = pa.iter().find_map(|a| {
                    pb.iter()
                        .find(|b| a.overlaps(b, OVERLAP_TOLERANCE_M))
                        .map(|b| format!("{} vs {}", a.name, b.name))
                });
                if let Some(what) = hit {
                    out.push((ea.id.clone(), eb.id.clone(), what));
                }
            }
        }
        out
    }
}
