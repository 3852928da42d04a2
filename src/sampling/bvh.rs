//! A bounding-volume hierarchy over a mesh's triangles (median split on the longest centroid axis, at most
//! four triangles a leaf), answering the two queries the samplers need: every crossing of a ray
//! (Möller–Trumbore, two-sided, with the facing of each hit) and whether an oriented box meets any triangle.
//! Coordinates are those of the mesh it was built from.

use nalgebra::{Point3, Unit, Vector3};

use super::collide::{box_triangle_local, Obb};
use crate::geometry::TriMesh;

const LEAF_SIZE: usize = 4;

/// One triangle, stored with what the ray test needs.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Tri {
    pub v0: Point3<f64>,
    pub e1: Vector3<f64>,
    pub e2: Vector3<f64>,
    /// Unit outward normal (right-hand rule over the corners).
    pub normal: Unit<Vector3<f64>>,
    pub area: f64,
    /// The triangle's index in the source mesh.
    pub source: u32,
}

impl Tri {
    pub fn corners(&self) -> [Point3<f64>; 3] {
        [self.v0, self.v0 + self.e1, self.v0 + self.e2]
    }
}

#[derive(Debug, Clone, Copy)]
struct Node {
    min: [f64; 3],
    max: [f64; 3],
    /// Leaf: first triangle; inner node: index of the left child (the right child follows it).
    first: u32,
    /// Triangles in a leaf; 0 for an inner node.
    count: u32,
}

/// One crossing of a ray with the mesh surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayHit {
    /// Distance along the (unit) ray direction, metres.
    pub t: f64,
    /// The hit triangle's index in the source mesh.
    pub triangle: u32,
    /// Unit outward normal of the hit triangle.
    pub normal: Unit<Vector3<f64>>,
    /// True when the ray leaves the solid here (the outward normal points along the ray).
    pub exits: bool,
}

/// The hierarchy. Degenerate (zero-area) triangles are dropped at build time.
#[derive(Debug, Clone)]
pub struct TriangleBvh {
    tris: Vec<Tri>,
    nodes: Vec<Node>,
}

impl TriangleBvh {
    /// Builds the hierarchy; triangles with out-of-range vertex indices or zero area are skipped.
    pub fn new(mesh: &TriMesh) -> TriangleBvh {
        let mut tris: Vec<Tri> = (0..mesh.triangles.len())
            .filter_map(|i| {
                let [a, b, c] = mesh.triangle(i)?;
                let e1 = b - a;
                let e2 = c - a;
                let cross = e1.cross(&e2);
                let norm = cross.norm();
                if norm.is_nan() || norm <= 1e-18 {
                    return None;
                }
                Some(Tri {
                    v0: a,
                    e1,
                    e2,
                    normal: Unit::new_unchecked(cross / norm),
                    area: 0.5 * norm,
                    source: u32::try_from(i).ok()?,
                })
            })
            .collect();
        let mut nodes = Vec::with_capacity(2 * tris.len() / LEAF_SIZE + 1);
        if !tris.is_empty() {
            nodes.push(Node {
                min: [0.0; 3],
                max: [0.0; 3],
                first: 0,
                count: 0,
            });
            let len = tris.len();
            build(&mut tris, &mut nodes, 0, 0, len);
        }
        TriangleBvh { tris, nodes }
    }

    /// The kept triangles, in hierarchy order.
    pub(crate) fn triangles(&self) -> &[Tri] {
        &self.tris
    }

    /// Whether no triangle was kept.
    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// Every crossing of the ray `origin + t * dir` (dir of unit length) with `t_min < t <= t_max`, written
    /// to `out` (its old contents are dropped) sorted by `t`; crossings within 1e-9 m of each other with the same facing (a ray through a
    /// shared edge) are reported once.
    pub fn ray_hits(
        &self,
        origin: &Point3<f64>,
        dir: &Unit<Vector3<f64>>,
        t_min: f64,
        t_max: f64,
        out: &mut Vec<RayHit>,
    ) {
        out.clear();
        let inv = [1.0 / dir.x, 1.0 / dir.y, 1.0 / dir.z];
        let o = [origin.x, origin.y, origin.z];
        let mut stack = NodeStack::root(!self.nodes.is_empty());
        while let Some(index) = stack.pop() {
            let Some(node) = self.nodes.get(index as usize) else {
                continue;
            };
            if !ray_box(&o, &inv, &node.min, &node.max, t_min, t_max) {
                continue;
            }
            if node.count > 0 {
                let first = node.first as usize;
                let Some(leaf) = self.tris.get(first..first + node.count as usize) else {
                    continue;
                };
                for tri in leaf {
                    if let Some(t) = moller_trumbore(origin, dir, tri) {
                        if t > t_min && t <= t_max {
                            out.push(RayHit {
                                t,
                                triangle: tri.source,
                                normal: tri.normal,
                                exits: tri.normal.dot(dir) > 0.0,
                            });
                        }
                    }
                }
            } else {
                stack.push_children(node.first);
            }
        }
        out.sort_by(|a, b| a.t.total_cmp(&b.t).then(a.triangle.cmp(&b.triangle)));
        out.dedup_by(|later, kept| (later.t - kept.t).abs() < 1e-9 && later.exits == kept.exits);
    }

    /// Whether the point lies inside a closed mesh (odd number of crossings along a fixed skew ray).
    pub fn contains_point(&self, p: &Point3<f64>) -> bool {
        let dir = Unit::new_normalize(Vector3::new(0.5773, 0.5774, 0.5775));
        let mut hits = Vec::new();
        self.ray_hits(p, &dir, 0.0, f64::INFINITY, &mut hits);
        hits.len() % 2 == 1
    }

    /// Whether the oriented box (in the mesh's frame) meets any triangle.
    pub fn overlaps_obb(&self, obb: &Obb) -> bool {
        if self.nodes.is_empty() {
            return false;
        }
        let bb = obb.aabb();
        let (bmin, bmax) = (
            [bb.min.x, bb.min.y, bb.min.z],
            [bb.max.x, bb.max.y, bb.max.z],
        );
        let to_local = obb.axes.transpose();
        let abs_local = to_local.abs();
        let mut stack = NodeStack::root(true);
        while let Some(index) = stack.pop() {
            let Some(node) = self.nodes.get(index as usize) else {
                continue;
            };
            if (0..3).any(|k| node.min[k] > bmax[k] || node.max[k] < bmin[k]) {
                continue;
            }
            // The box's own face axes separate many nodes its loose world bounds do not.
            let half = Vector3::new(
                0.5 * (node.max[0] - node.min[0]),
                0.5 * (node.max[1] - node.min[1]),
                0.5 * (node.max[2] - node.min[2]),
            );
            let center = Vector3::new(
                0.5 * (node.max[0] + node.min[0]),
                0.5 * (node.max[1] + node.min[1]),
                0.5 * (node.max[2] + node.min[2]),
            );
            let d = to_local * (center - obb.center.coords);
            let reach = abs_local * half + obb.half_extents;
            if (0..3).any(|k| d[k].abs() > reach[k]) {
                continue;
            }
            if node.count > 0 {
                let first = node.first as usize;
                let Some(leaf) = self.tris.get(first..first + node.count as usize) else {
                    continue;
                };
                for tri in leaf {
                    let v0 = to_local * (tri.v0 - obb.center);
                    let v = [v0, v0 + to_local * tri.e1, v0 + to_local * tri.e2];
                    if box_triangle_local(&obb.half_extents, &v) {
                        return true;
                    }
                }
            } else {
                stack.push_children(node.first);
            }
        }
        false
    }
}

/// A fixed-size traversal stack (a median-split tree over 2^32 triangles is at most 32 deep, and each level
/// leaves at most one node waiting).
struct NodeStack {
    items: [u32; 64],
    len: usize,
}

impl NodeStack {
    fn root(non_empty: bool) -> NodeStack {
        NodeStack {
            items: [0; 64],
            len: usize::from(non_empty),
        }
    }

    fn pop(&mut self) -> Option<u32> {
        self.len = self.len.checked_sub(1)?;
        self.items.get(self.len).copied()
    }

    /// Pushes the two children `first` and `first + 1` (dropped if the stack were full, which the depth
    /// bound rules out).
    fn push_children(&mut self, first: u32) {
        if let Some(slots) = self.items.get_mut(self.len..self.len + 2) {
            slots.copy_from_slice(&[first, first + 1]);
            self.len += 2;
        }
    }
}

/// Recursively builds node `index` over `tris[lo..hi]`.
fn build(tris: &mut [Tri], nodes: &mut Vec<Node>, index: usize, lo: usize, hi: usize) {
    let Some(span) = tris.get_mut(lo..hi) else {
        return;
    };
    let mut min = [f64::INFINITY; 3];
    let mut max = [f64::NEG_INFINITY; 3];
    let mut cmin = [f64::INFINITY; 3];
    let mut cmax = [f64::NEG_INFINITY; 3];
    for t in span.iter() {
        let corners = t.corners();
        for p in &corners {
            for k in 0..3 {
                min[k] = min[k].min(p[k]);
                max[k] = max[k].max(p[k]);
            }
        }
        let c = centroid(t);
        for k in 0..3 {
            cmin[k] = cmin[k].min(c[k]);
            cmax[k] = cmax[k].max(c[k]);
        }
    }
    let count = hi - lo;
    let axis = (0..3)
        .max_by(|&a, &b| (cmax[a] - cmin[a]).total_cmp(&(cmax[b] - cmin[b])))
        .unwrap_or(0);
    let flat = cmax[axis] - cmin[axis] <= 0.0;
    if count <= LEAF_SIZE || flat && count <= 4 * LEAF_SIZE {
        if let Some(node) = nodes.get_mut(index) {
            *node = Node {
                min,
                max,
                first: lo as u32,
                count: count as u32,
            };
        }
        return;
    }
    let mid = count / 2;
    span.select_nth_unstable_by(mid, |a, b| centroid(a)[axis].total_cmp(&centroid(b)[axis]));
    let left = nodes.len();
    let blank = Node {
        min: [0.0; 3],
        max: [0.0; 3],
        first: 0,
        count: 0,
    };
    nodes.push(blank);
    nodes.push(blank);
    if let Some(node) = nodes.get_mut(index) {
        *node = Node {
            min,
            max,
            first: left as u32,
            count: 0,
        };
    }
    build(tris, nodes, left, lo, lo + mid);
    build(tris, nodes, left + 1, lo + mid, hi);
}

fn centroid(t: &Tri) -> Point3<f64> {
    t.v0 + (t.e1 + t.e2) / 3.0
}

/// Slab test: whether the ray meets the box within `(t_min, t_max]`.
fn ray_box(
    o: &[f64; 3],
    inv: &[f64; 3],
    min: &[f64; 3],
    max: &[f64; 3],
    t_min: f64,
    t_max: f64,
) -> bool {
    let mut lo = t_min;
    let mut hi = t_max;
    for k in 0..3 {
        let t1 = (min[k] - o[k]) * inv[k];
        let t2 = (max[k] - o[k]) * inv[k];
        // NaN (origin on a slab plane of a zero direction) is ignored by min/max.
        lo = lo.max(t1.min(t2));
        hi = hi.min(t1.max(t2));
    }
    // A little slack so hits exactly on a box face are not lost.
    lo <= hi + 1e-12
}

/// Two-sided Möller–Trumbore: the distance along `dir` to the triangle, if the line meets it.
fn moller_trumbore(origin: &Point3<f64>, dir: &Unit<Vector3<f64>>, tri: &Tri) -> Option<f64> {
    const EDGE_SLACK: f64 = 1e-12;
    let p = dir.cross(&tri.e2);
    let det = tri.e1.dot(&p);
    if det.abs() < 1e-300 {
        return None;
    }
    let inv = 1.0 / det;
    let s = origin - tri.v0;
    let u = s.dot(&p) * inv;
    if !(-EDGE_SLACK..=1.0 + EDGE_SLACK).contains(&u) {
        return None;
    }
    let q = s.cross(&tri.e1);
    let v = dir.dot(&q) * inv;
    if v < -EDGE_SLACK || u + v > 1.0 + EDGE_SLACK {
        return None;
    }
    Some(tri.e2.dot(&q) * inv)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::shapes::{closed_box, hollow_cup, CupShape};
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    fn brute_hits(mesh: &TriMesh, o: &Point3<f64>, d: &Unit<Vector3<f64>>) -> Vec<f64> {
        let mut v: Vec<f64> = (0..mesh.triangles.len())
            .filter_map(|i| {
                let [a, b, c] = mesh.triangle(i)?;
                let tri = Tri {
                    v0: a,
                    e1: b - a,
                    e2: c - a,
                    normal: Vector3::z_axis(),
                    area: 0.0,
                    source: 0,
                };
                moller_trumbore(o, d, &tri).filter(|t| *t > 0.0)
            })
            .collect();
        v.sort_by(f64::total_cmp);
        v.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
        v
    }

    #[test]
    fn ray_through_box_enters_then_exits() {
        let mesh = closed_box(Vector3::new(0.1, 0.2, 0.3));
        let bvh = TriangleBvh::new(&mesh);
        let mut hits = Vec::new();
        let o = Point3::new(-1.0, 0.01, 0.02);
        bvh.ray_hits(&o, &Vector3::x_axis(), 0.0, f64::INFINITY, &mut hits);
        assert_eq!(hits.len(), 2, "{hits:?}");
        assert!((hits[0].t - 0.9).abs() < 1e-12 && !hits[0].exits);
        assert!((hits[1].t - 1.1).abs() < 1e-12 && hits[1].exits);
        // Limited range.
        hits.clear();
        bvh.ray_hits(&o, &Vector3::x_axis(), 0.0, 1.0, &mut hits);
        assert_eq!(hits.len(), 1);
    }

    #[test]
    fn ray_through_a_shared_diagonal_is_reported_once() {
        let mesh = closed_box(Vector3::new(0.5, 0.5, 0.5));
        let bvh = TriangleBvh::new(&mesh);
        let mut hits = Vec::new();
        // Through the centre of every face: the diagonals of the two z faces cross there.
        bvh.ray_hits(
            &Point3::new(0.0, 0.0, -2.0),
            &Vector3::z_axis(),
            0.0,
            10.0,
            &mut hits,
        );
        assert_eq!(hits.len(), 2, "{hits:?}");
    }

    #[test]
    fn bvh_hits_match_brute_force_on_the_cup() {
        use rand::{Rng, SeedableRng};
        let mesh = hollow_cup(&CupShape::default());
        let bvh = TriangleBvh::new(&mesh);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut hits = Vec::new();
        let mut total = 0;
        for _ in 0..500 {
            let o = Point3::new(
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.05..0.15),
            );
            // Aim at a random point of the cup's box so most rays cross it.
            let target = Point3::new(
                rng.random_range(-0.036..0.036),
                rng.random_range(-0.036..0.036),
                rng.random_range(0.0..0.1),
            );
            let d = Unit::new_normalize(target - o);
            bvh.ray_hits(&o, &d, 0.0, f64::INFINITY, &mut hits);
            let got: Vec<f64> = hits.iter().map(|h| h.t).collect();
            let want = brute_hits(&mesh, &o, &d);
            assert_eq!(got.len(), want.len(), "{got:?} vs {want:?}");
            for (g, w) in got.iter().zip(&want) {
                assert!((g - w).abs() < 1e-12);
            }
            // A closed surface: crossings alternate between entering and leaving the solid.
            for pair in hits.windows(2) {
                assert_ne!(pair[0].exits, pair[1].exits, "{hits:?}");
            }
            total += got.len();
        }
        assert!(total > 1000, "{total}");
    }

    #[test]
    fn obb_query_matches_brute_force() {
        use rand::{Rng, SeedableRng};
        let mesh = hollow_cup(&CupShape::default());
        let bvh = TriangleBvh::new(&mesh);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut hits = 0;
        for _ in 0..400 {
            let pose = Isometry3::from_parts(
                Translation3::new(
                    rng.random_range(-0.06..0.06),
                    rng.random_range(-0.06..0.06),
                    rng.random_range(-0.03..0.13),
                ),
                UnitQuaternion::from_euler_angles(
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-3.0..3.0),
                ),
            );
            let obb = Obb::new(&pose, Vector3::new(0.004, 0.01, 0.02));
            let brute = (0..mesh.triangles.len())
                .any(|i| obb.overlaps_triangle(&mesh.triangle(i).unwrap()));
            assert_eq!(bvh.overlaps_obb(&obb), brute);
            hits += usize::from(brute);
        }
        assert!(hits > 20 && hits < 380, "{hits}");
    }
}
