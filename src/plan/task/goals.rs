//! Free-space goals: collision-free IK solutions of a target pose from local seeds and, failing those,
//! from seeds spread over the joint range.

use std::time::Instant;

use nalgebra::Isometry3;

use super::super::freespace::{ArmQ, JointBox};
use super::failure::{fail, FailureReason, PlanFailure, PlanSegment};
use super::planner::Planner;
use super::port::TaskBackend;
use crate::robot::HOME;

impl<B: TaskBackend> Planner<'_, B> {
    /// IK for a free-space goal: collision-free solutions from several seeds, the closest to `self.q`.
    pub(super) fn goal_q(
        &mut self,
        subtask: &str,
        segment: PlanSegment,
        target: &Isometry3<f64>,
    ) -> Result<ArmQ, PlanFailure> {
        let qs = self.goal_qs(subtask, segment, target)?;
        qs.first()
            .copied()
            .ok_or_else(|| fail(subtask, segment, FailureReason::GoalInCollision))
    }

    /// Whether `target` has an IK solution (collisions aside) from the local seeds or, failing those,
    /// from seeds spread over the joint range.
    pub(super) fn reachable(
        &mut self,
        subtask: &str,
        segment: PlanSegment,
        target: &Isometry3<f64>,
    ) -> Result<bool, PlanFailure> {
        for batch in [
            vec![self.q, HOME, self.mid_q()],
            spread_seeds(&self.bounds, SPREAD_IK_SEEDS),
        ] {
            if self
                .ik_solve(subtask, segment, target, &batch)?
                .iter()
                .any(|s| s.1)
            {
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// The middle of the sampling box (an IK seed).
    fn mid_q(&self) -> ArmQ {
        std::array::from_fn(|i| 0.5 * (self.bounds.lower[i] + self.bounds.upper[i]))
    }

    /// IK of `target` from each of `seeds`, timed under `ik`.
    fn ik_solve(
        &mut self,
        subtask: &str,
        segment: PlanSegment,
        target: &Isometry3<f64>,
        seeds: &[ArmQ],
    ) -> Result<Vec<(ArmQ, bool)>, PlanFailure> {
        let t = Instant::now();
        let sols = self
            .backend
            .ik_seeds(target, seeds)
            .map_err(|e| self.fault(subtask, segment, e))?;
        self.add_time("ik", t);
        Ok(sols)
    }

    /// The collision-free IK solutions of a free-space goal from several seeds, closest to `self.q`
    /// first (not empty). Errors: `ik` (none converged), `goal_in_collision`, or a fault.
    pub(super) fn goal_qs(
        &mut self,
        subtask: &str,
        segment: PlanSegment,
        target: &Isometry3<f64>,
    ) -> Result<Vec<ArmQ>, PlanFailure> {
        let mut seeds = vec![self.q, HOME, self.mid_q()];
        for k in 0..4 {
            let s = (k as f64 + 1.0) * 0.35;
            seeds.push(std::array::from_fn(|i| {
                (self.q[i] + if i % 2 == k % 2 { s } else { -s })
                    .clamp(self.bounds.lower[i], self.bounds.upper[i])
            }));
        }
        let mut reason = FailureReason::Ik;
        // The local seeds first; when none gives a collision-free solution, seeds spread over the whole
        // joint range (near the edge of the workspace, or where the nearby solution collides, the
        // solution is often in another branch: a roll of the wrist, the elbow the other way).
        for batch in [seeds, spread_seeds(&self.bounds, SPREAD_IK_SEEDS)] {
            let sols = self.ik_solve(subtask, segment, target, &batch)?;
            let mut solved: Vec<ArmQ> = sols.into_iter().filter(|s| s.1).map(|s| s.0).collect();
            if solved.is_empty() {
                continue;
            }
            let t = Instant::now();
            let free = self
                .backend
                .free(&solved)
                .map_err(|e| self.fault(subtask, segment, e))?;
            self.add_time("collision", t);
            self.checks += solved.len();
            let q0 = self.q;
            let dist = |q: &ArmQ| (0..7).map(|i| (q[i] - q0[i]).powi(2)).sum::<f64>();
            let mut ok: Vec<ArmQ> = solved
                .drain(..)
                .zip(free)
                .filter(|(_, f)| *f)
                .map(|(q, _)| q)
                .collect();
            ok.sort_by(|a, b| dist(a).total_cmp(&dist(b)));
            ok.dedup_by(|a, b| (0..7).all(|i| (a[i] - b[i]).abs() < 1e-3));
            if !ok.is_empty() {
                return Ok(ok);
            }
            reason = FailureReason::GoalInCollision;
        }
        Err(fail(subtask, segment, reason))
    }
}

/// How many IK seeds spread over the joint range a free-space goal tries when the local seeds fail.
const SPREAD_IK_SEEDS: usize = 24;

/// `n` arm configurations spread over `bounds` by a Halton sequence (bases 2, 3, 5, ... 17), the same
/// every time: deterministic seeds that cover the joint range evenly.
fn spread_seeds(bounds: &JointBox, n: usize) -> Vec<ArmQ> {
    const BASES: [u64; 7] = [2, 3, 5, 7, 11, 13, 17];
    (1..=n as u64)
        .map(|k| {
            std::array::from_fn(|i| {
                let (mut f, mut x, mut r) = (1.0, 0.0, k);
                while r > 0 {
                    f /= BASES[i] as f64;
                    x += f * (r % BASES[i]) as f64;
                    r /= BASES[i];
                }
                bounds.lower[i] + x * (bounds.upper[i] - bounds.lower[i])
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_seeds_are_distinct_inside_the_bounds_and_cover_them() {
        let bounds = JointBox {
            lower: [-2.0, -1.0, -2.0, -3.0, -2.0, 0.0, -2.0],
            upper: [2.0, 1.0, 2.0, -0.1, 2.0, 3.7, 2.0],
        };
        let seeds = spread_seeds(&bounds, SPREAD_IK_SEEDS);
        assert_eq!(seeds.len(), SPREAD_IK_SEEDS);
        assert_eq!(seeds, spread_seeds(&bounds, SPREAD_IK_SEEDS));
        for i in 0..7 {
            let (lo, hi) = (bounds.lower[i], bounds.upper[i]);
            assert!(seeds.iter().all(|q| q[i] > lo && q[i] < hi));
            // Both halves of every joint's range get seeds.
            let mid = 0.5 * (lo + hi);
            let below = seeds.iter().filter(|q| q[i] < mid).count();
            assert!(
                (6..=18).contains(&below),
                "joint {i}: {below} below the middle"
            );
        }
        for (a, q) in seeds.iter().enumerate() {
            for p in &seeds[a + 1..] {
                assert!((0..7).any(|i| (q[i] - p[i]).abs() > 1e-6));
            }
        }
    }
}
