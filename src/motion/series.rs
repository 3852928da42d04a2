//! Pose time series: timed poses, interpolation (linear on translation, shortest-arc slerp on rotation),
//! resampling, per-axis normalisation and scaling of translations, and relative motion between two series.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::MotionError;

/// A pose at a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedPose {
    pub t_s: f64,
    pub pose: Isometry3<f64>,
}

/// A time series of poses with strictly increasing times; interpolated linearly on translation and by slerp on
/// rotation. The frames are those of its producer (a track: `camera_from_object`; a clip:
/// `reference_from_object`).
#[derive(Debug, Clone, PartialEq)]
pub struct PoseSeries {
    samples: Vec<TimedPose>,
}

impl PoseSeries {
    /// Builds a series; times must be finite and strictly increasing.
    ///
    /// Errors: [`MotionError::EmptySeries`], [`MotionError::TimeNotIncreasing`].
    pub fn new(samples: Vec<TimedPose>) -> Result<PoseSeries, MotionError> {
        if samples.is_empty() {
            return Err(MotionError::EmptySeries);
        }
        for w in samples.windows(2) {
            if let [a, b] = w {
                if b.t_s.partial_cmp(&a.t_s) != Some(std::cmp::Ordering::Greater) {
                    return Err(MotionError::TimeNotIncreasing {
                        previous_s: a.t_s,
                        t_s: b.t_s,
                    });
                }
            }
        }
        Ok(PoseSeries { samples })
    }

    /// The samples, in time order.
    pub fn samples(&self) -> &[TimedPose] {
        &self.samples
    }

    /// First and last time, seconds.
    pub fn time_range(&self) -> (f64, f64) {
        let first = self.samples.first().map_or(0.0, |s| s.t_s);
        let last = self.samples.last().map_or(0.0, |s| s.t_s);
        (first, last)
    }

    /// The pose at time `t_s`: linear interpolation of translation, slerp of rotation (shortest arc).
    ///
    /// Errors: [`MotionError::OutOfRange`] outside the series' time range.
    pub fn at(&self, t_s: f64) -> Result<Isometry3<f64>, MotionError> {
        let (start_s, end_s) = self.time_range();
        if !(t_s >= start_s && t_s <= end_s) {
            return Err(MotionError::OutOfRange {
                t_s,
                start_s,
                end_s,
            });
        }
        let i = self.samples.partition_point(|s| s.t_s <= t_s);
        let (Some(a), Some(b)) = (
            i.checked_sub(1).and_then(|j| self.samples.get(j)),
            self.samples.get(i),
        ) else {
            // t_s equals the last time (or the series has one sample).
            return self
                .samples
                .last()
                .map(|s| s.pose)
                .ok_or(MotionError::EmptySeries);
        };
        let u = (t_s - a.t_s) / (b.t_s - a.t_s);
        Ok(interpolate(&a.pose, &b.pose, u))
    }

    /// The series sampled at `times` (each inside the range).
    ///
    /// Errors: [`MotionError::OutOfRange`], [`MotionError::TimeNotIncreasing`] if `times` do not increase.
    pub fn resample(&self, times: &[f64]) -> Result<PoseSeries, MotionError> {
        let samples = times
            .iter()
            .map(|&t| self.at(t).map(|pose| TimedPose { t_s: t, pose }))
            .collect::<Result<Vec<_>, _>>()?;
        PoseSeries::new(samples)
    }

    /// The same poses with translations divided component-wise by `source_extent` (dimensionless).
    ///
    /// Errors: [`MotionError::BadExtent`] unless every component is positive and finite.
    pub fn normalised(&self, source_extent: &Vector3<f64>) -> Result<PoseSeries, MotionError> {
        check_extent(source_extent)?;
        Ok(self.map_translation(|t| t.component_div(source_extent)))
    }

    /// The same poses with translations multiplied component-wise by `target_extent` (metres).
    ///
    /// Errors: [`MotionError::BadExtent`] unless every component is positive and finite.
    pub fn scaled(&self, target_extent: &Vector3<f64>) -> Result<PoseSeries, MotionError> {
        check_extent(target_extent)?;
        Ok(self.map_translation(|t| t.component_mul(target_extent)))
    }

    /// Normalises by the source extent and scales to the target extent in one step.
    ///
    /// Errors: [`MotionError::BadExtent`].
    pub fn retargeted(
        &self,
        source_extent: &Vector3<f64>,
        target_extent: &Vector3<f64>,
    ) -> Result<PoseSeries, MotionError> {
        self.normalised(source_extent)?.scaled(target_extent)
    }

    fn map_translation(&self, f: impl Fn(&Vector3<f64>) -> Vector3<f64>) -> PoseSeries {
        PoseSeries {
            samples: self
                .samples
                .iter()
                .map(|s| TimedPose {
                    t_s: s.t_s,
                    pose: Isometry3::from_parts(
                        Translation3::from(f(&s.pose.translation.vector)),
                        s.pose.rotation,
                    ),
                })
                .collect(),
        }
    }
}

fn check_extent(e: &Vector3<f64>) -> Result<(), MotionError> {
    if e.iter().all(|x| x.is_finite() && *x > 0.0) {
        Ok(())
    } else {
        Err(MotionError::BadExtent {
            extent: [e.x, e.y, e.z],
        })
    }
}

/// Interpolates two poses at `u` in [0, 1]: lerp on translation, shortest-arc slerp on rotation.
pub fn interpolate(a: &Isometry3<f64>, b: &Isometry3<f64>, u: f64) -> Isometry3<f64> {
    let t = a.translation.vector.lerp(&b.translation.vector, u);
    let qa = a.rotation;
    let mut qb = b.rotation;
    if qa.coords.dot(&qb.coords) < 0.0 {
        qb = UnitQuaternion::new_unchecked(-qb.into_inner());
    }
    let q = qa.try_slerp(&qb, u, 1e-9).unwrap_or_else(|| {
        UnitQuaternion::new_normalize(qa.into_inner().lerp(&qb.into_inner(), u))
    });
    Isometry3::from_parts(Translation3::from(t), q)
}

/// Uniform times from `start_s` to `end_s` inclusive at `rate_hz` (the end is always included).
pub fn uniform_times(start_s: f64, end_s: f64, rate_hz: f64) -> Vec<f64> {
    if !(end_s > start_s && rate_hz > 0.0 && rate_hz.is_finite()) {
        return vec![start_s];
    }
    let n = ((end_s - start_s) * rate_hz).floor() as usize;
    let mut v: Vec<f64> = (0..=n).map(|i| start_s + i as f64 / rate_hz).collect();
    if v.last().is_some_and(|&l| end_s - l > 1e-9) {
        v.push(end_s);
    }
    v
}

/// ^bT_o(t) = (^C T_b(t))^-1 ^C T_o(t) at each of `times`.
///
/// Errors: [`MotionError::OutOfRange`] when a time lies outside either track; [`MotionError::TimeNotIncreasing`].
pub fn relative_motion(
    camera_from_reference: &PoseSeries,
    camera_from_object: &PoseSeries,
    times: &[f64],
) -> Result<PoseSeries, MotionError> {
    let samples = times
        .iter()
        .map(|&t| {
            let c_b = camera_from_reference.at(t)?;
            let c_o = camera_from_object.at(t)?;
            Ok(TimedPose {
                t_s: t,
                pose: c_b.inverse() * c_o,
            })
        })
        .collect::<Result<Vec<_>, MotionError>>()?;
    PoseSeries::new(samples)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn pose(x: f64, yaw: f64) -> Isometry3<f64> {
        Isometry3::new(Vector3::new(x, 0.0, 1.0), Vector3::new(0.0, 0.0, yaw))
    }

    fn series(poses: &[(f64, Isometry3<f64>)]) -> PoseSeries {
        PoseSeries::new(
            poses
                .iter()
                .map(|&(t_s, pose)| TimedPose { t_s, pose })
                .collect(),
        )
        .unwrap()
    }

    #[test]
    fn interpolation_is_linear_and_slerp() {
        let s = series(&[(0.0, pose(0.0, 0.0)), (2.0, pose(1.0, FRAC_PI_2))]);
        let mid = s.at(1.0).unwrap();
        assert!((mid.translation.vector.x - 0.5).abs() < 1e-12);
        let (_, _, yaw) = mid.rotation.euler_angles();
        assert!((yaw - FRAC_PI_2 / 2.0).abs() < 1e-12);
        assert!(matches!(s.at(2.5), Err(MotionError::OutOfRange { .. })));
        assert_eq!(s.at(2.0).unwrap(), pose(1.0, FRAC_PI_2));
    }

    #[test]
    fn slerp_takes_the_short_arc() {
        let a = pose(0.0, 0.0);
        let mut b = pose(0.0, 0.2);
        b.rotation = UnitQuaternion::new_unchecked(-b.rotation.into_inner());
        let m = interpolate(&a, &b, 0.5);
        assert!((m.rotation.angle() - 0.1).abs() < 1e-12);
    }

    #[test]
    fn relative_motion_removes_the_reference() {
        let reference = series(&[(0.0, pose(1.0, 0.3)), (1.0, pose(2.0, 0.3))]);
        let object = series(&[(0.0, pose(1.5, 0.3)), (1.0, pose(2.5, 0.3))]);
        let rel = relative_motion(&reference, &object, &[0.0, 0.5, 1.0]).unwrap();
        for s in rel.samples() {
            let t = s.pose.translation.vector;
            // The camera-frame offset (0.5, 0, 0) seen from the reference, which is yawed by 0.3 rad.
            assert!((t.x - 0.5 * 0.3f64.cos()).abs() < 1e-12, "{t:?}");
            assert!((t.y + 0.5 * 0.3f64.sin()).abs() < 1e-12, "{t:?}");
            assert!(s.pose.rotation.angle() < 1e-12);
        }
    }

    #[test]
    fn retargeting_scales_per_axis() {
        let s = series(&[(0.0, pose(0.2, 0.0))]);
        let r = s
            .retargeted(&Vector3::new(0.4, 1.0, 2.0), &Vector3::new(0.8, 1.0, 1.0))
            .unwrap();
        let t = r.samples()[0].pose.translation.vector;
        assert!((t.x - 0.4).abs() < 1e-12 && (t.z - 0.5).abs() < 1e-12);
        assert!(matches!(
            s.normalised(&Vector3::new(0.0, 1.0, 1.0)),
            Err(MotionError::BadExtent { .. })
        ));
    }

    #[test]
    fn resampling_and_uniform_times() {
        assert_eq!(uniform_times(0.0, 1.0, 2.0), vec![0.0, 0.5, 1.0]);
        assert_eq!(uniform_times(0.0, 0.75, 2.0), vec![0.0, 0.5, 0.75]);
        let s = series(&[(0.0, pose(0.0, 0.0)), (1.0, pose(1.0, 0.0))]);
        let r = s.resample(&[0.25, 0.75]).unwrap();
        assert!((r.samples()[1].pose.translation.vector.x - 0.75).abs() < 1e-12);
        assert!(PoseSeries::new(vec![]).is_err());
    }
}
