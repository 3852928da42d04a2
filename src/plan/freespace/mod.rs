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

use crate::robot::ARM_DOF;

/// Arm joint positions, radians.
pub type ArmQ = [f64; ARM_DOF];

/// Upper bounds (metres) on the distance of any robot point, a carried object up to 0.15 m included,
/// from each joint's axis; they turn a joint step into a bound on Cartesian displacement.
pub const SWEEP_RADII_M: [f64; ARM_DOF] = [1.2, 1.2, 1.0, 0.85, 0.55, 0.45, 0.3];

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
    /// The largest Cartesian displacement (m) of any robot point between two checked configurations.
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
            extend_rad: 0.7,
            max_iterations: 4000,
            max_checks: 60_000,
            shortcut_attempts: 60,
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
mod tests;
