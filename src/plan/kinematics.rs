//! Forward kinematics, frame Jacobians and damped-least-squares pose IK of the Panda's arm, in Rust.
//!
//! The planner projects every RRT extension of an upright transfer onto the upright manifold: one FK and
//! often one IK solve per extension, tens of thousands per run, each of which would otherwise be a call
//! into Python. The chain is the one Pinocchio builds from the prepared URDF
//! (`knowdemo_bridge.kinematics.chain`), so both agree to rounding (tested against Pinocchio in
//! `tests/bridge_kinematics.rs`).
//!
//! Frames: configurations are the 7 arm angles (rad); poses are world-from-frame, the arm's base being the
//! world (as in the planning and simulation plants). The IK is the bridge's (`kinematics.ik`): solutions
//! kept [`LIMIT_MARGIN_RAD`] inside the joint limits, converged when the norm of the 6-D log error of
//! current-from-target is below the tolerance (metres and radians mixed); the step is the damped
//! least-squares step on the world-aligned error.

use nalgebra::{Isometry3, Matrix6, SMatrix, Translation3, Unit, UnitQuaternion, Vector3, Vector6};

use crate::plan::freespace::ArmQ;
use crate::robot::ARM_DOF;

/// How far (rad) IK solutions stay inside the joint limits (the bridge's `LIMIT_MARGIN_RAD`).
pub const LIMIT_MARGIN_RAD: f64 = 0.01;

/// A solve with [`IkOptions::stall`] stops, unsolved, once after this many iterations its error is above
/// [`STALL_RATIO`] times the error [`STALL_WINDOW`] iterations earlier (the bridge's rule: a target held
/// off by a joint limit plateaus while the full budget runs).
pub const STALL_AFTER: usize = 10;
/// See [`STALL_AFTER`].
pub const STALL_WINDOW: usize = 5;
/// See [`STALL_AFTER`].
pub const STALL_RATIO: f64 = 0.95;

/// The 6 x 7 Jacobian of a frame.
pub type ArmJacobian = SMatrix<f64, 6, ARM_DOF>;

/// What is wrong with a chain description.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ChainError {
    /// A field is missing or has the wrong shape.
    #[error("kinematic chain: {field}: {message}")]
    Field {
        /// JSON path of the field.
        field: String,
        /// What is wrong.
        message: String,
    },
}

/// One revolute joint of the chain.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmJoint {
    /// The joint's name.
    pub name: String,
    /// The joint frame in its parent joint's frame at zero angle.
    pub parent_from_joint: Isometry3<f64>,
    /// The rotation axis in the joint's frame.
    pub axis: Unit<Vector3<f64>>,
    /// Position limits (rad).
    pub lower: f64,
    /// See `lower`.
    pub upper: f64,
}

/// The arm's serial chain from the base (the world) to one frame (the TCP).
#[derive(Debug, Clone, PartialEq)]
pub struct ArmKinematics {
    /// The frame the kinematics is of.
    pub frame: String,
    /// The arm joints, base first.
    pub joints: Vec<ArmJoint>,
    /// The frame in the last joint's frame.
    pub joint_from_frame: Isometry3<f64>,
}

/// Parameters of one IK solve (the bridge's defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkOptions {
    /// Iteration budget.
    pub max_iters: usize,
    /// Convergence threshold on the 6-D log error's norm.
    pub tol: f64,
    /// Damping of the least-squares step.
    pub damping: f64,
    /// How far (rad) the solution stays inside the joint limits.
    pub limit_margin: f64,
    /// Whether a stalled solve stops early (see [`STALL_AFTER`]).
    pub stall: bool,
}

impl Default for IkOptions {
    fn default() -> Self {
        IkOptions {
            max_iters: 200,
            tol: 1e-4,
            damping: 1e-6,
            limit_margin: LIMIT_MARGIN_RAD,
            stall: false,
        }
    }
}

/// The result of one IK solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolution {
    /// The last iterate (within the limits less the margin).
    pub q: ArmQ,
    /// Whether the error fell below the tolerance.
    pub solved: bool,
    /// The 6-D log error's norm at the last evaluated iterate.
    pub error: f64,
    /// Iterations run.
    pub iterations: usize,
}

fn field(field: &str, message: impl Into<String>) -> ChainError {
    ChainError::Field {
        field: field.to_string(),
        message: message.into(),
    }
}

fn isometry_at(value: &serde_json::Value, path: &str) -> Result<Isometry3<f64>, ChainError> {
    let numbers: Option<Vec<f64>> = value
        .as_array()
        .map(|a| a.iter().filter_map(serde_json::Value::as_f64).collect());
    let Some(numbers) = numbers.filter(|n| n.len() == 16 && n.iter().all(|x| x.is_finite())) else {
        return Err(field(
            path,
            "expected 16 finite numbers (a row-major 4x4 matrix)",
        ));
    };
    let mut m = [0.0; 16];
    m.copy_from_slice(&numbers);
    Ok(crate::geometry::isometry_from_row_major(&m))
}

impl ArmKinematics {
    /// The chain from the bridge's `kinematics.chain` reply.
    pub fn from_json(value: &serde_json::Value) -> Result<ArmKinematics, ChainError> {
        let frame = value["frame"]
            .as_str()
            .ok_or_else(|| field("frame", "expected a string"))?
            .to_string();
        let Some(list) = value["joints"].as_array() else {
            return Err(field("joints", "expected an array"));
        };
        if list.len() != ARM_DOF {
            return Err(field(
                "joints",
                format!("expected {ARM_DOF} joints, got {}", list.len()),
            ));
        }
        let mut joints = Vec::with_capacity(ARM_DOF);
        for (i, j) in list.iter().enumerate() {
            let at = |k: &str| format!("joints[{i}].{k}");
            let axis: Vec<f64> = j["axis"]
                .as_array()
                .map(|a| a.iter().filter_map(serde_json::Value::as_f64).collect())
                .unwrap_or_default();
            let [x, y, z] = axis[..] else {
                return Err(field(&at("axis"), "expected 3 numbers"));
            };
            let axis = Unit::try_new(Vector3::new(x, y, z), 1e-9)
                .ok_or_else(|| field(&at("axis"), "is zero"))?;
            let lower = j["lower"]
                .as_f64()
                .ok_or_else(|| field(&at("lower"), "expected a number"))?;
            let upper = j["upper"]
                .as_f64()
                .ok_or_else(|| field(&at("upper"), "expected a number"))?;
            if lower > upper {
                return Err(field(&at("lower"), format!("{lower} > upper {upper}")));
            }
            joints.push(ArmJoint {
                name: j["name"].as_str().unwrap_or_default().to_string(),
                parent_from_joint: isometry_at(&j["parent_from_joint"], &at("parent_from_joint"))?,
                axis,
                lower,
                upper,
            });
        }
        Ok(ArmKinematics {
            frame,
            joints,
            joint_from_frame: isometry_at(&value["joint_from_frame"], "joint_from_frame")?,
        })
    }

    /// The world-from-frame pose at `q`.
    pub fn fk(&self, q: &ArmQ) -> Isometry3<f64> {
        let mut pose = Isometry3::identity();
        for (joint, angle) in self.joints.iter().zip(q) {
            pose = pose
                * joint.parent_from_joint
                * UnitQuaternion::from_axis_angle(&joint.axis, *angle);
        }
        pose * self.joint_from_frame
    }

    /// The world-from-frame pose at `q` and the frame's Jacobian in the world-aligned convention at the
    /// frame's origin (linear rows first): `d(position, rotation vector) / dq`.
    pub fn fk_jacobian(&self, q: &ArmQ) -> (Isometry3<f64>, ArmJacobian) {
        let mut pose = Isometry3::identity();
        let mut axes = [(Vector3::zeros(), Vector3::zeros()); ARM_DOF];
        for ((joint, angle), slot) in self.joints.iter().zip(q).zip(axes.iter_mut()) {
            pose *= joint.parent_from_joint;
            *slot = (
                pose.translation.vector,
                pose.rotation * joint.axis.into_inner(),
            );
            pose *= UnitQuaternion::from_axis_angle(&joint.axis, *angle);
        }
        let pose = pose * self.joint_from_frame;
        let origin = pose.translation.vector;
        let mut jac = ArmJacobian::zeros();
        for (i, (p, z)) in axes.iter().enumerate() {
            let linear = z.cross(&(origin - p));
            jac.fixed_view_mut::<3, 1>(0, i).copy_from(&linear);
            jac.fixed_view_mut::<3, 1>(3, i).copy_from(z);
        }
        (pose, jac)
    }

    /// Damped-least-squares pose IK of `target` (world-from-frame) from `seed`; an unsolved target is a
    /// result (`solved == false`), never an error.
    pub fn ik(&self, target: &Isometry3<f64>, seed: &ArmQ, options: &IkOptions) -> IkSolution {
        let (lower, upper) = self.limits(options.limit_margin);
        let clamp = |q: &mut ArmQ| {
            for ((v, lo), hi) in q.iter_mut().zip(&lower).zip(&upper) {
                *v = v.clamp(*lo, *hi);
            }
        };
        let mut q = *seed;
        clamp(&mut q);
        let mut error = f64::INFINITY;
        let mut history: Vec<f64> = Vec::new();
        let damped = Matrix6::identity() * options.damping;
        for it in 0..options.max_iters {
            let (pose, jac) = self.fk_jacobian(&q);
            let current_from_target = pose.inverse() * target;
            let err = log6(&current_from_target);
            error = err.norm();
            if error < options.tol {
                return IkSolution {
                    q,
                    solved: true,
                    error,
                    iterations: it,
                };
            }
            if options.stall
                && it >= STALL_AFTER
                && history
                    .get(it - STALL_WINDOW)
                    .is_some_and(|before| error > STALL_RATIO * before)
            {
                return IkSolution {
                    q,
                    solved: false,
                    error,
                    iterations: it,
                };
            }
            history.push(error);
            // Gauss-Newton on the log error, as the bridge's solver: d log6(pose^-1 target) / dq is
            // -Jlog6(target^-1 pose) times the frame's Jacobian in its own axes.
            let local = pose.rotation.inverse().to_rotation_matrix();
            let mut jac_local = jac;
            for i in 0..ARM_DOF {
                let lin = local * jac.fixed_view::<3, 1>(0, i).into_owned();
                let ang = local * jac.fixed_view::<3, 1>(3, i).into_owned();
                jac_local.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
                jac_local.fixed_view_mut::<3, 1>(3, i).copy_from(&ang);
            }
            let j = -(jlog6(&current_from_target.inverse()) * jac_local);
            let Some(inv) = (j * j.transpose() + damped).try_inverse() else {
                break;
            };
            let dq = -(j.transpose() * (inv * err));
            for (v, d) in q.iter_mut().zip(dq.iter()) {
                *v += d;
            }
            clamp(&mut q);
        }
        IkSolution {
            q,
            solved: false,
            error,
            iterations: options.max_iters,
        }
    }

    /// Joint limits less `margin` (rad).
    pub fn limits(&self, margin: f64) -> (ArmQ, ArmQ) {
        let mut lower = [0.0; ARM_DOF];
        let mut upper = [0.0; ARM_DOF];
        for ((j, lo), hi) in self.joints.iter().zip(&mut lower).zip(&mut upper) {
            *lo = j.lower + margin;
            *hi = j.upper - margin;
        }
        (lower, upper)
    }
}

/// SE(3) log of `m` as `(linear, angular)` (Pinocchio's `log6`): the twist whose exponential is `m`.
pub fn log6(m: &Isometry3<f64>) -> Vector6<f64> {
    let w = m.rotation.scaled_axis();
    let theta = w.norm();
    let p = m.translation.vector;
    let wx = w.cross_matrix();
    // V^-1 = I - W/2 + c W^2
    let c = inverse_coefficient(theta);
    let v = p - 0.5 * (wx * p) + c * (wx * (wx * p));
    Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
}

/// The Jacobian of [`log6`] at `m` for a perturbation on the right, `d log6(m exp6(d)) / dd` with
/// twists as `(linear, angular)` (Pinocchio's `Jlog6`): the inverse of SE(3)'s right Jacobian at
/// `log6(m)`.
pub fn jlog6(m: &Isometry3<f64>) -> Matrix6<f64> {
    let xi = log6(m);
    let rho = Vector3::new(xi[0], xi[1], xi[2]);
    let phi = Vector3::new(xi[3], xi[4], xi[5]);
    let theta = phi.norm();
    let w = phi.cross_matrix();
    let w2 = w * w;
    // SO(3)'s inverse right Jacobian: I + W/2 + c W^2
    let a = inverse_coefficient(theta);
    let jr_inv = nalgebra::Matrix3::identity() + 0.5 * w + a * w2;
    // SE(3)'s right Jacobian is [[Jr, Q], [0, Jr]] with Q = Q_left(-rho, -phi) (Barfoot's Q).
    let q = q_left(&(-rho), &(-phi));
    let mut out = Matrix6::zeros();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&jr_inv);
    out.fixed_view_mut::<3, 3>(3, 3).copy_from(&jr_inv);
    out.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-(jr_inv * q * jr_inv)));
    out
}

/// Below this angle (rad) the coefficients of [`log6`] and [`jlog6`] come from their series: the closed
/// forms cancel catastrophically near zero.
const SERIES_BELOW_RAD: f64 = 1e-2;

/// `1/theta^2 - cot(theta/2) / (2 theta)`, the `W^2` coefficient of SO(3)'s inverse Jacobians and of
/// `V^-1` (error below 1e-12 either side of [`SERIES_BELOW_RAD`]).
fn inverse_coefficient(theta: f64) -> f64 {
    let t2 = theta * theta;
    if theta < SERIES_BELOW_RAD {
        1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    } else {
        1.0 / t2 - 1.0 / (2.0 * theta * (theta / 2.0).tan())
    }
}

/// Barfoot's `Q(rho, phi)`, the coupling block of SE(3)'s left Jacobian.
fn q_left(rho: &Vector3<f64>, phi: &Vector3<f64>) -> nalgebra::Matrix3<f64> {
    let theta = phi.norm();
    let r = rho.cross_matrix();
    let p = phi.cross_matrix();
    let (c1, c2, c3) = if theta < SERIES_BELOW_RAD {
        let t2 = theta * theta;
        let t4 = t2 * t2;
        (
            1.0 / 6.0 - t2 / 120.0 + t4 / 5040.0,
            1.0 / 24.0 - t2 / 720.0 + t4 / 40320.0,
            1.0 / 120.0 - t2 / 2520.0 + t4 / 120960.0,
        )
    } else {
        let (s, c) = theta.sin_cos();
        let t2 = theta * theta;
        (
            (theta - s) / (t2 * theta),
            (t2 + 2.0 * c - 2.0) / (2.0 * t2 * t2),
            (2.0 * theta - 3.0 * s + theta * c) / (2.0 * t2 * t2 * theta),
        )
    };
    0.5 * r
        + c1 * (p * r + r * p + p * r * p)
        + c2 * (p * p * r + r * p * p - 3.0 * p * r * p)
        + c3 * (p * r * p * p + p * p * r * p)
}

/// SE(3)'s exponential of the twist `(linear, angular)`.
pub fn exp6(twist: &Vector6<f64>) -> Isometry3<f64> {
    let v = Vector3::new(twist[0], twist[1], twist[2]);
    let w = Vector3::new(twist[3], twist[4], twist[5]);
    let theta = w.norm();
    let wx = w.cross_matrix();
    let (b, c) = if theta < SERIES_BELOW_RAD {
        let t2 = theta * theta;
        (
            0.5 - t2 / 24.0 + t2 * t2 / 720.0,
            1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0,
        )
    } else {
        let t2 = theta * theta;
        (
            (1.0 - theta.cos()) / t2,
            (theta - theta.sin()) / (t2 * theta),
        )
    };
    let vmat = nalgebra::Matrix3::identity() + b * wx + c * wx * wx;
    pose(vmat * v, w)
}

/// An isometry from a rotation vector and a translation (tests and callers building targets).
pub fn pose(translation: Vector3<f64>, rotation_vector: Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(translation),
        UnitQuaternion::from_scaled_axis(rotation_vector),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The prepared Panda's chain as the URDF gives it (the same numbers `kinematics.chain` reports).
    pub(crate) fn panda() -> ArmKinematics {
        let half = std::f64::consts::FRAC_PI_2;
        let x = |xyz: [f64; 3], roll: f64| {
            Isometry3::from_parts(
                Translation3::new(xyz[0], xyz[1], xyz[2]),
                UnitQuaternion::from_euler_angles(roll, 0.0, 0.0),
            )
        };
        let origins = [
            ([0.0, 0.0, 0.333], 0.0),
            ([0.0, 0.0, 0.0], -half),
            ([0.0, -0.316, 0.0], half),
            ([0.0825, 0.0, 0.0], half),
            ([-0.0825, 0.384, 0.0], -half),
            ([0.0, 0.0, 0.0], half),
            ([0.088, 0.0, 0.0], half),
        ];
        let limits = [
            (-2.8973, 2.8973),
            (-1.7628, 1.7628),
            (-2.8973, 2.8973),
            (-3.0718, -0.0698),
            (-2.8973, 2.8973),
            (-0.0175, 3.7525),
            (-2.8973, 2.8973),
        ];
        let joints = origins
            .iter()
            .zip(limits)
            .enumerate()
            .map(|(i, ((xyz, roll), (lower, upper)))| ArmJoint {
                name: format!("panda_joint{}", i + 1),
                parent_from_joint: x(*xyz, *roll),
                axis: Vector3::z_axis(),
                lower,
                upper,
            })
            .collect();
        // link8 at 0.107 along z, the hand turned -45 deg about z, the TCP 0.1034 further along z
        let joint_from_frame = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.107 + 0.1034),
            UnitQuaternion::from_euler_angles(0.0, 0.0, -std::f64::consts::FRAC_PI_4),
        );
        ArmKinematics {
            frame: "panda_hand_tcp".into(),
            joints,
            joint_from_frame,
        }
    }

    fn random_q(arm: &ArmKinematics, rng: &mut ChaCha8Rng) -> ArmQ {
        let (lo, hi) = arm.limits(0.05);
        std::array::from_fn(|i| rng.random_range(lo[i]..hi[i]))
    }

    #[test]
    fn home_pose_is_the_known_one() {
        // At q = 0 the Panda stands straight up with the flange at 0.333 + 0.316 + 0.384 - 0.107 - 0.1034
        // (the hand points down after joint 6's and 7's offsets) and 0.088 forward.
        let arm = panda();
        let p = arm.fk(&[0.0; 7]);
        let t = p.translation.vector;
        assert!((t.x - 0.088).abs() < 1e-12, "{t}");
        assert!(t.y.abs() < 1e-12, "{t}");
        assert!(
            (t.z - (0.333 + 0.316 + 0.384 - 0.107 - 0.1034)).abs() < 1e-12,
            "{t}"
        );
        // the TCP's z axis points down
        let z = p.rotation * Vector3::z();
        assert!((z + Vector3::z()).norm() < 1e-12, "{z}");
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let arm = panda();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..20 {
            let q = random_q(&arm, &mut rng);
            let (p0, jac) = arm.fk_jacobian(&q);
            assert!(
                (p0.to_homogeneous() - arm.fk(&q).to_homogeneous())
                    .abs()
                    .max()
                    < 1e-12
            );
            let h = 1e-7;
            for i in 0..ARM_DOF {
                let mut qp = q;
                qp[i] += h;
                let p1 = arm.fk(&qp);
                let dp = (p1.translation.vector - p0.translation.vector) / h;
                let dr = (p1.rotation * p0.rotation.inverse()).scaled_axis() / h;
                let col = jac.column(i);
                for k in 0..3 {
                    assert!((col[k] - dp[k]).abs() < 1e-5, "linear {i} {k}");
                    assert!((col[3 + k] - dr[k]).abs() < 1e-5, "angular {i} {k}");
                }
            }
        }
    }

    fn random_twist(rng: &mut ChaCha8Rng, max_angle: f64) -> Vector6<f64> {
        let mut t = Vector6::zeros();
        for k in 0..6 {
            let r = if k < 3 { 1.0 } else { max_angle };
            t[k] = rng.random_range(-r..r);
        }
        t
    }

    #[test]
    fn log6_inverts_the_exponential() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..50 {
            let twist = random_twist(&mut rng, 1.5);
            let log = log6(&exp6(&twist));
            assert!((log - twist).abs().max() < 1e-9, "{log} vs {twist}");
        }
        // a pure translation's log is the translation; a tiny rotation stays accurate
        let t = log6(&Isometry3::translation(0.1, 0.2, 0.3));
        assert!((t - Vector6::new(0.1, 0.2, 0.3, 0.0, 0.0, 0.0)).norm() < 1e-15);
        let small = Vector6::new(0.3, -0.2, 0.1, 1e-7, -2e-7, 3e-7);
        assert!((log6(&exp6(&small)) - small).abs().max() < 1e-12);
    }

    #[test]
    fn jlog6_is_the_derivative_of_log6_on_the_right() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let h = 1e-6;
        for n in 0..50 {
            // the last few near the identity, where the series branches are used
            let scale = if n < 45 { 1.5 } else { 1e-4 };
            let m = exp6(&random_twist(&mut rng, scale));
            let jac = jlog6(&m);
            for k in 0..6 {
                let mut d = Vector6::zeros();
                d[k] = h;
                let plus = log6(&(m * exp6(&d)));
                d[k] = -h;
                let minus = log6(&(m * exp6(&d)));
                let fd = (plus - minus) / (2.0 * h);
                let diff = (fd - jac.column(k)).abs().max();
                assert!(diff < 1e-6, "column {k} of sample {n}: {diff}");
            }
        }
    }

    #[test]
    fn ik_reaches_reachable_targets_within_the_margin() {
        let arm = panda();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (lo, hi) = arm.limits(LIMIT_MARGIN_RAD);
        let mut solved = 0;
        for _ in 0..100 {
            let goal = random_q(&arm, &mut rng);
            let target = arm.fk(&goal);
            // a seed near the goal, as projections and sequential IK have
            let seed: ArmQ = std::array::from_fn(|i| goal[i] + rng.random_range(-0.2..0.2));
            let sol = arm.ik(&target, &seed, &IkOptions::default());
            assert!(sol
                .q
                .iter()
                .zip(&lo)
                .zip(&hi)
                .all(|((v, l), h)| v >= l && v <= h));
            if sol.solved {
                solved += 1;
                let err = log6(&(arm.fk(&sol.q).inverse() * target)).norm();
                assert!(err < 1e-4 && (err - sol.error).abs() < 1e-12, "{err}");
            }
        }
        assert!(solved >= 95, "{solved}/100 solved");
    }

    #[test]
    fn unreachable_targets_are_unsolved_and_stall_stops_them_early() {
        let arm = panda();
        let far = Isometry3::translation(2.0, 0.0, 0.5);
        let seed = [0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.8];
        let full = arm.ik(&far, &seed, &IkOptions::default());
        assert!(!full.solved && full.error > 1.0);
        assert_eq!(full.iterations, 200);
        let stalled = arm.ik(
            &far,
            &seed,
            &IkOptions {
                stall: true,
                ..IkOptions::default()
            },
        );
        assert!(!stalled.solved);
        assert!(stalled.iterations < 50, "{}", stalled.iterations);
    }

    #[test]
    fn chains_parse_and_bad_ones_name_the_field() {
        let arm = panda();
        let joints: Vec<serde_json::Value> = arm
            .joints
            .iter()
            .map(|j| {
                serde_json::json!({
                    "name": j.name,
                    "parent_from_joint": crate::geometry::row_major_from_isometry(&j.parent_from_joint).to_vec(),
                    "axis": [0.0, 0.0, 1.0],
                    "lower": j.lower,
                    "upper": j.upper,
                })
            })
            .collect();
        let mut value = serde_json::json!({
            "frame": "panda_hand_tcp",
            "joints": joints,
            "joint_from_frame": crate::geometry::row_major_from_isometry(&arm.joint_from_frame).to_vec(),
        });
        let parsed = ArmKinematics::from_json(&value).expect("parses");
        let q = [0.3, -0.4, 0.2, -2.0, 0.1, 1.7, 0.5];
        assert!(
            (parsed.fk(&q).to_homogeneous() - arm.fk(&q).to_homogeneous())
                .abs()
                .max()
                < 1e-12
        );
        value["joints"][2]["axis"] = serde_json::json!([0.0, 0.0]);
        let err = ArmKinematics::from_json(&value).unwrap_err();
        assert_eq!(
            err.to_string(),
            "kinematic chain: joints[2].axis: expected 3 numbers"
        );
        value["joints"] = serde_json::json!([]);
        assert!(ArmKinematics::from_json(&value)
            .unwrap_err()
            .to_string()
            .contains("expected 7 joints"));
    }
}
