//! Kinematics and collision of the real Panda through the bridge (Pinocchio, coal, Drake).

use knowdemo::backend::{Backend, Shape, WorldObject};
use nalgebra::Isometry3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use knowdemo::robot::{HAND_TO_TCP_M, HOME, POSITION_MAX_RAD as UPPER, POSITION_MIN_RAD as LOWER};

fn backend() -> Backend {
    Backend::start().unwrap_or_else(|e| panic!("bridge must start (run scripts/setup): {e}"))
}

/// Pinocchio's world-from-TCP pose at each configuration.
fn tcp_poses(b: &Backend, qs: &[[f64; 7]]) -> Vec<Isometry3<f64>> {
    b.fk(&["panda_hand_tcp"], qs)
        .unwrap()
        .into_iter()
        .map(|p| p[0])
        .collect()
}

fn random_q(rng: &mut ChaCha8Rng) -> [f64; 7] {
    std::array::from_fn(|i| rng.random_range(LOWER[i]..UPPER[i]))
}

#[test]
fn pinocchio_and_drake_forward_kinematics_agree_within_1e9() {
    let b = backend();
    let a = b
        .call_json(
            "drake.agreement",
            "drake_robot",
            "agreement",
            &serde_json::json!({"n": 200, "seed": 7}),
        )
        .unwrap();
    let dt = a["max_translation_m"].as_f64().unwrap();
    let dr = a["max_rotation"].as_f64().unwrap();
    assert!(dt < 1e-9, "translation difference {dt}");
    assert!(dr < 1e-9, "rotation difference {dr}");
    assert_eq!(
        a["drake_actuators"], 9,
        "the prepared URDF must give Drake one actuator per joint"
    );
}

#[test]
fn fk_is_batched_per_configuration_and_frame() {
    let b = backend();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let qs: Vec<[f64; 7]> = (0..5).map(|_| random_q(&mut rng)).collect();
    let poses = b.fk(&["panda_hand", "panda_hand_tcp"], &qs).unwrap();
    assert_eq!(poses.len(), 5);
    for p in &poses {
        assert_eq!(p.len(), 2);
        // The URDF's TCP is the robot module's offset beyond the hand along the hand's z axis.
        let hand_from_tcp = p[0].inverse() * p[1];
        assert!(
            (hand_from_tcp.translation.vector - nalgebra::Vector3::new(0.0, 0.0, HAND_TO_TCP_M))
                .norm()
                < 1e-12
        );
    }
    // Each configuration's pose is its own: a batch equals single calls.
    let single = b.fk(&["panda_hand_tcp"], &qs[3..4]).unwrap();
    assert!((single[0][0].translation.vector - poses[3][1].translation.vector).norm() < 1e-12);
}

#[test]
fn ik_reaches_poses_that_fk_produced() {
    let b = backend();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let goals: Vec<[f64; 7]> = (0..20)
        .map(|_| {
            std::array::from_fn(|i| {
                (HOME[i] + rng.random_range(-0.4..0.4)).clamp(LOWER[i], UPPER[i])
            })
        })
        .collect();
    let targets = tcp_poses(&b, &goals);
    let seeds = vec![HOME; targets.len()];
    let sols = b.ik("panda_hand_tcp", &targets, &seeds).unwrap();
    let solved: Vec<[f64; 7]> = sols.iter().filter(|s| s.1).map(|s| s.0).collect();
    assert!(solved.len() >= 18, "only {} of 20 solved", solved.len());
    for (q, ok) in &sols {
        for i in 0..7 {
            assert!(
                q[i] >= LOWER[i] - 1e-9 && q[i] <= UPPER[i] + 1e-9,
                "joint {i} outside limits"
            );
        }
        if *ok {
            let reached = b.fk(&["panda_hand_tcp"], &[*q]).unwrap()[0][0];
            let target = targets[sols.iter().position(|s| s.0 == *q).unwrap()];
            assert!((reached.translation.vector - target.translation.vector).norm() < 1e-3);
        }
    }
}

#[test]
fn collision_with_world_boxes_and_self() {
    let b = backend();
    let table = WorldObject {
        name: "table".into(),
        shape: Shape::Box {
            size: [2.0, 2.0, 0.1],
        },
        pose: [0.0, 0.0, -0.051, 1.0, 0.0, 0.0, 0.0],
    };
    let pairs = b.set_world(std::slice::from_ref(&table)).unwrap();
    assert!(
        pairs > 44,
        "self pairs (44 after the SRDF) plus world pairs, got {pairs}"
    );
    // Home is free; leaning far forward and down drives the hand through the table.
    let mut down = HOME;
    down[1] = 1.7;
    down[3] = -0.3;
    let hits = b.in_collision(&[HOME, down]).unwrap();
    assert_eq!(hits, vec![false, true]);
    let d = b.min_distance(&[HOME]).unwrap();
    assert!(d[0] > 0.01, "home clearance {}", d[0]);
    // A box around the hand at home collides; removing it frees the configuration again.
    let tcp = b.fk(&["panda_hand"], &[HOME]).unwrap()[0][0]
        .translation
        .vector;
    let block = WorldObject {
        name: "block".into(),
        shape: Shape::Box {
            size: [0.1, 0.1, 0.1],
        },
        pose: [tcp.x, tcp.y, tcp.z, 1.0, 0.0, 0.0, 0.0],
    };
    b.set_world(&[table.clone(), block]).unwrap();
    assert_eq!(b.in_collision(&[HOME]).unwrap(), vec![true]);
    b.set_world(&[table]).unwrap();
    assert_eq!(b.in_collision(&[HOME]).unwrap(), vec![false]);
}

/// The planner's Rust kinematics (`knowdemo::plan::kinematics`) on the chain the bridge reports.
fn rust_arm() -> knowdemo::plan::kinematics::ArmKinematics {
    knowdemo::backend::planning::DrakeTaskBackend::start()
        .expect("bridge")
        .arm()
        .clone()
}

#[test]
fn rust_forward_kinematics_and_jacobians_match_pinocchio() {
    let b = backend();
    let arm = rust_arm();
    assert_eq!(arm.frame, "panda_hand_tcp");
    let (lower, upper) = arm.limits(0.0);
    assert_eq!(lower, LOWER);
    assert_eq!(upper, UPPER);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let qs: Vec<[f64; 7]> = (0..200).map(|_| random_q(&mut rng)).collect();
    let poses = b.fk(&["panda_hand_tcp"], &qs).unwrap();
    let flat: Vec<f64> = qs.iter().flatten().copied().collect();
    let jacobians =
        knowdemo_ffi::kinematics::jacobian(b.bridge(), "panda_hand_tcp", &flat, 7).unwrap();
    for (n, q) in qs.iter().enumerate() {
        let (pose, jac) = arm.fk_jacobian(q);
        let diff = (pose.to_homogeneous() - poses[n][0].to_homogeneous())
            .abs()
            .max();
        assert!(diff < 1e-12, "configuration {n}: pose differs by {diff}");
        // Pinocchio's LOCAL_WORLD_ALIGNED Jacobian, 6 x 9 row-major (the fingers' columns are zero)
        let pin = &jacobians[n * 54..(n + 1) * 54];
        for r in 0..6 {
            for c in 0..7 {
                let d = (jac[(r, c)] - pin[r * 9 + c]).abs();
                assert!(d < 1e-12, "configuration {n}: J[{r},{c}] differs by {d}");
            }
        }
    }
}

#[test]
fn rust_ik_solves_what_pinocchio_solves() {
    use knowdemo::plan::kinematics::{log6, IkOptions};
    let b = backend();
    let arm = rust_arm();
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let goals: Vec<[f64; 7]> = (0..100).map(|_| random_q(&mut rng)).collect();
    let seeds: Vec<[f64; 7]> = goals
        .iter()
        .map(|g| std::array::from_fn(|i| g[i] + rng.random_range(-0.3..0.3)))
        .collect();
    let targets = tcp_poses(&b, &goals);
    let pin = b.ik("panda_hand_tcp", &targets, &seeds).unwrap();
    let (mut rust_solved, mut pin_solved, mut same) = (0, 0, 0);
    for ((target, seed), (pin_q, pin_ok)) in targets.iter().zip(&seeds).zip(&pin) {
        let sol = arm.ik(target, seed, &IkOptions::default());
        pin_solved += usize::from(*pin_ok);
        if sol.solved {
            rust_solved += 1;
            // Pinocchio's FK of the Rust solution reaches the target.
            let reached = b.fk(&["panda_hand_tcp"], &[sol.q]).unwrap()[0][0];
            let err = log6(&(reached.inverse() * target)).norm();
            assert!(err < 1e-4, "solution error {err}");
        }
        // The same iteration as the bridge's solver: the same solution, to rounding.
        let d = sol
            .q
            .iter()
            .zip(pin_q)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        same += usize::from(sol.solved == *pin_ok && d < 1e-9);
    }
    assert!(
        same >= 98,
        "{same}/100 solves match Pinocchio's to 1e-9 rad"
    );
    assert!(pin_solved >= 90, "Pinocchio solved {pin_solved}/100");
    assert!(
        rust_solved + 2 >= pin_solved,
        "Rust solved {rust_solved}/100, Pinocchio {pin_solved}/100"
    );
}
