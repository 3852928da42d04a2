//! Timed joint trajectories of the Panda: samples of joint position, velocity and acceleration with a gripper
//! command and an optional segment label each, and their JSON and CSV forms.
//!
//! Units: seconds, radians, rad/s, rad/s², metres. Joint arrays are ordered as
//! [`JOINT_NAMES`](crate::robot::JOINT_NAMES). End-effector poses in the CSV are `world_from_tcp` (the
//! `panda_hand_tcp` frame in the world frame `W` = `panda_link0`): position in metres and a unit quaternion.

use std::fmt::Write as _;

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

use super::limits::JointVector;
use crate::robot::{ARM_DOF, GRIPPER_MAX_WIDTH_M};

/// What the gripper is told to do at a sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum GripperCommand {
    /// Move the fingers to this opening, m.
    Width { width_m: f64 },
    /// Open fully.
    Open,
    /// Close (grasp) until the fingers stop.
    Close,
}

impl GripperCommand {
    /// The commanded opening, m: [`GRIPPER_MAX_WIDTH_M`] for `Open`, 0 for `Close`. This is the number
    /// in the CSV's `gripper` column.
    pub fn width_m(&self) -> f64 {
        match self {
            GripperCommand::Width { width_m } => *width_m,
            GripperCommand::Open => GRIPPER_MAX_WIDTH_M,
            GripperCommand::Close => 0.0,
        }
    }
}

/// Which part of a manipulation a sample belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SegmentKind {
    /// A free-space move between interactions.
    Transit,
    /// Approach towards a pre-grasp or pre-contact pose.
    Approach,
    PreGrasp,
    Grasp,
    Lift,
    Transfer,
    Place,
    Release,
    Withdraw,
    Push,
    /// Moving an articulated part while grasping it (a drawer, a door).
    Articulate,
    Retreat,
    /// Standing still (for example while the gripper closes).
    Hold,
}

impl SegmentKind {
    /// The snake_case name (as in JSON and the CSV's `segment` column).
    pub fn as_str(&self) -> &'static str {
        match self {
            SegmentKind::Transit => "transit",
            SegmentKind::Approach => "approach",
            SegmentKind::PreGrasp => "pre_grasp",
            SegmentKind::Grasp => "grasp",
            SegmentKind::Lift => "lift",
            SegmentKind::Transfer => "transfer",
            SegmentKind::Place => "place",
            SegmentKind::Release => "release",
            SegmentKind::Withdraw => "withdraw",
            SegmentKind::Push => "push",
            SegmentKind::Articulate => "articulate",
            SegmentKind::Retreat => "retreat",
            SegmentKind::Hold => "hold",
        }
    }
}

/// One sample of a timed trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectorySample {
    /// Time since the start of the trajectory, s.
    pub time_s: f64,
    /// Joint positions, rad.
    pub q: JointVector,
    /// Joint velocities, rad/s.
    pub qd: JointVector,
    /// Joint accelerations, rad/s².
    pub qdd: JointVector,
    pub gripper: GripperCommand,
    /// The segment this sample belongs to, when labelled.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub segment: Option<SegmentKind>,
}

/// A timed joint trajectory: samples in time order (verify with [`check_trajectory`](super::check)).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointTrajectory {
    pub samples: Vec<TrajectorySample>,
}

/// Errors of trajectory serialisation and assembly.
#[derive(Debug, thiserror::Error)]
pub enum TrajectoryError {
    /// The end-effector poses given for the CSV are not one per sample.
    #[error("{poses} end-effector poses given for {samples} samples")]
    PoseCount { poses: usize, samples: usize },
    /// The JSON does not describe a trajectory.
    #[error("trajectory JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// Writing failed.
    #[error("writing the trajectory: {0}")]
    Io(#[from] std::io::Error),
}

impl JointTrajectory {
    /// A trajectory of these samples.
    pub fn new(samples: Vec<TrajectorySample>) -> Self {
        Self { samples }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Time of the last sample minus time of the first, s (0 when empty).
    pub fn duration_s(&self) -> f64 {
        match (self.samples.first(), self.samples.last()) {
            (Some(a), Some(b)) => b.time_s - a.time_s,
            _ => 0.0,
        }
    }

    /// The first sample, if any.
    pub fn first(&self) -> Option<&TrajectorySample> {
        self.samples.first()
    }

    /// The last sample, if any.
    pub fn last(&self) -> Option<&TrajectorySample> {
        self.samples.last()
    }

    /// Sets every sample's gripper command.
    pub fn set_gripper(&mut self, gripper: GripperCommand) {
        for s in &mut self.samples {
            s.gripper = gripper;
        }
    }

    /// Labels every sample with `segment`.
    pub fn set_segment(&mut self, segment: Option<SegmentKind>) {
        for s in &mut self.samples {
            s.segment = segment;
        }
    }

    /// Appends `next` after this trajectory: `next`'s times are shifted so that its first sample falls on
    /// this trajectory's last time, and that first sample is dropped (it repeats the junction; `next` should
    /// start where this one ends). When this trajectory is empty, `next` is taken as it is.
    pub fn append(&mut self, next: &JointTrajectory) {
        let Some(last) = self.samples.last() else {
            self.samples = next.samples.clone();
            return;
        };
        let Some(first) = next.samples.first() else {
            return;
        };
        let offset = last.time_s - first.time_s;
        self.samples
            .extend(next.samples.iter().skip(1).map(|s| TrajectorySample {
                time_s: s.time_s + offset,
                ..s.clone()
            }));
    }

    /// The trajectory as pretty JSON (`{"samples": [...]}`).
    pub fn to_json(&self) -> Result<String, TrajectoryError> {
        Ok(serde_json::to_string_pretty(self)?)
    }

    /// Parses the JSON written by [`JointTrajectory::to_json`].
    ///
    /// Errors: [`TrajectoryError::Json`] with the line and column of the problem.
    pub fn from_json(text: &str) -> Result<Self, TrajectoryError> {
        Ok(serde_json::from_str(text)?)
    }

    /// The CSV header: `time,q1..q7,qd1..qd7,qdd1..qdd7,gripper`, then `segment` when any sample is
    /// labelled, then `x,y,z,qw,qx,qy,qz` when poses are given.
    pub fn csv_header(&self, with_poses: bool) -> String {
        let mut cols = vec!["time".to_string()];
        for prefix in ["q", "qd", "qdd"] {
            cols.extend((1..=ARM_DOF).map(|i| format!("{prefix}{i}")));
        }
        cols.push("gripper".into());
        if self.has_segments() {
            cols.push("segment".into());
        }
        if with_poses {
            cols.extend(["x", "y", "z", "qw", "qx", "qy", "qz"].map(String::from));
        }
        cols.join(",")
    }

    fn has_segments(&self) -> bool {
        self.samples.iter().any(|s| s.segment.is_some())
    }

    /// The trajectory as CSV (header as [`JointTrajectory::csv_header`], one row per sample, `\n` line ends).
    /// `gripper` is the commanded width in metres ([`GripperCommand::width_m`]); `segment` is empty for
    /// unlabelled samples; `world_from_tcp`, when given, must hold one pose per sample. Numbers are written
    /// in Rust's shortest round-trip form.
    ///
    /// Errors: [`TrajectoryError::PoseCount`] when the poses are not one per sample.
    pub fn to_csv(
        &self,
        world_from_tcp: Option<&[Isometry3<f64>]>,
    ) -> Result<String, TrajectoryError> {
        if let Some(poses) = world_from_tcp {
            if poses.len() != self.samples.len() {
                return Err(TrajectoryError::PoseCount {
                    poses: poses.len(),
                    samples: self.samples.len(),
                });
            }
        }
        let segments = self.has_segments();
        let mut out = self.csv_header(world_from_tcp.is_some());
        out.push('\n');
        for (i, s) in self.samples.iter().enumerate() {
            let mut row = Vec::with_capacity(1 + 3 * ARM_DOF + 9);
            row.push(s.time_s.to_string());
            for v in [&s.q, &s.qd, &s.qdd] {
                row.extend(v.iter().map(|x| x.to_string()));
            }
            row.push(s.gripper.width_m().to_string());
            if segments {
                row.push(
                    s.segment
                        .map(|k| k.as_str())
                        .unwrap_or_default()
                        .to_string(),
                );
            }
            if let Some(pose) = world_from_tcp.and_then(|p| p.get(i)) {
                let t = pose.translation.vector;
                let r = pose.rotation.quaternion();
                row.extend([t.x, t.y, t.z, r.w, r.i, r.j, r.k].map(|x| x.to_string()));
            }
            let _ = writeln!(out, "{}", row.join(","));
        }
        Ok(out)
    }

    /// Writes [`JointTrajectory::to_csv`] to a file (written whole, or not at all on a pose-count error).
    pub fn write_csv(
        &self,
        path: &std::path::Path,
        world_from_tcp: Option<&[Isometry3<f64>]>,
    ) -> Result<(), TrajectoryError> {
        let text = self.to_csv(world_from_tcp)?;
        std::fs::write(path, text)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    fn sample(t: f64, x: f64, seg: Option<SegmentKind>) -> TrajectorySample {
        TrajectorySample {
            time_s: t,
            q: [x, 0.1, 0.2, -1.5, 0.0, 1.5, 0.7],
            qd: [0.5, 0.0, 0.0, 0.0, 0.0, 0.0, -0.25],
            qdd: [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            gripper: GripperCommand::Open,
            segment: seg,
        }
    }

    #[test]
    fn csv_has_the_documented_columns() {
        let traj = JointTrajectory::new(vec![sample(0.0, 0.0, None), sample(0.01, 0.005, None)]);
        let csv = traj.to_csv(None).unwrap();
        let lines: Vec<_> = csv.lines().collect();
        assert_eq!(lines.len(), 3);
        let header: Vec<_> = lines[0].split(',').collect();
        assert_eq!(header.len(), 1 + 21 + 1);
        assert_eq!(header[0], "time");
        assert_eq!(header[1], "q1");
        assert_eq!(header[7], "q7");
        assert_eq!(header[8], "qd1");
        assert_eq!(header[15], "qdd1");
        assert_eq!(header[21], "qdd7");
        assert_eq!(header[22], "gripper");
        let row: Vec<f64> = lines[2].split(',').map(|v| v.parse().unwrap()).collect();
        assert_eq!(row.len(), 23);
        assert_eq!(row[0], 0.01);
        assert_eq!(row[1], 0.005);
        assert_eq!(row[4], -1.5);
        assert_eq!(row[14], -0.25);
        assert_eq!(row[16], 1.0);
        assert_eq!(row[22], 0.08);
    }

    #[test]
    fn csv_with_segments_and_poses() {
        let mut a = sample(0.0, 0.0, Some(SegmentKind::PreGrasp));
        a.gripper = GripperCommand::Width { width_m: 0.05 };
        let mut b = sample(0.1, 0.0, None);
        b.gripper = GripperCommand::Close;
        let traj = JointTrajectory::new(vec![a, b]);
        let pose = Isometry3::from_parts(
            Translation3::new(0.5, -0.1, 0.3),
            UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        );
        let csv = traj.to_csv(Some(&[pose, pose])).unwrap();
        let lines: Vec<_> = csv.lines().collect();
        assert!(
            lines[0].ends_with("gripper,segment,x,y,z,qw,qx,qy,qz"),
            "{}",
            lines[0]
        );
        let row: Vec<_> = lines[1].split(',').collect();
        assert_eq!(row[22], "0.05");
        assert_eq!(row[23], "pre_grasp");
        assert_eq!(row[24], "0.5");
        assert_eq!(row[25], "-0.1");
        let qw: f64 = row[27].parse().unwrap();
        let qz: f64 = row[30].parse().unwrap();
        assert!((qw - 0.5f64.sqrt()).abs() < 1e-12 && (qz - 0.5f64.sqrt()).abs() < 1e-12);
        let row2: Vec<_> = lines[2].split(',').collect();
        assert_eq!(row2[22], "0");
        assert_eq!(row2[23], "");
        let err = traj.to_csv(Some(&[pose])).unwrap_err();
        assert!(matches!(
            err,
            TrajectoryError::PoseCount {
                poses: 1,
                samples: 2
            }
        ));
    }

    #[test]
    fn json_round_trips_with_gripper_and_segment() {
        let mut a = sample(0.0, 0.1, Some(SegmentKind::Lift));
        a.gripper = GripperCommand::Width { width_m: 0.031 };
        let b = sample(0.01, 0.2, None);
        let traj = JointTrajectory::new(vec![a, b]);
        let text = traj.to_json().unwrap();
        assert!(text.contains("\"segment\": \"lift\""), "{text}");
        assert!(text.contains("\"kind\": \"width\""), "{text}");
        assert!(text.contains("\"kind\": \"open\""), "{text}");
        let back = JointTrajectory::from_json(&text).unwrap();
        assert_eq!(back, traj);
        let err = JointTrajectory::from_json("{\"samples\": [{\"time_s\": 0}]}").unwrap_err();
        assert!(err.to_string().contains("missing field"), "{err}");
    }

    #[test]
    fn append_shifts_time_and_drops_the_junction() {
        let mut a = JointTrajectory::new(vec![sample(0.0, 0.0, None), sample(0.5, 0.1, None)]);
        let b = JointTrajectory::new(vec![
            sample(0.0, 0.1, Some(SegmentKind::Grasp)),
            sample(0.25, 0.2, Some(SegmentKind::Grasp)),
        ]);
        a.append(&b);
        assert_eq!(a.len(), 3);
        assert_eq!(a.samples[2].time_s, 0.75);
        assert_eq!(a.samples[2].q[0], 0.2);
        assert_eq!(a.duration_s(), 0.75);
        let mut empty = JointTrajectory::default();
        empty.append(&b);
        assert_eq!(empty, b);
    }
}
