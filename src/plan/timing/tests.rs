//! Unit tests of time parameterisation (toppra through a fake solver, ruckig, joining).

use std::collections::BTreeMap;

use super::*;
use crate::plan::check::Quantity;
use crate::plan::limits::LimitScaling;
use crate::plan::trajectory::{GripperCommand, SegmentKind};
use std::cell::RefCell;

const HOME: JointVector = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
const READY: JointVector = [1.2, 0.3, -0.5, -1.2, 0.4, 2.2, -0.3];

fn panda() -> JointLimits {
    JointLimits::panda()
}

#[test]
fn rest_to_rest_passes_the_checker_under_jerk_limits() {
    let limits = panda();
    let traj = ruckig_rest_to_rest(&HOME, &READY, &limits, &RuckigOptions::default()).unwrap();
    let report = check_trajectory(&traj, &limits, &CheckOptions::default());
    assert!(report.is_ok(), "{report}");
    let first = traj.first().unwrap();
    let last = traj.last().unwrap();
    assert_eq!(first.q, HOME);
    assert_eq!(last.q, READY);
    assert_eq!(last.qd, [0.0; ARM_DOF]);
    // Uniform sampling at 10 ms, duration a whole number of periods.
    for (i, s) in traj.samples.iter().enumerate() {
        assert!((s.time_s - i as f64 * 0.01).abs() < 1e-12);
    }
    // Time-optimal: some limit is (nearly) reached.
    let u = report.utilisation;
    assert!(
        u.velocity > 0.9 || u.acceleration > 0.9 || u.jerk > 0.9,
        "{u:?}"
    );
    // The sample before the end is already close to the target (ruckig lands on it, not a jump).
    let before = &traj.samples[traj.len() - 2];
    for (a, b) in before.q.iter().zip(&READY) {
        assert!((a - b).abs() < 1e-3);
    }
}

#[test]
fn random_segments_pass_the_checker_under_jerk_limits() {
    use rand::{Rng, SeedableRng};
    let limits = panda();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let random_q = |rng: &mut rand_chacha::ChaCha8Rng| {
        let mut q = [0.0; ARM_DOF];
        for (j, v) in q.iter_mut().enumerate() {
            *v = rng.random_range(limits.position_min[j]..=limits.position_max[j]);
        }
        q
    };
    for k in 0..200 {
        let a = random_q(&mut rng);
        let b = random_q(&mut rng);
        let scaling = LimitScaling::uniform(rng.random_range(0.1..=1.0));
        let scaled = limits.scaled(scaling).unwrap();
        let dt = if k % 2 == 0 { 0.01 } else { 0.001 };
        let options = RuckigOptions {
            dt,
            ..RuckigOptions::default()
        };
        let traj = ruckig_rest_to_rest(&a, &b, &scaled, &options)
            .unwrap_or_else(|e| panic!("segment {k}: {e}"));
        assert_eq!(traj.last().unwrap().q, b);
        let report = check_trajectory(&traj, &scaled, &CheckOptions::default());
        assert!(report.is_ok(), "segment {k}: {report}");
        // Exactly on the straight edge: every sample is a + s (b - a) with one s for all joints.
        let (j, _) = (0..ARM_DOF)
            .map(|j| (j, (b[j] - a[j]).abs()))
            .fold((0, 0.0), |m, x| if x.1 > m.1 { x } else { m });
        for smp in &traj.samples {
            let s = (smp.q[j] - a[j]) / (b[j] - a[j]);
            assert!((-1e-12..=1.0 + 1e-12).contains(&s), "segment {k}: s = {s}");
            for i in 0..ARM_DOF {
                let off = (a[i] + s * (b[i] - a[i]) - smp.q[i]).abs();
                assert!(
                    off < 1e-9,
                    "segment {k}: joint {i} is {off} rad off the edge"
                );
            }
        }
    }
}

#[test]
fn join_inserts_a_transit_only_where_parts_do_not_meet() {
    let limits = panda();
    const OTHER: JointVector = [-0.8, 0.6, 0.9, -2.0, -0.5, 1.0, 1.5];
    let with = |segment, gripper| RuckigOptions {
        segment: Some(segment),
        gripper,
        ..RuckigOptions::default()
    };
    let push = ruckig_rest_to_rest(
        &HOME,
        &READY,
        &limits,
        &with(SegmentKind::Push, GripperCommand::Close),
    )
    .unwrap();
    let lift = ruckig_rest_to_rest(
        &OTHER,
        &HOME,
        &limits,
        &with(SegmentKind::Lift, GripperCommand::Open),
    )
    .unwrap();
    let back = ruckig_rest_to_rest(
        &HOME,
        &READY,
        &limits,
        &with(SegmentKind::Withdraw, GripperCommand::Open),
    )
    .unwrap();
    let joined = join_segments(
        &[push.clone(), lift.clone(), back.clone()],
        &limits,
        &RuckigOptions::default(),
    )
    .unwrap();
    let report = check_trajectory(&joined, &limits, &CheckOptions::default());
    assert!(report.is_ok(), "{report}");
    let transit: Vec<_> = joined
        .samples
        .iter()
        .filter(|s| s.segment == Some(SegmentKind::Transit))
        .collect();
    assert!(!transit.is_empty());
    // The transit carries the gripper command of the part before it, and links READY to OTHER.
    assert!(transit.iter().all(|s| s.gripper == GripperCommand::Close));
    assert_eq!(transit.last().unwrap().q, OTHER);
    // Order of labels: push, transit, lift, withdraw; no transit between lift and withdraw.
    let mut order: Vec<SegmentKind> = vec![];
    for s in &joined.samples {
        let k = s.segment.unwrap();
        if order.last() != Some(&k) {
            order.push(k);
        }
    }
    assert_eq!(
        order,
        [
            SegmentKind::Push,
            SegmentKind::Transit,
            SegmentKind::Lift,
            SegmentKind::Withdraw
        ]
    );
    let transit_s = (transit.len()) as f64 * 0.01;
    let expected = push.duration_s() + lift.duration_s() + back.duration_s() + transit_s;
    assert!((joined.duration_s() - expected).abs() < 1e-9);
    assert_eq!(joined.last().unwrap().q, READY);
    assert!(matches!(
        join_segments(&[], &limits, &RuckigOptions::default()),
        Err(TimingError::NoWaypoints)
    ));
}

#[test]
fn scaled_limits_are_respected_and_slower() {
    let full = panda();
    let half = full.scaled(LimitScaling::uniform(0.5)).unwrap();
    let fast = ruckig_rest_to_rest(&HOME, &READY, &full, &RuckigOptions::default()).unwrap();
    let slow = ruckig_rest_to_rest(&HOME, &READY, &half, &RuckigOptions::default()).unwrap();
    assert!(slow.duration_s() > fast.duration_s() * 1.3);
    let report = check_trajectory(&slow, &half, &CheckOptions::default());
    assert!(report.is_ok(), "{report}");
    // The fast one breaks the halved limits.
    let strict = check_trajectory(&fast, &half, &CheckOptions::default());
    assert!(
        strict.worst_ratio(Quantity::Velocity).is_some()
            || strict.worst_ratio(Quantity::Acceleration).is_some()
    );
}

#[test]
fn state_to_state_segment_and_stop_pass_the_checker() {
    let limits = panda();
    let mut moving = JointState::at_rest(READY);
    moving.qd = [0.5, -0.3, 0.2, 0.1, 0.0, -0.4, 0.6];
    moving.qdd = [1.0, 0.0, -1.0, 0.5, 0.0, 0.0, 2.0];
    let options = RuckigOptions {
        segment: Some(SegmentKind::Transit),
        ..RuckigOptions::default()
    };
    let seg = ruckig_segment(&JointState::at_rest(HOME), &moving, &limits, &options).unwrap();
    assert_eq!(seg.last().unwrap().qd, moving.qd);
    assert!(seg
        .samples
        .iter()
        .all(|s| s.segment == Some(SegmentKind::Transit)));
    let stop = ruckig_stop(&moving, &limits, &options).unwrap();
    assert!(stop.len() > 2);
    assert_eq!(stop.last().unwrap().qd, [0.0; ARM_DOF]);
    let mut joined = seg.clone();
    joined.append(&stop);
    let report = check_trajectory(&joined, &limits, &CheckOptions::default());
    assert!(report.is_ok(), "{report}");
}

#[test]
fn segment_rejects_targets_out_of_limits() {
    let mut bad = READY;
    bad[3] = 0.2;
    let err = ruckig_rest_to_rest(&HOME, &bad, &panda(), &RuckigOptions::default()).unwrap_err();
    let TimingError::WaypointOutOfLimits { index, joints } = &err else {
        panic!("{err:?}");
    };
    assert_eq!(*index, 1);
    assert_eq!(joints[0].joint, "panda_joint4");
    let err = ruckig_rest_to_rest(
        &HOME,
        &READY,
        &panda(),
        &RuckigOptions {
            dt: 0.0,
            ..RuckigOptions::default()
        },
    )
    .unwrap_err();
    assert_eq!(err.reason(), "timing:invalid_option");
}

#[test]
fn ruckig_reports_unreachable_states() {
    let mut too_fast = JointState::at_rest(READY);
    too_fast.qd[0] = 5.0; // beyond the 2.175 rad/s limit
    let err = ruckig_segment(
        &JointState::at_rest(HOME),
        &too_fast,
        &panda(),
        &RuckigOptions::default(),
    )
    .unwrap_err();
    assert!(matches!(err, TimingError::Ruckig { .. }), "{err:?}");
}

/// A toppra stand-in: a straight-line, rest-to-rest cosine-velocity move from the first to the last
/// waypoint lasting `duration * time_scale` (slowed down like the bridge does).
struct FakeToppra {
    /// Duration at time_scale 1, s.
    duration: f64,
    calls: RefCell<Vec<f64>>,
    status: ToppraStatus,
}

impl ToppraSolver for FakeToppra {
    fn toppra(&self, request: &ToppraRequest) -> Result<ToppraResponse, SolverFailure> {
        self.calls.borrow_mut().push(request.time_scale);
        let (Some(a), Some(b)) = (request.waypoints.first(), request.waypoints.last()) else {
            return Err(SolverFailure {
                reason: "test".into(),
                message: "no waypoints".into(),
            });
        };
        let big_t = self.duration * request.time_scale;
        let n = (big_t / request.dt).ceil() as usize;
        let mut resp = ToppraResponse {
            status: self.status,
            message: String::new(),
            t: vec![],
            q: vec![],
            qd: vec![],
            qdd: vec![],
            duration: big_t,
            gridpoints: 0,
            timings: BTreeMap::new(),
        };
        if self.status == ToppraStatus::Infeasible {
            resp.message = "fake infeasible".into();
            return Ok(resp);
        }
        let w = std::f64::consts::PI / big_t;
        for i in 0..=n {
            let t = (i as f64 * request.dt).min(big_t);
            // s(t) = (1 - cos(w t)) / 2
            let s = (1.0 - (w * t).cos()) / 2.0;
            let sd = w * (w * t).sin() / 2.0;
            let sdd = w * w * (w * t).cos() / 2.0;
            resp.t.push(i as f64 * request.dt);
            resp.q
                .push((0..ARM_DOF).map(|j| a[j] + (b[j] - a[j]) * s).collect());
            resp.qd
                .push((0..ARM_DOF).map(|j| (b[j] - a[j]) * sd).collect());
            resp.qdd
                .push((0..ARM_DOF).map(|j| (b[j] - a[j]) * sdd).collect());
        }
        Ok(resp)
    }
}

#[test]
fn toppra_result_over_the_limits_is_slowed_down_until_it_passes() {
    // joint 2 moves 1.05 rad: peak velocity 1.05 * pi / (2 T); with T = 0.75 s that is 2.2 rad/s,
    // 1 % over panda_joint2's 2.175 rad/s, and the acceleration 1.05 * pi² / (2 T²) = 9.2 over 7.5.
    let mut to = HOME;
    to[1] += 1.05;
    let fake = FakeToppra {
        duration: 0.75,
        calls: RefCell::new(vec![]),
        status: ToppraStatus::Ok,
    };
    let options = ToppraOptions {
        check: CheckOptions {
            jerk: false,
            ..CheckOptions::default()
        },
        ..ToppraOptions::default()
    };
    let timed = parameterize_toppra(&fake, &[HOME, to], &panda(), &options).unwrap();
    assert!(timed.report.is_ok());
    assert!(timed.solver_calls >= 2);
    let calls = fake.calls.borrow();
    assert_eq!(calls[0], 1.0);
    // acceleration needs sqrt(9.21 / 7.5) = 1.108
    assert!(
        timed.time_scale > 1.10 && timed.time_scale < 1.13,
        "{}",
        timed.time_scale
    );
    assert_eq!(timed.trajectory.last().unwrap().q, to);
}

#[test]
fn toppra_infeasible_and_bad_input_are_errors_with_reasons() {
    let fake = FakeToppra {
        duration: 1.0,
        calls: RefCell::new(vec![]),
        status: ToppraStatus::Infeasible,
    };
    let err = parameterize_toppra(&fake, &[HOME, READY], &panda(), &ToppraOptions::default())
        .unwrap_err();
    assert_eq!(err.reason(), "timing:infeasible");
    let err = parameterize_toppra(&fake, &[], &panda(), &ToppraOptions::default()).unwrap_err();
    assert!(matches!(err, TimingError::NoWaypoints));
    let mut bad = READY;
    bad[5] = -1.0;
    let err = parameterize_toppra(
        &fake,
        &[HOME, READY, bad],
        &panda(),
        &ToppraOptions::default(),
    )
    .unwrap_err();
    assert!(
        matches!(err, TimingError::WaypointOutOfLimits { index: 2, .. }),
        "{err:?}"
    );
    assert!(err.to_string().contains("panda_joint6 = -1 rad"), "{err}");
    // Only the valid call reached the solver.
    assert_eq!(fake.calls.borrow().len(), 1);
}

#[test]
fn toppra_gives_up_after_max_solver_calls() {
    let mut to = HOME;
    to[1] += 1.05;
    let fake = FakeToppra {
        duration: 0.3,
        calls: RefCell::new(vec![]),
        status: ToppraStatus::Ok,
    };
    let options = ToppraOptions {
        max_solver_calls: 1,
        ..ToppraOptions::default()
    };
    let err = parameterize_toppra(&fake, &[HOME, to], &panda(), &options).unwrap_err();
    let TimingError::CheckFailed { report, time_scale } = &err else {
        panic!("{err:?}");
    };
    assert_eq!(*time_scale, 1.0);
    assert!(report.worst_ratio(Quantity::Velocity).unwrap() > 2.0);
}

#[test]
fn malformed_response_is_reported() {
    let resp = ToppraResponse {
        status: ToppraStatus::Ok,
        message: String::new(),
        t: vec![0.0, 0.01],
        q: vec![HOME.to_vec(), vec![0.0; 6]],
        qd: vec![vec![0.0; 7]; 2],
        qdd: vec![vec![0.0; 7]; 2],
        duration: 0.01,
        gridpoints: 2,
        timings: BTreeMap::new(),
    };
    let err = trajectory_from_response(&resp, GripperCommand::Open, None).unwrap_err();
    assert!(err.to_string().contains("q[1] has 6 values"), "{err}");
}

struct RecordingToppra(RefCell<Vec<ToppraRequest>>);

impl ToppraSolver for RecordingToppra {
    fn toppra(&self, request: &ToppraRequest) -> Result<ToppraResponse, SolverFailure> {
        self.0.borrow_mut().push(request.clone());
        Ok(ToppraResponse {
            status: ToppraStatus::Infeasible,
            message: "recorded".into(),
            t: vec![],
            q: vec![],
            qd: vec![],
            qdd: vec![],
            duration: 0.0,
            gridpoints: 0,
            timings: BTreeMap::new(),
        })
    }
}

#[test]
fn toppra_is_given_margined_limits_and_bad_margins_are_rejected() {
    let limits = panda();
    let solver = RecordingToppra(RefCell::new(vec![]));
    let options = ToppraOptions::default();
    let err = parameterize_toppra(&solver, &[HOME, READY], &limits, &options).unwrap_err();
    assert!(matches!(err, TimingError::Infeasible { .. }), "{err}");
    let sent = solver.0.borrow();
    for j in 0..ARM_DOF {
        assert!((sent[0].vel_limits[j] - 0.98 * limits.velocity[j]).abs() < 1e-12);
        assert!((sent[0].acc_limits[j] - 0.98 * limits.acceleration[j]).abs() < 1e-12);
    }
    for bad in [0.0, 1.5, f64::NAN] {
        let options = ToppraOptions {
            limit_margin: bad,
            ..ToppraOptions::default()
        };
        let err = parameterize_toppra(&solver, &[HOME, READY], &limits, &options).unwrap_err();
        assert!(
            matches!(
                err,
                TimingError::InvalidOption {
                    field: "limit_margin",
                    ..
                }
            ),
            "{err}"
        );
    }
}
