//! toppra through the real bridge: a 50-waypoint random-but-smooth path within the Panda's limits is timed,
//! passes the independent checker (jerk included, at 10 ms sampling) and ends exactly at the last waypoint.

use knowdemo::backend::TimingBackend;
use knowdemo::plan::check::{check_trajectory, CheckOptions};
use knowdemo::plan::limits::{JointLimits, JointVector, LimitScaling};
use knowdemo::plan::timing::{parameterize_toppra, ToppraOptions};
use knowdemo::plan::trajectory::{GripperCommand, SegmentKind};
use knowdemo::robot::ARM_DOF;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// `n` waypoints of a sum of two sinusoids per joint around the middle of its range, using at most 60 % of
/// the half-range: smooth, and within the position limits.
fn smooth_path(seed: u64, n: usize, limits: &JointLimits) -> Vec<JointVector> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let params: Vec<[f64; 4]> = (0..ARM_DOF)
        .map(|_| {
            [
                rng.random_range(0.3..1.2),
                rng.random_range(0.0..std::f64::consts::TAU),
                rng.random_range(1.5..2.5),
                rng.random_range(0.0..std::f64::consts::TAU),
            ]
        })
        .collect();
    (0..n)
        .map(|i| {
            let s = i as f64 / (n - 1) as f64;
            let mut q = [0.0; ARM_DOF];
            for (j, v) in q.iter_mut().enumerate() {
                let mid = 0.5 * (limits.position_min[j] + limits.position_max[j]);
                let half = 0.5 * (limits.position_max[j] - limits.position_min[j]);
                let [f1, p1, f2, p2] = params[j];
                let wave = 0.7 * (std::f64::consts::TAU * f1 * s + p1).sin()
                    + 0.3 * (std::f64::consts::TAU * f2 * s + p2).sin();
                *v = mid + 0.6 * half * wave;
            }
            q
        })
        .collect()
}

#[test]
fn toppra_times_a_50_waypoint_path_within_all_limits() {
    let backend = TimingBackend::connect().expect("the bridge starts (run scripts/setup)");
    let limits = JointLimits::panda();
    for seed in 0..3 {
        let path = smooth_path(seed, 50, &limits);
        assert!(path.iter().all(|q| limits.contains(q)));
        let options = ToppraOptions {
            segment: Some(SegmentKind::Transfer),
            gripper: GripperCommand::Close,
            ..ToppraOptions::default()
        };
        let timed = parameterize_toppra(&backend, &path, &limits, &options)
            .unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        let traj = &timed.trajectory;
        // The independent checker, run again here on the returned trajectory.
        let report = check_trajectory(traj, &limits, &CheckOptions::default());
        assert!(report.is_ok(), "seed {seed}: {report}");
        assert!(
            timed.time_scale >= 1.0 && timed.time_scale < 1.1,
            "{}",
            timed.time_scale
        );
        // Near time-optimal: some velocity or acceleration limit is nearly reached (toppra is given 98 %
        // of the limits, and the shape-preserving PCHIP path, flat where a joint turns, is a little slower
        // than a cubic spline through the same waypoints).
        assert!(
            report.utilisation.velocity > 0.85 || report.utilisation.acceleration > 0.85,
            "{:?}",
            report.utilisation
        );
        let first = traj.first().unwrap();
        let last = traj.last().unwrap();
        assert_eq!(last.q, path[49], "ends exactly at the last waypoint");
        assert_eq!(last.qd, [0.0; ARM_DOF]);
        for (j, start) in path[0].iter().enumerate() {
            assert!((first.q[j] - start).abs() < 1e-9);
            assert!(first.qd[j].abs() < 1e-9, "starts at rest");
        }
        for (i, s) in traj.samples.iter().enumerate() {
            assert!((s.time_s - i as f64 * 0.01).abs() < 1e-9);
            assert_eq!(s.segment, Some(SegmentKind::Transfer));
            assert_eq!(s.gripper, GripperCommand::Close);
        }
        // The path passes near every waypoint: each waypoint has a sample within 0.05 rad (max-norm).
        for (k, w) in path.iter().enumerate() {
            let nearest = traj
                .samples
                .iter()
                .map(|s| {
                    (0..ARM_DOF)
                        .map(|j| (s.q[j] - w[j]).abs())
                        .fold(0.0, f64::max)
                })
                .fold(f64::INFINITY, f64::min);
            assert!(
                nearest < 0.05,
                "seed {seed}: waypoint {k} missed by {nearest} rad"
            );
        }
    }
}

#[test]
fn toppra_at_half_speed_takes_longer_and_respects_the_scaled_limits() {
    let backend = TimingBackend::connect().expect("the bridge starts (run scripts/setup)");
    let full = JointLimits::panda();
    let half = full.scaled(LimitScaling::uniform(0.5)).unwrap();
    let path = smooth_path(7, 50, &full);
    let options = ToppraOptions {
        gridpoints: Some(200),
        ..ToppraOptions::default()
    };
    let fast = parameterize_toppra(&backend, &path, &full, &options).unwrap();
    let slow = parameterize_toppra(&backend, &path, &half, &options).unwrap();
    assert!(slow.trajectory.duration_s() > 1.3 * fast.trajectory.duration_s());
    let report = check_trajectory(&slow.trajectory, &half, &CheckOptions::default());
    assert!(report.is_ok(), "{report}");
    assert!(report.utilisation.velocity > 0.9 || report.utilisation.acceleration > 0.9);
}

#[test]
fn a_single_waypoint_is_a_single_sample_at_rest() {
    let backend = TimingBackend::connect().expect("the bridge starts (run scripts/setup)");
    let limits = JointLimits::panda();
    let q = smooth_path(1, 2, &limits)[0];
    let timed = parameterize_toppra(&backend, &[q, q], &limits, &ToppraOptions::default()).unwrap();
    assert_eq!(timed.trajectory.len(), 1);
    assert_eq!(timed.trajectory.samples[0].q, q);
    assert_eq!(timed.trajectory.samples[0].qd, [0.0; ARM_DOF]);
}

/// `segments` timed under the Panda's limits; panics with the failure's key and detail.
fn time_all(
    timer: &mut impl knowdemo::plan::task::SegmentTimer,
    segments: &[knowdemo::plan::task::PlannedSegment],
    options: &knowdemo::plan::task::TaskPlanOptions,
) -> knowdemo::plan::trajectory::JointTrajectory {
    knowdemo::plan::task::time_segments(timer, segments, &JointLimits::panda(), options)
        .unwrap_or_else(|e| panic!("{}: {:?}", e.key(), e.detail))
}

/// A free-space segment along [`corner_path`]: a transit, or with an upright condition
/// `(tcp_from_object, tolerance_rad)` a transfer carrying a cup.
fn corner_segment(
    upright: Option<(nalgebra::Isometry3<f64>, f64)>,
) -> knowdemo::plan::task::PlannedSegment {
    let carried = upright.is_some();
    knowdemo::plan::task::PlannedSegment {
        subtask: if carried { "carry" } else { "move" }.into(),
        kind: if carried {
            SegmentKind::Transfer
        } else {
            SegmentKind::Transit
        },
        path: corner_path(),
        gripper: if carried {
            GripperCommand::Close
        } else {
            GripperCommand::Open
        },
        attached: carried.then(|| "cup".into()),
        moving_joint: None,
        state: knowdemo::plan::task::WorldState::default(),
        upright,
    }
}

/// A path from home with four sharp corners, within the joint limits.
fn corner_path() -> Vec<JointVector> {
    let home: JointVector = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
    let mut path = vec![home];
    for (k, dq) in [
        [0.6, 0.3, -0.4, 0.4, 0.5, -0.3, 0.6],
        [-0.5, 0.2, 0.5, 0.3, -0.6, 0.4, -0.5],
    ]
    .iter()
    .cycle()
    .take(4)
    .enumerate()
    {
        let last = path[k];
        path.push(std::array::from_fn(|i| last[i] + dq[i]));
    }
    assert!(path.iter().all(|q| JointLimits::panda().contains(q)));
    path
}

/// A timer whose "world" accepts only configurations on the straight edges of `path` (within 1e-6 rad):
/// what the collision checker checked, and nothing else.
struct OnTheEdges<'a> {
    backend: &'a TimingBackend,
    path: Vec<JointVector>,
    checks: usize,
}

impl OnTheEdges<'_> {
    fn on_edges(&self, q: &JointVector) -> bool {
        self.path.windows(2).any(|w| {
            let (a, b) = (w[0], w[1]);
            let d: Vec<f64> = (0..ARM_DOF).map(|i| b[i] - a[i]).collect();
            let len2: f64 = d.iter().map(|x| x * x).sum();
            let s =
                ((0..ARM_DOF).map(|i| (q[i] - a[i]) * d[i]).sum::<f64>() / len2).clamp(0.0, 1.0);
            (0..ARM_DOF).all(|i| (a[i] + s * d[i] - q[i]).abs() < 1e-6)
        })
    }
}

impl knowdemo::plan::timing::ToppraSolver for OnTheEdges<'_> {
    fn toppra(
        &self,
        request: &knowdemo::plan::timing::ToppraRequest,
    ) -> Result<knowdemo::plan::timing::ToppraResponse, knowdemo::plan::timing::SolverFailure> {
        self.backend.toppra(request)
    }
}

impl knowdemo::plan::task::SegmentTimer for OnTheEdges<'_> {
    fn timed_free(
        &mut self,
        _seg: &knowdemo::plan::task::PlannedSegment,
        qs: &[JointVector],
    ) -> Result<bool, knowdemo::plan::task::PlanFailure> {
        self.checks += 1;
        Ok(qs.iter().all(|q| self.on_edges(q)))
    }
}

#[test]
fn a_timed_free_space_path_that_leaves_its_checked_edges_is_retimed_along_them() {
    use knowdemo::plan::task::{time_segments, TaskPlanOptions};
    let backend = TimingBackend::connect().expect("the bridge starts (run scripts/setup)");
    let limits = JointLimits::panda();
    // A transit with sharp corners: the smooth timing cuts them, off the straight edges.
    let segment = corner_segment(None);
    let path = segment.path.clone();
    let mut timer = OnTheEdges {
        backend: &backend,
        path: path.clone(),
        checks: 0,
    };
    let options = TaskPlanOptions::default();
    let traj = time_all(&mut timer, std::slice::from_ref(&segment), &options);
    // The smooth timing was checked and rejected, the edge-by-edge one checked and kept.
    assert_eq!(timer.checks, 2);
    assert!(traj.samples.iter().all(|s| timer.on_edges(&s.q)));
    let end = traj.samples.last().unwrap().q;
    assert!((0..ARM_DOF).all(|i| (end[i] - path[4][i]).abs() < 1e-9));
    // An interaction segment is not re-checked (its waypoints are 1 cm apart).
    let mut interaction = segment.clone();
    interaction.kind = SegmentKind::Grasp;
    timer.checks = 0;
    time_segments(&mut timer, &[interaction], &limits, &options).unwrap();
    assert_eq!(timer.checks, 0);
}

/// A timer whose timed motions are all free but whose carried object tilts off the checked edges (or,
/// with `always`, everywhere).
struct Tilting<'a> {
    edges: OnTheEdges<'a>,
    always: bool,
    upright_checks: usize,
}

impl knowdemo::plan::timing::ToppraSolver for Tilting<'_> {
    fn toppra(
        &self,
        request: &knowdemo::plan::timing::ToppraRequest,
    ) -> Result<knowdemo::plan::timing::ToppraResponse, knowdemo::plan::timing::SolverFailure> {
        self.edges.backend.toppra(request)
    }
}

impl knowdemo::plan::task::SegmentTimer for Tilting<'_> {
    fn timed_free(
        &mut self,
        _seg: &knowdemo::plan::task::PlannedSegment,
        _qs: &[JointVector],
    ) -> Result<bool, knowdemo::plan::task::PlanFailure> {
        Ok(true)
    }

    fn timed_upright(
        &mut self,
        seg: &knowdemo::plan::task::PlannedSegment,
        qs: &[JointVector],
    ) -> Result<bool, knowdemo::plan::task::PlanFailure> {
        assert!(
            seg.upright.is_some(),
            "only a segment with a condition is asked"
        );
        self.upright_checks += 1;
        Ok(!self.always && qs.iter().all(|q| self.edges.on_edges(q)))
    }
}

#[test]
fn a_timed_transfer_that_tilts_its_object_off_the_checked_edges_is_retimed_along_them() {
    use knowdemo::plan::task::{time_segments, TaskPlanOptions};
    use nalgebra::Isometry3;
    let backend = TimingBackend::connect().expect("the bridge starts (run scripts/setup)");
    let limits = JointLimits::panda();
    let segment = corner_segment(Some((Isometry3::identity(), 0.26)));
    let path = segment.path.clone();
    let options = TaskPlanOptions::default();
    let mut timer = Tilting {
        edges: OnTheEdges {
            backend: &backend,
            path: path.clone(),
            checks: 0,
        },
        always: false,
        upright_checks: 0,
    };
    let traj = time_all(&mut timer, std::slice::from_ref(&segment), &options);
    // The smooth timing tilted and was rejected; the edge-by-edge one kept the condition.
    assert_eq!(timer.upright_checks, 2);
    assert!(traj.samples.iter().all(|s| timer.edges.on_edges(&s.q)));
    // When even the checked edges tilt, the failure says so.
    timer.always = true;
    let err = time_segments(&mut timer, &[segment], &limits, &options).unwrap_err();
    assert_eq!(err.key(), "timing:orientation");
}

/// A timer for which every timed motion is free (free space without obstacles).
struct Unobstructed<'a> {
    backend: &'a TimingBackend,
}

impl knowdemo::plan::timing::ToppraSolver for Unobstructed<'_> {
    fn toppra(
        &self,
        request: &knowdemo::plan::timing::ToppraRequest,
    ) -> Result<knowdemo::plan::timing::ToppraResponse, knowdemo::plan::timing::SolverFailure> {
        self.backend.toppra(request)
    }
}

impl knowdemo::plan::task::SegmentTimer for Unobstructed<'_> {
    fn timed_free(
        &mut self,
        _seg: &knowdemo::plan::task::PlannedSegment,
        _qs: &[JointVector],
    ) -> Result<bool, knowdemo::plan::task::PlanFailure> {
        Ok(true)
    }
}

#[test]
fn transits_are_timed_at_the_transit_speed_pushes_like_carrying_and_the_rest_at_the_speed() {
    use knowdemo::plan::task::{time_segments, PlannedSegment, TaskPlanOptions, WorldState};
    let backend = TimingBackend::connect().expect("the bridge starts (run scripts/setup)");
    let limits = JointLimits::panda();
    let home: JointVector = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
    let away: JointVector = [0.8, -0.3, -0.4, -1.8, 0.5, 1.9, 0.2];
    // A straight edge (ruckig) and a multi-waypoint path (toppra) on the same joint motion.
    let path = vec![
        home,
        std::array::from_fn(|i| home[i] + 0.5 * (away[i] - home[i]) + 0.05),
        away,
    ];
    let segment = |kind, path: Vec<JointVector>| PlannedSegment {
        subtask: "move".into(),
        kind,
        path,
        gripper: GripperCommand::Open,
        attached: None,
        moving_joint: None,
        state: WorldState::default(),
        upright: None,
    };
    let mut timer = Unobstructed { backend: &backend };
    let options = TaskPlanOptions {
        speed: 0.4,
        transit_speed: 0.8,
        ..TaskPlanOptions::default()
    };
    for p in [vec![home, away], path.clone()] {
        let timed = |kind| {
            let mut timer = Unobstructed { backend: &backend };
            time_all(&mut timer, &[segment(kind, p.clone())], &options)
        };
        let transit = timed(SegmentKind::Transit);
        let withdraw = timed(SegmentKind::Withdraw);
        // A push moves a part that runs on after the hand slows: gentler, like carrying.
        let push = timed(SegmentKind::Push);
        assert!(
            push.duration_s() > withdraw.duration_s() * 1.03,
            "push {} s, withdraw {} s",
            push.duration_s(),
            withdraw.duration_s()
        );
        assert!(
            transit.duration_s() < 0.75 * withdraw.duration_s(),
            "transit {} s, withdraw {} s",
            transit.duration_s(),
            withdraw.duration_s()
        );
        // Each within its own scaled limits, and the slower one within the lower ones.
        let fast = limits.scaled(LimitScaling::uniform(0.8)).unwrap();
        let slow = limits.scaled(LimitScaling::uniform(0.4)).unwrap();
        assert!(check_trajectory(&transit, &fast, &CheckOptions::default()).is_ok());
        assert!(check_trajectory(&withdraw, &slow, &CheckOptions::default()).is_ok());
        assert!(!check_trajectory(&transit, &slow, &CheckOptions::default()).is_ok());
    }
    // A transit and the segment after it join into one trajectory (checked against the looser limits).
    let both = time_segments(
        &mut timer,
        &[
            segment(SegmentKind::Transit, path.clone()),
            segment(SegmentKind::Approach, vec![away, home]),
        ],
        &limits,
        &options,
    )
    .unwrap_or_else(|e| panic!("{}: {:?}", e.key(), e.detail));
    assert!(both.duration_s() > 0.0);
}
