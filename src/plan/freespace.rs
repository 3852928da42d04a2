//! Free-space motion for the Panda's arm: a direct edge when it is free, otherwise bidirectional
//! RRT-Connect, then random shortcutting, all against a batched collision oracle (the real one is the
//! bridge's Pinocchio/coal or Drake checker; see `crate::backend`).
//!
//! Dense checking: an edge from `a` to `b` is checked at `n = ceil(sum_i r_i |b_i - a_i| / max_step_m)`
//! evenly spaced points, where `r_i` bounds the distance of any point of the robot (with a carried
//! object) from joint `i`'s axis ([`SWEEP_RADII_M`]). So between two checked configurations no point of
//! the robot moves more than `max_step_m` (default 5 mm): an obstacle or a link thicker than that cannot
//! be passed through unseen.
//!
//! Constrained planning ([`plan_constrained`]): the same RRT-Connect, shortcutting included, over a
//! configuration manifold such as "the carried object stays upright" (CBiRRT, Berenson et al. 2009):
//! every extension step is projected onto the constraint by the oracle ([`ConstrainedOracle::project`])
//! and every edge (tree edges, the direct edge and shortcuts) must keep the constraint at each of its
//! densely interpolated configurations ([`ConstrainedOracle::constraint_edge_ok`]) before it is checked
//! for collisions.
//!
//! Lazy edges ([`FreeSpaceParams::lazy_edges`], the default): a tree edge joins its tree once its end
//! configuration is free (and its constraint holds); its collisions are checked only when it lies on a
//! path joining the two trees, from each root outwards, and a blocked one cuts its subtree off before the
//! search goes on. Every edge of a returned path is checked as above; most tree edges never lie on one,
//! and a free edge costs several clearance queries where a blocked end costs one.
//!
//! Seeded planning ([`plan_seeded`]): the goal tree starts as a given branch leading away from the goal
//! (its edges checked as any other), so a goal at the end of a narrow passage (a pre-grasp under an
//! overhang) is connected to from where the passage opens.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Arm joint positions, radians.
pub type ArmQ = [f64; 7];

/// Upper bounds (metres) on the distance of any robot point, a carried object up to 0.15 m included,
/// from each joint's axis; they turn a joint step into a bound on Cartesian displacement.
pub const SWEEP_RADII_M: [f64; 7] = [1.2, 1.2, 1.0, 0.85, 0.55, 0.45, 0.3];

/// Answers which configurations are collision-free; batched, because every call may cross into Python.
pub trait CollisionOracle {
    /// The oracle's fault type (a bridge error, for the real one).
    type Error;
    /// `true` where the configuration is collision-free.
    fn free(&mut self, qs: &[ArmQ]) -> Result<Vec<bool>, Self::Error>;

    /// Whether the edge `a -> b` (excluding `a`) is free with no robot point moving more than
    /// `max_step_m` between evaluated configurations; returns `(free, evaluations)`. The default checks
    /// the dense interpolation.
    fn edge_free(
        &mut self,
        a: &ArmQ,
        b: &ArmQ,
        max_step_m: f64,
    ) -> Result<(bool, usize), Self::Error> {
        let points = interpolate(a, b, max_step_m);
        let free = self.free(&points)?;
        Ok((free.iter().all(|f| *f), points.len()))
    }
}

/// A collision oracle that also knows a constraint on configurations (for [`plan_constrained`]).
pub trait ConstrainedOracle: CollisionOracle {
    /// `q` moved onto the constraint: `q` itself when the constraint already holds there, `None` when
    /// no configuration near `q` satisfies it (the projection did not converge).
    fn project(&mut self, q: &ArmQ) -> Result<Option<ArmQ>, Self::Error>;
    /// Whether the constraint holds at every checked configuration of the edge `a -> b` (the caller
    /// guarantees it at `a`).
    fn constraint_edge_ok(&mut self, a: &ArmQ, b: &ArmQ) -> Result<bool, Self::Error>;
}

/// What the search needs of a space: edges and the projection of steps (the identity when
/// unconstrained).
trait Space {
    type Error;
    fn free(&mut self, qs: &[ArmQ]) -> Result<Vec<bool>, Self::Error>;
    /// Whether the edge keeps the constraint (cheap: kinematics only); true when unconstrained.
    fn constraint_ok(&mut self, a: &ArmQ, b: &ArmQ) -> Result<bool, Self::Error>;
    /// Whether the edge is collision-free ([`CollisionOracle::edge_free`]).
    fn collision_free(
        &mut self,
        a: &ArmQ,
        b: &ArmQ,
        max_step_m: f64,
    ) -> Result<(bool, usize), Self::Error>;
    fn project(&mut self, q: &ArmQ) -> Result<Option<ArmQ>, Self::Error>;
}

struct Unconstrained<'o, O>(&'o mut O);

impl<O: CollisionOracle> Space for Unconstrained<'_, O> {
    type Error = O::Error;
    fn free(&mut self, qs: &[ArmQ]) -> Result<Vec<bool>, O::Error> {
        self.0.free(qs)
    }
    fn constraint_ok(&mut self, _a: &ArmQ, _b: &ArmQ) -> Result<bool, O::Error> {
        Ok(true)
    }
    fn collision_free(
        &mut self,
        a: &ArmQ,
        b: &ArmQ,
        max_step_m: f64,
    ) -> Result<(bool, usize), O::Error> {
        self.0.edge_free(a, b, max_step_m)
    }
    fn project(&mut self, q: &ArmQ) -> Result<Option<ArmQ>, O::Error> {
        Ok(Some(*q))
    }
}

struct Constrained<'o, O>(&'o mut O);

impl<O: ConstrainedOracle> Space for Constrained<'_, O> {
    type Error = O::Error;
    fn free(&mut self, qs: &[ArmQ]) -> Result<Vec<bool>, O::Error> {
        self.0.free(qs)
    }
    /// Forward kinematics: cheap next to collisions, so checked first.
    fn constraint_ok(&mut self, a: &ArmQ, b: &ArmQ) -> Result<bool, O::Error> {
        self.0.constraint_edge_ok(a, b)
    }
    fn collision_free(
        &mut self,
        a: &ArmQ,
        b: &ArmQ,
        max_step_m: f64,
    ) -> Result<(bool, usize), O::Error> {
        self.0.edge_free(a, b, max_step_m)
    }
    fn project(&mut self, q: &ArmQ) -> Result<Option<ArmQ>, O::Error> {
        self.0.project(q)
    }
}

/// Box bounds on the arm joints, radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointBox {
    pub lower: ArmQ,
    pub upper: ArmQ,
}

impl JointBox {
    /// Whether `q` lies within the bounds.
    pub fn contains(&self, q: &ArmQ) -> bool {
        (0..7).all(|i| q[i] >= self.lower[i] && q[i] <= self.upper[i])
    }
}

/// Tuning of the free-space planner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FreeSpaceParams {
    /// The largest Cartesian displacement of any robot point between two checked configurations.
    pub max_step_m: f64,
    /// The RRT extension step (joint-space Euclidean norm, radians).
    pub extend_rad: f64,
    /// RRT-Connect iterations before giving up.
    pub max_iterations: usize,
    /// Configurations the oracle may be asked about before giving up (a per-call budget).
    pub max_checks: usize,
    /// Shortcut attempts after a path is found.
    pub shortcut_attempts: usize,
    /// Lazy edge evaluation: a tree edge's collisions are checked only once it lies on a path joining
    /// the two trees (its end configuration and its constraint are checked when it is added). A
    /// blocked edge cuts its subtree off and the search goes on. Found paths are checked exactly as
    /// eagerly built ones; most tree edges never lie on one.
    pub lazy_edges: bool,
}

impl Default for FreeSpaceParams {
    fn default() -> Self {
        FreeSpaceParams {
            max_step_m: 0.005,
            // 0.35 before the path checks crossed free space by clearance balls: with cheap long edges,
            // 0.7 needs fewer RRT nodes (Cup-to-Cabinet, 50 candidates of seed 0: 15% fewer clearance
            // queries, median plan 1.26 -> 0.90-1.05 s, the same 47 plans; 0.85 lost two plans to
            // timing collisions, 0.5 and 1.0 had higher medians).
            extend_rad: 0.7,
            // 2000 before the path checks got ~4x cheaper; a pre-grasp near a joint limit (Cup-to-Cabinet
            // candidate 18 of seed 0) needed more for some random streams.
            max_iterations: 4000,
            max_checks: 60_000,
            shortcut_attempts: 60,
            // Cup-to-Cabinet, 20 candidates of seed 0, eager: a free 0.7 rad tree edge cost 11
            // clearance queries, a blocked one 2, and tree edges were 64% of all queries.
            lazy_edges: true,
        }
    }
}

/// Why a free-space plan failed; the oracle's own faults are kept apart.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FreeSpaceError<E> {
    #[error("the start configuration is in collision")]
    StartInCollision,
    #[error("the goal configuration is in collision")]
    GoalInCollision,
    #[error("the {which} configuration is outside the joint limits")]
    OutOfLimits { which: &'static str },
    #[error("no collision-free path found after {iterations} iterations and {checks} checks")]
    NoPath { iterations: usize, checks: usize },
    #[error("collision oracle fault: {0}")]
    Oracle(E),
}

impl<E> FreeSpaceError<E> {
    /// A short reason for failure counts.
    pub fn reason(&self) -> &'static str {
        match self {
            FreeSpaceError::StartInCollision => "start_in_collision",
            FreeSpaceError::GoalInCollision => "goal_in_collision",
            FreeSpaceError::OutOfLimits { .. } => "out_of_limits",
            FreeSpaceError::NoPath { .. } => "no_path",
            FreeSpaceError::Oracle(_) => "oracle_fault",
        }
    }
}

/// A found path: waypoints from start to goal whose every edge was densely checked.
#[derive(Debug, Clone, PartialEq)]
pub struct FreePath {
    pub waypoints: Vec<ArmQ>,
    /// Configurations the oracle was asked about.
    pub checks: usize,
    /// RRT iterations used (0 for a direct edge).
    pub iterations: usize,
}

/// How many checked points an edge needs so that no robot point moves more than `max_step_m` between two.
pub fn edge_samples(a: &ArmQ, b: &ArmQ, max_step_m: f64) -> usize {
    let sweep: f64 = (0..7).map(|i| SWEEP_RADII_M[i] * (b[i] - a[i]).abs()).sum();
    ((sweep / max_step_m.max(1e-6)).ceil() as usize).max(1)
}

/// The checked points of an edge, excluding `a` and including `b`.
pub fn interpolate(a: &ArmQ, b: &ArmQ, max_step_m: f64) -> Vec<ArmQ> {
    let n = edge_samples(a, b, max_step_m);
    (1..=n)
        .map(|k| {
            let s = k as f64 / n as f64;
            std::array::from_fn(|i| a[i] + s * (b[i] - a[i]))
        })
        .collect()
}

fn distance(a: &ArmQ, b: &ArmQ) -> f64 {
    (0..7).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

struct Search<O: Space> {
    oracle: O,
    params: FreeSpaceParams,
    checks: usize,
}

impl<O: Space> Search<O> {
    /// The constraint first (cheap), then collisions.
    fn edge_free(&mut self, a: &ArmQ, b: &ArmQ) -> Result<bool, FreeSpaceError<O::Error>> {
        Ok(self.constraint_ok(a, b)? && self.collision_free(a, b)?)
    }

    fn constraint_ok(&mut self, a: &ArmQ, b: &ArmQ) -> Result<bool, FreeSpaceError<O::Error>> {
        self.oracle
            .constraint_ok(a, b)
            .map_err(FreeSpaceError::Oracle)
    }

    /// The collision part of [`Search::edge_free`] (for lazily added edges, whose constraint was
    /// checked when they were added).
    fn collision_free(&mut self, a: &ArmQ, b: &ArmQ) -> Result<bool, FreeSpaceError<O::Error>> {
        let (free, evaluations) = self
            .oracle
            .collision_free(a, b, self.params.max_step_m)
            .map_err(FreeSpaceError::Oracle)?;
        self.checks += evaluations;
        Ok(free)
    }

    /// Whether the edge `from -> to` may join a tree: checked whole, or when lazy, its constraint and
    /// its end configuration only (a one-point edge: one query, kept for the edge's later check).
    fn tree_edge_ok(&mut self, from: &ArmQ, to: &ArmQ) -> Result<bool, FreeSpaceError<O::Error>> {
        if !self.params.lazy_edges {
            return self.edge_free(from, to);
        }
        Ok(self.constraint_ok(from, to)? && self.collision_free(to, to)?)
    }

    /// Checks the unchecked edges on the branch from `tree`'s root to `leaf`, root first (an edge found
    /// blocked cuts off only what hangs below it); `false` at the first blocked edge, whose subtree is
    /// cut off.
    fn validate(&mut self, tree: &mut Tree, leaf: usize) -> Result<bool, FreeSpaceError<O::Error>> {
        let mut ids = tree.branch_ids(leaf);
        ids.reverse();
        for w in ids.windows(2) {
            let (p, c) = (w[0], w[1]);
            if tree.checked[c] {
                continue;
            }
            let (a, b) = (tree.nodes[p], tree.nodes[c]);
            if !self.collision_free(&a, &b)? {
                tree.cut(c);
                return Ok(false);
            }
            tree.checked[c] = true;
        }
        Ok(true)
    }

    fn budget_left(&self) -> bool {
        self.checks < self.params.max_checks
    }
}

struct Tree {
    nodes: Vec<ArmQ>,
    parent: Vec<usize>,
    /// Whether the edge from the node's parent is known to be collision-free (the root's is).
    checked: Vec<bool>,
    /// False below an edge found blocked: such nodes are neither extended nor joined.
    alive: Vec<bool>,
}

impl Tree {
    fn new(root: ArmQ) -> Tree {
        Tree {
            nodes: vec![root],
            parent: vec![0],
            checked: vec![true],
            alive: vec![true],
        }
    }

    fn nearest(&self, q: &ArmQ) -> usize {
        let mut best = 0;
        let mut best_d = f64::INFINITY;
        for (i, n) in self.nodes.iter().enumerate() {
            if !self.alive[i] {
                continue;
            }
            let d = distance(n, q);
            if d < best_d {
                best_d = d;
                best = i;
            }
        }
        best
    }

    fn add(&mut self, q: ArmQ, parent: usize, checked: bool) -> usize {
        self.nodes.push(q);
        self.parent.push(parent);
        self.checked.push(checked);
        self.alive.push(true);
        self.nodes.len() - 1
    }

    /// Node `i` and everything below it out of the tree (a child's index is above its parent's).
    fn cut(&mut self, i: usize) {
        self.alive[i] = false;
        for j in i + 1..self.nodes.len() {
            if !self.alive[self.parent[j]] {
                self.alive[j] = false;
            }
        }
    }

    /// The ids from node `i` back to the root.
    fn branch_ids(&self, mut i: usize) -> Vec<usize> {
        let mut out = Vec::new();
        while i < self.nodes.len() {
            out.push(i);
            if i == 0 {
                break;
            }
            i = self.parent[i];
        }
        out
    }

    /// Node `i` back to the root.
    fn branch(&self, i: usize) -> Vec<ArmQ> {
        self.branch_ids(i)
            .into_iter()
            .map(|j| self.nodes[j])
            .collect()
    }
}

enum Extend {
    Trapped,
    Advanced(usize),
    Reached(usize),
}

fn steer(from: &ArmQ, to: &ArmQ, step: f64) -> (ArmQ, bool) {
    let d = distance(from, to);
    if d <= step {
        (*to, true)
    } else {
        let s = step / d;
        (
            std::array::from_fn(|i| from[i] + s * (to[i] - from[i])),
            false,
        )
    }
}

/// A projected step must bring the tree at least this much (rad) closer to its target.
const MIN_PROGRESS_RAD: f64 = 1e-3;

fn extend<O: Space>(
    search: &mut Search<O>,
    tree: &mut Tree,
    target: &ArmQ,
) -> Result<Extend, FreeSpaceError<O::Error>> {
    let near = tree.nearest(target);
    let Some(from) = tree.nodes.get(near).copied() else {
        return Ok(Extend::Trapped);
    };
    let (step, _) = steer(&from, target, search.params.extend_rad);
    // Onto the constraint (unchanged when unconstrained); a projected step must make progress.
    let Some(new) = search
        .oracle
        .project(&step)
        .map_err(FreeSpaceError::Oracle)?
    else {
        return Ok(Extend::Trapped);
    };
    let left = distance(&new, target);
    if new != step && left > distance(&from, target) - MIN_PROGRESS_RAD {
        return Ok(Extend::Trapped);
    }
    let reached = new == *target;
    if !search.tree_edge_ok(&from, &new)? {
        return Ok(Extend::Trapped);
    }
    let id = tree.add(new, near, !search.params.lazy_edges);
    Ok(if reached {
        Extend::Reached(id)
    } else {
        Extend::Advanced(id)
    })
}

fn connect<O: Space>(
    search: &mut Search<O>,
    tree: &mut Tree,
    target: &ArmQ,
) -> Result<Option<usize>, FreeSpaceError<O::Error>> {
    loop {
        match extend(search, tree, target)? {
            Extend::Trapped => return Ok(None),
            Extend::Reached(id) => return Ok(Some(id)),
            Extend::Advanced(_) if !search.budget_left() => return Ok(None),
            Extend::Advanced(_) => {}
        }
    }
}

/// Plans a collision-free path from `start` to `goal` within `bounds`.
///
/// Errors: the start or goal in collision or outside the limits, no path within the iteration and check
/// budgets, or an oracle fault (kept as [`FreeSpaceError::Oracle`]).
pub fn plan<O: CollisionOracle>(
    start: &ArmQ,
    goal: &ArmQ,
    bounds: &JointBox,
    oracle: &mut O,
    rng: &mut ChaCha8Rng,
    params: &FreeSpaceParams,
) -> Result<FreePath, FreeSpaceError<O::Error>> {
    search_path(start, goal, &[], bounds, Unconstrained(oracle), rng, params)
}

/// As [`plan`], with the goal tree grown first along `goal_branch`: configurations leading away from
/// `goal` (each a short step from the previous one, the first from `goal`), such as the retreat behind a
/// pre-grasp under an overhang. Its edges are checked as any tree edge, from the goal outwards, and the
/// branch ends at the first blocked one (or one outside `bounds`); the search then connects to any of its
/// nodes, so a goal at the end of a narrow passage is reached from where the passage opens.
///
/// Errors: as [`plan`].
pub fn plan_seeded<O: CollisionOracle>(
    start: &ArmQ,
    goal: &ArmQ,
    goal_branch: &[ArmQ],
    bounds: &JointBox,
    oracle: &mut O,
    rng: &mut ChaCha8Rng,
    params: &FreeSpaceParams,
) -> Result<FreePath, FreeSpaceError<O::Error>> {
    search_path(
        start,
        goal,
        goal_branch,
        bounds,
        Unconstrained(oracle),
        rng,
        params,
    )
}

/// As [`plan`], on the constraint manifold of `oracle`: `start` and `goal` must satisfy the constraint
/// (else the search fails, as no edge from them keeps it); every step is projected onto it and every
/// edge keeps it at each densely interpolated configuration.
///
/// Errors: as [`plan`].
pub fn plan_constrained<O: ConstrainedOracle>(
    start: &ArmQ,
    goal: &ArmQ,
    bounds: &JointBox,
    oracle: &mut O,
    rng: &mut ChaCha8Rng,
    params: &FreeSpaceParams,
) -> Result<FreePath, FreeSpaceError<O::Error>> {
    search_path(start, goal, &[], bounds, Constrained(oracle), rng, params)
}

fn search_path<O: Space>(
    start: &ArmQ,
    goal: &ArmQ,
    goal_branch: &[ArmQ],
    bounds: &JointBox,
    oracle: O,
    rng: &mut ChaCha8Rng,
    params: &FreeSpaceParams,
) -> Result<FreePath, FreeSpaceError<O::Error>> {
    if !bounds.contains(start) {
        return Err(FreeSpaceError::OutOfLimits { which: "start" });
    }
    if !bounds.contains(goal) {
        return Err(FreeSpaceError::OutOfLimits { which: "goal" });
    }
    let mut search = Search {
        oracle,
        params: *params,
        checks: 2,
    };
    let ends = search
        .oracle
        .free(&[*start, *goal])
        .map_err(FreeSpaceError::Oracle)?;
    if !ends.first().copied().unwrap_or(false) {
        return Err(FreeSpaceError::StartInCollision);
    }
    if !ends.get(1).copied().unwrap_or(false) {
        return Err(FreeSpaceError::GoalInCollision);
    }
    if search.edge_free(start, goal)? {
        return Ok(FreePath {
            waypoints: vec![*start, *goal],
            checks: search.checks,
            iterations: 0,
        });
    }
    let mut a = Tree::new(*start);
    let mut b = Tree::new(*goal);
    let mut tip = 0;
    for q in goal_branch {
        let Some(from) = b.nodes.get(tip).copied() else {
            break;
        };
        if !bounds.contains(q) || !search.budget_left() || !search.edge_free(&from, q)? {
            break;
        }
        tip = b.add(*q, tip, true);
    }
    let mut a_is_start = true;
    for iteration in 1..=params.max_iterations {
        if !search.budget_left() {
            return Err(FreeSpaceError::NoPath {
                iterations: iteration,
                checks: search.checks,
            });
        }
        let sample: ArmQ =
            std::array::from_fn(|i| rng.random_range(bounds.lower[i]..=bounds.upper[i]));
        if let Extend::Advanced(id) | Extend::Reached(id) = extend(&mut search, &mut a, &sample)? {
            let Some(new) = a.nodes.get(id).copied() else {
                continue;
            };
            if let Some(other) = connect(&mut search, &mut b, &new)? {
                // Lazily added edges on the joining path are checked now; a blocked one cuts its
                // subtree off and the search goes on.
                if !(search.validate(&mut a, id)? && search.validate(&mut b, other)?) {
                    std::mem::swap(&mut a, &mut b);
                    a_is_start = !a_is_start;
                    continue;
                }
                let (start_tree, start_id, goal_tree, goal_id) = if a_is_start {
                    (&a, id, &b, other)
                } else {
                    (&b, other, &a, id)
                };
                let mut waypoints = start_tree.branch(start_id);
                waypoints.reverse();
                let mut tail = goal_tree.branch(goal_id);
                // The connecting node is in both branches.
                if tail.first() == waypoints.last() {
                    tail.remove(0);
                }
                waypoints.extend(tail);
                let waypoints = shortcut(&mut search, waypoints, rng)?;
                return Ok(FreePath {
                    waypoints,
                    checks: search.checks,
                    iterations: iteration,
                });
            }
        }
        std::mem::swap(&mut a, &mut b);
        a_is_start = !a_is_start;
    }
    Err(FreeSpaceError::NoPath {
        iterations: params.max_iterations,
        checks: search.checks,
    })
}

/// Random shortcutting: up to `shortcut_attempts` random pairs of non-adjacent waypoints, joined when
/// the edge between them is free. A pair that failed is not checked again while the path is unchanged
/// (short paths have few pairs: re-checking them was most of the cost), and the loop ends once every pair
/// of the current path has failed.
fn shortcut<O: Space>(
    search: &mut Search<O>,
    mut path: Vec<ArmQ>,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<ArmQ>, FreeSpaceError<O::Error>> {
    let mut failed = std::collections::BTreeSet::new();
    for _ in 0..search.params.shortcut_attempts {
        let n = path.len();
        // Pairs (i, j) with j >= i + 2.
        let pairs = n.saturating_sub(1) * n.saturating_sub(2) / 2;
        if n <= 2 || !search.budget_left() || failed.len() >= pairs {
            break;
        }
        let i = rng.random_range(0..n - 2);
        let j = rng.random_range(i + 2..n);
        if failed.contains(&(i, j)) {
            continue;
        }
        let (Some(a), Some(b)) = (path.get(i).copied(), path.get(j).copied()) else {
            continue;
        };
        if search.edge_free(&a, &b)? {
            path.drain(i + 1..j);
            failed.clear();
        } else {
            failed.insert((i, j));
        }
    }
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// A joint-space world with a wall: configurations with |q0| < `half_width` and q1 < 0.5 are
    /// blocked ([`Wall::new`]: 0.2).
    struct Wall {
        asked: usize,
        half_width: f64,
    }

    impl Wall {
        fn new() -> Wall {
            Wall {
                asked: 0,
                half_width: 0.2,
            }
        }
    }

    impl CollisionOracle for Wall {
        type Error = String;
        fn free(&mut self, qs: &[ArmQ]) -> Result<Vec<bool>, String> {
            self.asked += qs.len();
            Ok(qs
                .iter()
                .map(|q| !(q[0].abs() < self.half_width && q[1] < 0.5))
                .collect())
        }
    }

    /// Ends on either side of the walls: q0 = -1 and q0 = 1, the other joints 0.
    fn across() -> (ArmQ, ArmQ) {
        let mut start = [0.0; 7];
        start[0] = -1.0;
        let mut goal = start;
        goal[0] = 1.0;
        (start, goal)
    }

    fn bounds() -> JointBox {
        JointBox {
            lower: [-2.0; 7],
            upper: [2.0; 7],
        }
    }

    #[test]
    fn edges_are_checked_densely_enough() {
        let a = [0.0; 7];
        let mut b = [0.0; 7];
        b[0] = 0.5;
        let pts = interpolate(&a, &b, 0.005);
        // Joint 1 sweeps 1.2 m per radian: 0.6 m / 5 mm = 120 points.
        assert_eq!(pts.len(), 120);
        for w in pts.windows(2) {
            let moved: f64 = (0..7)
                .map(|i| SWEEP_RADII_M[i] * (w[1][i] - w[0][i]).abs())
                .sum();
            assert!(moved <= 0.005 + 1e-12);
        }
        assert_eq!(pts.last(), Some(&b));
    }

    #[test]
    fn direct_edge_when_free_and_rrt_around_the_wall() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut oracle = Wall::new();
        let mut start = [0.0; 7];
        start[0] = -1.0;
        start[1] = 1.0;
        let mut goal = start;
        goal[0] = 1.0;
        let p = plan(
            &start,
            &goal,
            &bounds(),
            &mut oracle,
            &mut rng,
            &FreeSpaceParams::default(),
        )
        .unwrap();
        assert_eq!(p.waypoints.len(), 2);
        // Now below the wall's top: the straight line crosses it.
        start[1] = 0.0;
        goal[1] = 0.0;
        oracle.asked = 0;
        let p = plan(
            &start,
            &goal,
            &bounds(),
            &mut oracle,
            &mut rng,
            &FreeSpaceParams::default(),
        )
        .unwrap();
        assert!(p.iterations > 0);
        assert_eq!(p.waypoints.first(), Some(&start));
        assert_eq!(p.waypoints.last(), Some(&goal));
        for w in p.waypoints.windows(2) {
            for q in interpolate(&w[0], &w[1], 0.005) {
                assert!(
                    !(q[0].abs() < 0.2 && q[1] < 0.5),
                    "path passes through the wall at {q:?}"
                );
            }
        }
        assert_eq!(p.checks, oracle.asked);
    }

    #[test]
    fn blocked_ends_and_limits_are_reported() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut oracle = Wall::new();
        let inside = [0.0; 7];
        let mut free = [0.0; 7];
        free[0] = 1.0;
        let params = FreeSpaceParams::default();
        let e = plan(&inside, &free, &bounds(), &mut oracle, &mut rng, &params).unwrap_err();
        assert_eq!(e, FreeSpaceError::StartInCollision);
        let e = plan(&free, &inside, &bounds(), &mut oracle, &mut rng, &params).unwrap_err();
        assert_eq!(e, FreeSpaceError::GoalInCollision);
        let mut out = free;
        out[3] = 5.0;
        let e = plan(&free, &out, &bounds(), &mut oracle, &mut rng, &params).unwrap_err();
        assert_eq!(e.reason(), "out_of_limits");
    }

    /// The wall world constrained to the plane q[2] = 0: a projection sets q[2] to 0 (and refuses
    /// configurations with q[3] > 1.5, a hole in the manifold); an edge keeps the constraint when both
    /// ends have q[2] = 0 (straight lines stay in the plane).
    struct PlaneWall {
        asked: usize,
        projected: usize,
    }

    impl CollisionOracle for PlaneWall {
        type Error = String;
        fn free(&mut self, qs: &[ArmQ]) -> Result<Vec<bool>, String> {
            self.asked += qs.len();
            Ok(qs
                .iter()
                .map(|q| !(q[0].abs() < 0.2 && q[1] < 0.5))
                .collect())
        }
    }

    impl ConstrainedOracle for PlaneWall {
        fn project(&mut self, q: &ArmQ) -> Result<Option<ArmQ>, String> {
            self.projected += 1;
            if q[3] > 1.5 {
                return Ok(None);
            }
            let mut p = *q;
            p[2] = 0.0;
            Ok(Some(p))
        }
        fn constraint_edge_ok(&mut self, a: &ArmQ, b: &ArmQ) -> Result<bool, String> {
            Ok(interpolate(a, b, 0.02).iter().all(|q| q[2].abs() < 1e-12) && a[2].abs() < 1e-12)
        }
    }

    #[test]
    fn constrained_paths_stay_on_the_manifold_and_around_the_wall() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut oracle = PlaneWall {
            asked: 0,
            projected: 0,
        };
        let (start, goal) = across();
        let p = plan_constrained(
            &start,
            &goal,
            &bounds(),
            &mut oracle,
            &mut rng,
            &FreeSpaceParams::default(),
        )
        .unwrap();
        assert!(p.iterations > 0, "the direct edge crosses the wall");
        assert!(oracle.projected > 0);
        assert_eq!(p.waypoints.first(), Some(&start));
        assert_eq!(p.waypoints.last(), Some(&goal));
        for w in p.waypoints.windows(2) {
            for q in interpolate(&w[0], &w[1], 0.005) {
                assert!(q[2].abs() < 1e-12, "off the manifold at {q:?}");
                assert!(q[3] <= 1.5 + 1e-12, "through the hole at {q:?}");
                assert!(
                    !(q[0].abs() < 0.2 && q[1] < 0.5),
                    "through the wall at {q:?}"
                );
            }
        }
        // The unconstrained planner from the same seed leaves the plane.
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let free = plan(
            &start,
            &goal,
            &bounds(),
            &mut oracle,
            &mut rng,
            &FreeSpaceParams::default(),
        )
        .unwrap();
        assert!(free.waypoints.iter().any(|q| q[2].abs() > 1e-6));
    }

    #[test]
    fn constrained_ends_off_the_manifold_find_no_path() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut oracle = PlaneWall {
            asked: 0,
            projected: 0,
        };
        let mut start = [0.0; 7];
        start[0] = -1.0;
        start[2] = 0.3;
        let mut goal = [0.0; 7];
        goal[0] = 1.0;
        let params = FreeSpaceParams {
            max_iterations: 50,
            ..FreeSpaceParams::default()
        };
        let e = plan_constrained(&start, &goal, &bounds(), &mut oracle, &mut rng, &params);
        assert!(matches!(e, Err(FreeSpaceError::NoPath { .. })), "{e:?}");
    }

    /// A pocket around `GOAL`: the shell 0.3 < max_i |q_i - g_i| < 0.5 is blocked except a corridor
    /// 0.06 wide along +q0; inside and outside the shell is free.
    struct Pocket {
        asked: usize,
    }

    const POCKET_GOAL: ArmQ = [0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];

    impl CollisionOracle for Pocket {
        type Error = String;
        fn free(&mut self, qs: &[ArmQ]) -> Result<Vec<bool>, String> {
            self.asked += qs.len();
            Ok(qs
                .iter()
                .map(|q| {
                    let d: ArmQ = std::array::from_fn(|i| q[i] - POCKET_GOAL[i]);
                    let far = d.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
                    let corridor = d[0] > 0.0 && d[1..].iter().all(|x| x.abs() < 0.06);
                    !(0.3 < far && far < 0.5) || corridor
                })
                .collect())
        }
    }

    #[test]
    fn a_seeded_goal_tree_leads_out_of_a_narrow_passage() {
        let start = [-1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        // Out of the pocket through the corridor, 0.1 rad apart.
        let branch: Vec<ArmQ> = (1..=7)
            .map(|k| {
                let mut q = POCKET_GOAL;
                q[0] += 0.1 * k as f64;
                q
            })
            .collect();
        let params = FreeSpaceParams {
            max_iterations: 300,
            ..FreeSpaceParams::default()
        };
        let mut oracle = Pocket { asked: 0 };
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let unseeded = plan(
            &start,
            &POCKET_GOAL,
            &bounds(),
            &mut oracle,
            &mut rng,
            &params,
        );
        assert!(
            matches!(unseeded, Err(FreeSpaceError::NoPath { .. })),
            "{unseeded:?}"
        );
        oracle.asked = 0;
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let p = plan_seeded(
            &start,
            &POCKET_GOAL,
            &branch,
            &bounds(),
            &mut oracle,
            &mut rng,
            &params,
        )
        .unwrap();
        assert_eq!(p.waypoints.first(), Some(&start));
        assert_eq!(p.waypoints.last(), Some(&POCKET_GOAL));
        assert_eq!(p.checks, oracle.asked);
        for w in p.waypoints.windows(2) {
            let pts = interpolate(&w[0], &w[1], 0.005);
            assert!(
                oracle.free(&pts).unwrap().iter().all(|f| *f),
                "edge {w:?} is blocked"
            );
        }
        // A branch is cut at its first blocked edge: the corridor after a step into the shell is unused.
        let mut wrong = POCKET_GOAL;
        wrong[1] = 0.4;
        let cut_branch: Vec<ArmQ> = std::iter::once(wrong).chain(branch.clone()).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let cut = plan_seeded(
            &start,
            &POCKET_GOAL,
            &cut_branch,
            &bounds(),
            &mut oracle,
            &mut rng,
            &params,
        );
        assert!(matches!(cut, Err(FreeSpaceError::NoPath { .. })), "{cut:?}");
    }

    #[test]
    fn lazy_trees_check_the_joining_path_only_and_never_cross_a_thin_wall() {
        let (start, goal) = across();
        let (mut lazy_asked, mut eager_asked) = (0, 0);
        for seed in 0..10 {
            for lazy_edges in [true, false] {
                let params = FreeSpaceParams {
                    lazy_edges,
                    ..FreeSpaceParams::default()
                };
                // A wall thinner than an RRT step: both ends of a tree edge can be free while the
                // edge crosses it.
                let mut oracle = Wall {
                    half_width: 0.05,
                    ..Wall::new()
                };
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let p = plan(&start, &goal, &bounds(), &mut oracle, &mut rng, &params).unwrap();
                assert_eq!(p.checks, oracle.asked);
                assert_eq!(p.waypoints.first(), Some(&start));
                assert_eq!(p.waypoints.last(), Some(&goal));
                for w in p.waypoints.windows(2) {
                    let pts = interpolate(&w[0], &w[1], 0.005);
                    assert!(
                        oracle.free(&pts).unwrap().iter().all(|f| *f),
                        "seed {seed}, lazy {lazy_edges}: edge {w:?} crosses the wall"
                    );
                }
                if lazy_edges {
                    lazy_asked += p.checks;
                } else {
                    eager_asked += p.checks;
                }
            }
        }
        assert!(
            lazy_asked < eager_asked,
            "lazy {lazy_asked} vs eager {eager_asked} checks"
        );
    }

    #[test]
    fn a_blocked_edge_cuts_its_subtree_off() {
        let mut tree = Tree::new([0.0; 7]);
        let a = tree.add([1.0; 7], 0, false);
        let b = tree.add([2.0; 7], a, false);
        let c = tree.add([0.5; 7], 0, false);
        let d = tree.add([3.0; 7], b, false);
        tree.cut(a);
        assert_eq!(tree.alive, vec![true, false, false, true, false]);
        // The nearest live node to [3; 7] is c, not the cut d.
        assert_eq!(tree.nearest(&[3.0; 7]), c);
        assert_eq!(tree.branch_ids(d), vec![d, b, a, 0]);
    }

    #[test]
    fn same_seed_same_path() {
        let (start, goal) = across();
        let run = |seed| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            plan(
                &start,
                &goal,
                &bounds(),
                &mut Wall::new(),
                &mut rng,
                &FreeSpaceParams::default(),
            )
            .unwrap()
        };
        assert_eq!(run(9), run(9));
    }
}
