//! Unit tests of free-space planning against analytic worlds (walls, a constraint plane).

use std::convert::Infallible;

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
    type Error = Infallible;
    fn free(&mut self, qs: &[ArmQ]) -> Result<Vec<bool>, Infallible> {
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
    assert_eq!(e, FreeSpaceError::OutOfLimits { which: "goal" });
}

/// The wall world constrained to the plane q[2] = 0: a projection sets q[2] to 0 (and refuses
/// configurations with q[3] > 1.5, a hole in the manifold); an edge keeps the constraint when both
/// ends have q[2] = 0 (straight lines stay in the plane).
struct PlaneWall {
    asked: usize,
    projected: usize,
}

impl CollisionOracle for PlaneWall {
    type Error = Infallible;
    fn free(&mut self, qs: &[ArmQ]) -> Result<Vec<bool>, Infallible> {
        self.asked += qs.len();
        Ok(qs
            .iter()
            .map(|q| !(q[0].abs() < 0.2 && q[1] < 0.5))
            .collect())
    }
}

impl ConstrainedOracle for PlaneWall {
    fn project(&mut self, q: &ArmQ) -> Result<Option<ArmQ>, Infallible> {
        self.projected += 1;
        if q[3] > 1.5 {
            return Ok(None);
        }
        let mut p = *q;
        p[2] = 0.0;
        Ok(Some(p))
    }
    fn constraint_edge_ok(&mut self, a: &ArmQ, b: &ArmQ) -> Result<bool, Infallible> {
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
    type Error = Infallible;
    fn free(&mut self, qs: &[ArmQ]) -> Result<Vec<bool>, Infallible> {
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
