//! The planner's oracle for free-space search (collision checks timed and counted, the carried object's
//! upright condition projected and checked along edges), and the planner's own upright checks.

use std::time::Instant;

use nalgebra::{Isometry3, UnitQuaternion, Vector3};

use super::super::freespace::{self, ArmQ, CollisionOracle, ConstrainedOracle};
use super::failure::{PlanFailure, PlanSegment};
use super::planner::Planner;
use super::port::TaskBackend;

/// The backend as the free-space search's oracle, its checks and seconds counted for the planner.
pub(super) struct Oracle<'b, B: TaskBackend> {
    pub(super) backend: &'b mut B,
    pub(super) checks: usize,
    pub(super) collision_s: f64,
    /// Seconds in forward and inverse kinematics (the constraint's projection and edge checks).
    pub(super) kinematics_s: f64,
    /// The carried object's upright condition: `(tcp_from_object, tolerance_rad)`.
    pub(super) upright: Option<(Isometry3<f64>, f64)>,
}

/// Whether the object carried at `tcp_from_object` has its z axis within `tol` (rad) of the world's z
/// at every world-from-TCP pose.
fn upright_all(
    world_from_tcp: &[Isometry3<f64>],
    tcp_from_object: &Isometry3<f64>,
    tol: f64,
) -> bool {
    world_from_tcp.iter().all(|p| {
        let z = (p * tcp_from_object).rotation * Vector3::z();
        z.z >= tol.cos()
    })
}

/// A projected configuration is accepted as it is when the object's tilt is within this fraction of
/// the tolerance; beyond it the TCP is rotated to hold the object exactly upright and solved by IK.
const UPRIGHT_ACCEPT_FRACTION: f64 = 0.5;
/// The interpolation step (m of robot motion) at which the upright condition is checked along an edge
/// (the same as the transfer's final check, [`Planner::upright_ok`]).
const UPRIGHT_STEP_M: f64 = 0.02;

impl<B: TaskBackend> ConstrainedOracle for Oracle<'_, B> {
    fn project(&mut self, q: &ArmQ) -> Result<Option<ArmQ>, B::Error> {
        let Some((tcp_from_object, tol)) = self.upright else {
            return Ok(Some(*q));
        };
        let t = Instant::now();
        let r = self.project_upright(q, &tcp_from_object, tol);
        self.kinematics_s += t.elapsed().as_secs_f64();
        r
    }

    fn constraint_edge_ok(&mut self, a: &ArmQ, b: &ArmQ) -> Result<bool, B::Error> {
        let Some((tcp_from_object, tol)) = self.upright else {
            return Ok(true);
        };
        let t = Instant::now();
        let qs = freespace::interpolate(a, b, UPRIGHT_STEP_M);
        let poses = self.backend.tcp(&qs);
        self.kinematics_s += t.elapsed().as_secs_f64();
        Ok(upright_all(&poses?, &tcp_from_object, tol))
    }
}

impl<B: TaskBackend> Oracle<'_, B> {
    /// `q` itself when the object's tilt is within [`UPRIGHT_ACCEPT_FRACTION`] of `tol`; else the IK
    /// solution (seeded at `q`) of the TCP rotated about the object's origin so that the object's z axis
    /// is the world's; `None` when that IK does not converge.
    fn project_upright(
        &mut self,
        q: &ArmQ,
        tcp_from_object: &Isometry3<f64>,
        tol: f64,
    ) -> Result<Option<ArmQ>, B::Error> {
        let poses = self.backend.tcp(&[*q])?;
        let Some(world_from_tcp) = poses.first() else {
            return Ok(None);
        };
        let world_from_object = world_from_tcp * tcp_from_object;
        let z = world_from_object.rotation * Vector3::z();
        if z.z >= (tol * UPRIGHT_ACCEPT_FRACTION).cos() {
            return Ok(Some(*q));
        }
        let Some(fix) = UnitQuaternion::rotation_between(&z, &Vector3::z()) else {
            return Ok(None);
        };
        let upright = Isometry3::from_parts(
            world_from_object.translation,
            fix * world_from_object.rotation,
        );
        let target = upright * tcp_from_object.inverse();
        self.backend.project_ik(&target, q)
    }
}

impl<B: TaskBackend> CollisionOracle for Oracle<'_, B> {
    type Error = B::Error;
    fn free(&mut self, qs: &[ArmQ]) -> Result<Vec<bool>, B::Error> {
        let t = Instant::now();
        self.checks += qs.len();
        let r = self.backend.free(qs);
        self.collision_s += t.elapsed().as_secs_f64();
        r
    }

    fn edge_free(
        &mut self,
        a: &ArmQ,
        b: &ArmQ,
        max_step_m: f64,
    ) -> Result<(bool, usize), B::Error> {
        let t = Instant::now();
        let r = self.backend.path_clear(&[*a, *b], max_step_m);
        self.collision_s += t.elapsed().as_secs_f64();
        let (free, evaluations, _) = r?;
        self.checks += evaluations;
        Ok((free, evaluations))
    }
}

impl<B: TaskBackend> Planner<'_, B> {
    /// Whether the object carried at `tcp_from_object` stays within `tol` (rad) of upright along the
    /// transfer path `path`, interpolated at [`UPRIGHT_STEP_M`].
    pub(super) fn upright_ok(
        &mut self,
        subtask: &str,
        path: &[ArmQ],
        tcp_from_object: &Isometry3<f64>,
        tol: f64,
    ) -> Result<bool, PlanFailure> {
        let mut qs = Vec::new();
        for w in path.windows(2) {
            qs.extend(freespace::interpolate(&w[0], &w[1], UPRIGHT_STEP_M));
        }
        self.keeps_upright(subtask, PlanSegment::Transfer, &qs, tcp_from_object, tol)
    }

    /// Whether the object carried at `tcp_from_object` stays within `tol` of upright at every
    /// configuration of `qs` (true for none); the FK time counts as `ik`.
    pub(super) fn keeps_upright(
        &mut self,
        subtask: &str,
        segment: PlanSegment,
        qs: &[ArmQ],
        tcp_from_object: &Isometry3<f64>,
        tol: f64,
    ) -> Result<bool, PlanFailure> {
        if qs.is_empty() {
            return Ok(true);
        }
        let t = Instant::now();
        let poses = self
            .backend
            .tcp(qs)
            .map_err(|e| self.fault(subtask, segment, e))?;
        self.add_time("ik", t);
        Ok(upright_all(&poses, tcp_from_object, tol))
    }
}
