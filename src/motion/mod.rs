//! Motion evidence: per-object pose tracks in the source camera frame `C` (the form a FoundationPose-style
//! tracker writes), relative motion ^bT_o(t) = (^C T_b(t))^-1 ^C T_o(t), translations normalised by the source
//! extent and scaled to a target dimension, resampling (linear on translation, slerp on rotation), and motion
//! clips linked to subtasks.
//!
//! A track file (`knowdemo.pose_track/1`, see docs/knowledge-format.md) holds strictly increasing timestamps
//! (seconds of the source video) and poses `camera_from_object` (metres in the tracker's scale; quaternions
//! `[w, x, y, z]`). Quaternions within [`QUATERNION_TOLERANCE`] of unit norm are normalised; others are
//! rejected, as are non-finite numbers, time that does not increase and empty tracks.

use std::fmt;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::knowledge::{Knowledge, MotionReference, SourceMap};

pub mod evidence;

/// The value of [`PoseTrackFile::format`].
pub const TRACK_FORMAT: &str = "knowdemo.pose_track/1";

/// Quaternions whose norm differs from 1 by at most this are normalised; beyond it they are rejected.
pub const QUATERNION_TOLERANCE: f64 = 1e-3;

/// The file form of a pose track.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PoseTrackFile {
    /// Always [`TRACK_FORMAT`].
    pub format: String,
    /// Track id (the `id` of the knowledge's track record).
    pub id: String,
    /// The object id of the knowledge this track follows.
    pub object: String,
    /// The rigid part followed, if not the whole object.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub part: Option<String>,
    /// The frame poses are expressed in: `camera` (the source camera `C`) or `world` (the task's world, when
    /// the tracker knew the camera's pose); every track of a task uses the same one.
    pub frame: String,
    /// Who produced the track (informative).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracker: Option<String>,
    /// Edge lengths of the tracked mesh's bounding box in its own frame, in the tracker's units.
    pub extent_m: [f64; 3],
    pub samples: Vec<PoseSampleFile>,
    /// Runs of video frames in which the object was not seen (no sample is invented for them).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub gaps: Vec<TrackGap>,
}

/// A run of video frames without a pose: from `start_s` to `end_s` (the first and last frame without one).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TrackGap {
    /// Seconds of the first frame without a pose.
    pub start_s: f64,
    /// Seconds of the last frame without a pose (>= `start_s`).
    pub end_s: f64,
    /// Index of the first frame without a pose (informative).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_frame: Option<u64>,
    /// Index of the last frame without a pose (informative).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end_frame: Option<u64>,
}

/// One tracked pose: `camera_from_object` at time `t_s`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PoseSampleFile {
    /// Seconds of the source video.
    #[serde(deserialize_with = "nan_f64")]
    pub t_s: f64,
    /// Video frame index (informative).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<u64>,
    /// Object origin in the camera frame.
    #[serde(deserialize_with = "nan_array3")]
    pub translation: [f64; 3],
    /// Rotation camera-from-object as `[w, x, y, z]`.
    #[serde(deserialize_with = "nan_array4")]
    pub quaternion_wxyz: [f64; 4],
    /// RMS reprojection error of the measured pose, pixels (informative; written by `knowdemo track`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reprojection_px: Option<f64>,
}

// Python's `json` writes NaN and infinities as bare `NaN`/`Infinity` tokens, which JSON does not allow. Track
// text has them replaced by `null` before parsing, and these read `null` back as NaN, so that a non-finite pose
// is reported as such (with its path) rather than as malformed JSON.
fn nan_f64<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

fn nan_array3<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
    let [a, b, c] = <[Option<f64>; 3]>::deserialize(d)?;
    Ok([a, b, c].map(|x| x.unwrap_or(f64::NAN)))
}

fn nan_array4<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 4], D::Error> {
    let [a, b, c, e] = <[Option<f64>; 4]>::deserialize(d)?;
    Ok([a, b, c, e].map(|x| x.unwrap_or(f64::NAN)))
}

/// Replaces the bare tokens `NaN`, `Infinity` and `-Infinity` outside strings by `null`.
fn replace_non_finite_literals(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut in_string = false;
    let mut escaped = false;
    let mut rest = text;
    while let Some(c) = rest.chars().next() {
        if in_string {
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' {
                in_string = false;
            }
        } else if c == '"' {
            in_string = true;
        } else {
            let token = ["-Infinity", "Infinity", "NaN"]
                .into_iter()
                .find(|t| rest.starts_with(t));
            if let Some(t) = token {
                out.push_str("null");
                rest = rest.get(t.len()..).unwrap_or("");
                continue;
            }
        }
        out.push(c);
        rest = rest.get(c.len_utf8()..).unwrap_or("");
    }
    out
}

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

/// Errors of motion evidence.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MotionError {
    #[error("{}: cannot read the track: {message}", file.display())]
    Io { file: PathBuf, message: String },
    #[error("{}:{line}:{column}: {path}: {message}", file.display())]
    Json {
        file: PathBuf,
        line: usize,
        column: usize,
        path: String,
        message: String,
    },
    #[error("{}{}: {path}: {problem}", file.display(), at(position))]
    Sample {
        file: PathBuf,
        position: Option<(usize, usize)>,
        path: String,
        problem: SampleProblem,
    },
    #[error("the pose series is empty")]
    EmptySeries,
    #[error("times must increase strictly, found {t_s} s after {previous_s} s")]
    TimeNotIncreasing { previous_s: f64, t_s: f64 },
    #[error("time {t_s} s lies outside the series [{start_s}, {end_s}] s")]
    OutOfRange { t_s: f64, start_s: f64, end_s: f64 },
    #[error("extent must be positive and finite on every axis, found {extent:?}")]
    BadExtent { extent: [f64; 3] },
    #[error("motion {motion:?}: {message}")]
    Link { motion: String, message: String },
    /// An error about a motion reference of a knowledge file, placed at its JSON path.
    #[error("{}: {path}: {error}", file.display())]
    Reference {
        file: PathBuf,
        path: String,
        error: Box<MotionError>,
    },
}

fn at(position: &Option<(usize, usize)>) -> String {
    match position {
        Some((l, c)) => format!(":{l}:{c}"),
        None => String::new(),
    }
}

/// What is wrong in a track file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SampleProblem {
    #[error("unsupported format {found:?}; expected {TRACK_FORMAT:?}")]
    Format { found: String },
    #[error("poses must be in the `camera` or `world` frame, found {found:?}")]
    Frame { found: String },
    #[error("the track has no samples; expected at least one")]
    Empty,
    #[error("time goes backwards or stalls: {t_s} s after {previous_s} s (times must increase strictly)")]
    TimeNotIncreasing { previous_s: f64, t_s: f64 },
    #[error("not a finite number: {value}")]
    NonFinite { value: f64 },
    #[error("quaternion norm {norm} is not 1 (tolerance {QUATERNION_TOLERANCE}); expected a unit quaternion [w, x, y, z]")]
    NonUnitQuaternion { norm: f64 },
    #[error("extent must be positive on every axis, found {extent:?}")]
    BadExtent { extent: [f64; 3] },
    #[error("{value} is not a valid reprojection error; expected a finite number of pixels >= 0")]
    BadReprojection { value: f64 },
    #[error("the gap [{start_s}, {end_s}] s is not a time span; expected finite start_s <= end_s")]
    BadGap { start_s: f64, end_s: f64 },
    #[error("poses are in the {found:?} frame but the task's first track is in {expected:?}; every track of a task must use one frame")]
    MixedFrames {
        found: &'static str,
        expected: &'static str,
    },
}

/// A validated pose track: `camera_from_object` over time.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseTrack {
    pub id: String,
    pub object: String,
    pub part: Option<String>,
    /// The frame of the poses: `camera` or `world` ([`PoseTrackFile::frame`]).
    pub frame: String,
    /// Source extent (bounding-box edges in the object's frame), tracker units.
    pub extent_m: Vector3<f64>,
    /// `camera_from_object` samples (`world_from_object` when `frame` is `world`).
    pub camera_from_object: PoseSeries,
    /// Runs of frames without a pose, `(start_s, end_s)`.
    pub gaps: Vec<(f64, f64)>,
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

impl PoseTrack {
    /// Reads and validates a track file; every problem of the file is returned.
    pub fn load(file: &Path) -> Result<PoseTrack, Vec<MotionError>> {
        let text = std::fs::read_to_string(file).map_err(|e| {
            vec![MotionError::Io {
                file: file.to_path_buf(),
                message: e.to_string(),
            }]
        })?;
        PoseTrack::from_json_str(&text, file)
    }

    /// Parses and validates the text of a track file; `file` names it in errors.
    pub fn from_json_str(text: &str, file: &Path) -> Result<PoseTrack, Vec<MotionError>> {
        let map = SourceMap::new(text);
        let cleaned = replace_non_finite_literals(text);
        let parsed: PoseTrackFile = serde_json::from_str(&cleaned).map_err(|e| {
            let message = e.to_string();
            let message = message
                .rfind(" at line ")
                .and_then(|i| message.get(..i))
                .unwrap_or(&message)
                .to_string();
            vec![MotionError::Json {
                file: file.to_path_buf(),
                line: e.line(),
                column: e.column(),
                path: map.path_at(e.line(), e.column()).unwrap_or("$").to_string(),
                message,
            }]
        })?;
        PoseTrack::from_file(parsed, file, &map)
    }

    /// Validates a parsed track file (positions from `map` when it holds the file's text).
    pub fn from_file(
        f: PoseTrackFile,
        file: &Path,
        map: &SourceMap,
    ) -> Result<PoseTrack, Vec<MotionError>> {
        let mut errors = Vec::new();
        let mut err = |path: String, problem: SampleProblem| {
            errors.push(MotionError::Sample {
                file: file.to_path_buf(),
                position: map.position(&path),
                path,
                problem,
            })
        };
        if f.format != TRACK_FORMAT {
            err(
                "$.format".into(),
                SampleProblem::Format {
                    found: f.format.clone(),
                },
            );
        }
        if f.frame != "camera" && f.frame != "world" {
            err(
                "$.frame".into(),
                SampleProblem::Frame {
                    found: f.frame.clone(),
                },
            );
        }
        if !f.extent_m.iter().all(|x| x.is_finite() && *x > 0.0) {
            err(
                "$.extent_m".into(),
                SampleProblem::BadExtent { extent: f.extent_m },
            );
        }
        if f.samples.is_empty() {
            err("$.samples".into(), SampleProblem::Empty);
        }
        for (i, g) in f.gaps.iter().enumerate() {
            if !(g.start_s.is_finite() && g.end_s.is_finite() && g.start_s <= g.end_s) {
                err(
                    format!("$.gaps[{i}]"),
                    SampleProblem::BadGap {
                        start_s: g.start_s,
                        end_s: g.end_s,
                    },
                );
            }
        }
        let mut samples = Vec::with_capacity(f.samples.len());
        let mut previous: Option<f64> = None;
        for (i, s) in f.samples.iter().enumerate() {
            let base = format!("$.samples[{i}]");
            let mut ok = true;
            if !s.t_s.is_finite() {
                err(
                    format!("{base}.t_s"),
                    SampleProblem::NonFinite { value: s.t_s },
                );
                ok = false;
            } else if let Some(p) = previous {
                if s.t_s.partial_cmp(&p) != Some(std::cmp::Ordering::Greater) {
                    err(
                        format!("{base}.t_s"),
                        SampleProblem::TimeNotIncreasing {
                            previous_s: p,
                            t_s: s.t_s,
                        },
                    );
                    ok = false;
                }
            }
            for (j, x) in s.translation.iter().enumerate() {
                if !x.is_finite() {
                    err(
                        format!("{base}.translation[{j}]"),
                        SampleProblem::NonFinite { value: *x },
                    );
                    ok = false;
                }
            }
            if let Some(r) = s.reprojection_px.filter(|r| !(r.is_finite() && *r >= 0.0)) {
                err(
                    format!("{base}.reprojection_px"),
                    SampleProblem::BadReprojection { value: r },
                );
            }
            let [w, x, y, z] = s.quaternion_wxyz;
            let mut rotation = None;
            if let Some(bad) = s.quaternion_wxyz.iter().position(|v| !v.is_finite()) {
                err(
                    format!("{base}.quaternion_wxyz[{bad}]"),
                    SampleProblem::NonFinite {
                        value: s.quaternion_wxyz.get(bad).copied().unwrap_or(f64::NAN),
                    },
                );
                ok = false;
            } else {
                let q = Quaternion::new(w, x, y, z);
                let norm = q.norm();
                if (norm - 1.0).abs() > QUATERNION_TOLERANCE {
                    err(
                        format!("{base}.quaternion_wxyz"),
                        SampleProblem::NonUnitQuaternion { norm },
                    );
                    ok = false;
                } else {
                    rotation = Some(UnitQuaternion::from_quaternion(q));
                }
            }
            if s.t_s.is_finite() {
                previous = Some(previous.map_or(s.t_s, |p| p.max(s.t_s)));
            }
            if let (true, Some(rotation)) = (ok, rotation) {
                let [tx, ty, tz] = s.translation;
                samples.push(TimedPose {
                    t_s: s.t_s,
                    pose: Isometry3::from_parts(Translation3::new(tx, ty, tz), rotation),
                });
            }
        }
        if !errors.is_empty() {
            return Err(errors);
        }
        let series = PoseSeries::new(samples).map_err(|e| vec![e])?;
        Ok(PoseTrack {
            id: f.id,
            object: f.object,
            part: f.part,
            frame: f.frame,
            extent_m: Vector3::from(f.extent_m),
            camera_from_object: series,
            gaps: f.gaps.iter().map(|g| (g.start_s, g.end_s)).collect(),
        })
    }

    /// The file form of this track (poses written as translation + `[w, x, y, z]`).
    pub fn to_file(&self, tracker: Option<String>) -> PoseTrackFile {
        PoseTrackFile {
            format: TRACK_FORMAT.to_string(),
            id: self.id.clone(),
            object: self.object.clone(),
            part: self.part.clone(),
            frame: self.frame.clone(),
            tracker,
            extent_m: [self.extent_m.x, self.extent_m.y, self.extent_m.z],
            samples: self
                .camera_from_object
                .samples()
                .iter()
                .map(|s| {
                    let t = s.pose.translation.vector;
                    let q = s.pose.rotation.into_inner();
                    PoseSampleFile {
                        t_s: s.t_s,
                        frame: None,
                        translation: [t.x, t.y, t.z],
                        quaternion_wxyz: [q.w, q.i, q.j, q.k],
                        reprojection_px: None,
                    }
                })
                .collect(),
            gaps: self
                .gaps
                .iter()
                .map(|&(start_s, end_s)| TrackGap {
                    start_s,
                    end_s,
                    start_frame: None,
                    end_frame: None,
                })
                .collect(),
        }
    }
}

/// A motion reference made concrete: the moving object's pose relative to the reference object over the clip,
/// linked to its subtask. Translations are in the source's units unless retargeted.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionClip {
    pub id: String,
    pub subtask: String,
    /// The reference object's source extent (for [`PoseSeries::retargeted`]).
    pub reference_extent_m: Vector3<f64>,
    /// ^bT_o(t) at the clip's times.
    pub reference_from_object: PoseSeries,
}

impl fmt::Display for MotionClip {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (a, b) = self.reference_from_object.time_range();
        write!(
            f,
            "{} ({}): {} samples over {a:.2}-{b:.2} s",
            self.id,
            self.subtask,
            self.reference_from_object.samples().len()
        )
    }
}

/// Builds the clip of a motion reference from its two tracks, sampled at `rate_hz`.
///
/// Errors: [`MotionError::Link`] when the clip is not covered by both tracks.
pub fn link_motion(
    motion: &MotionReference,
    moving: &PoseTrack,
    reference: &PoseTrack,
    rate_hz: f64,
) -> Result<MotionClip, MotionError> {
    for t in [moving, reference] {
        let (a, b) = t.camera_from_object.time_range();
        if motion.start_s < a - 1e-9 || motion.end_s > b + 1e-9 {
            return Err(MotionError::Link {
                motion: motion.id.clone(),
                message: format!(
                    "the clip [{}, {}] s is not covered by track {:?} [{a}, {b}] s",
                    motion.start_s, motion.end_s, t.id
                ),
            });
        }
    }
    let times = uniform_times(motion.start_s, motion.end_s, rate_hz);
    let series = relative_motion(
        &reference.camera_from_object,
        &moving.camera_from_object,
        &times,
    )
    .map_err(|e| MotionError::Link {
        motion: motion.id.clone(),
        message: e.to_string(),
    })?;
    Ok(MotionClip {
        id: motion.id.clone(),
        subtask: motion.subtask.clone(),
        reference_extent_m: reference.extent_m,
        reference_from_object: series,
    })
}

/// The static name of a validated track frame (`camera` or `world`).
fn frame_name(frame: &str) -> &'static str {
    if frame == "world" {
        "world"
    } else {
        "camera"
    }
}

/// Loads every track a (validated) knowledge references from `task_dir` and links every motion reference,
/// sampled at `rate_hz`. Every problem is returned: unreadable or invalid track files, a track whose id or
/// object does not match its record, clips not covered by their tracks.
pub fn load_task_motions(
    task_dir: &Path,
    knowledge: &Knowledge,
    rate_hz: f64,
) -> Result<(Vec<PoseTrack>, Vec<MotionClip>), Vec<MotionError>> {
    let mut errors = Vec::new();
    let mut tracks = Vec::new();
    for rec in &knowledge.references.tracks {
        let file = task_dir.join(&rec.file);
        match PoseTrack::load(&file) {
            Ok(t) => {
                if t.id != rec.id || t.object != rec.object || t.part != rec.part {
                    errors.push(MotionError::Sample {
                        file: file.clone(),
                        position: None,
                        path: "$.id".into(),
                        problem: SampleProblem::Format {
                            found: format!(
                                "track {:?} of {:?}{} where the knowledge expects track {:?} of {:?}{}",
                                t.id,
                                t.object,
                                t.part.as_deref().map(|p| format!(".{p}")).unwrap_or_default(),
                                rec.id,
                                rec.object,
                                rec.part.as_deref().map(|p| format!(".{p}")).unwrap_or_default()
                            ),
                        },
                    });
                }
                tracks.push(t);
            }
            Err(e) => errors.extend(e),
        }
    }
    if let Some(first) = tracks.first() {
        for t in tracks.iter().filter(|t| t.frame != first.frame) {
            errors.push(MotionError::Sample {
                file: task_dir.join(
                    knowledge
                        .references
                        .tracks
                        .iter()
                        .find(|r| r.id == t.id)
                        .map_or("", |r| r.file.as_str()),
                ),
                position: None,
                path: "$.frame".into(),
                problem: SampleProblem::MixedFrames {
                    found: frame_name(&t.frame),
                    expected: frame_name(&first.frame),
                },
            });
        }
    }
    let mut clips = Vec::new();
    let knowledge_file = task_dir.join(crate::knowledge::KNOWLEDGE_FILE);
    let at = |i: usize, error: MotionError| MotionError::Reference {
        file: knowledge_file.clone(),
        path: format!("$.references.motions[{i}]"),
        error: Box::new(error),
    };
    if errors.is_empty() {
        for (i, m) in knowledge.references.motions.iter().enumerate() {
            let (Some(moving), Some(reference)) = (
                tracks.iter().find(|t| t.id == m.moving),
                tracks.iter().find(|t| t.id == m.relative_to),
            ) else {
                errors.push(at(
                    i,
                    MotionError::Link {
                        motion: m.id.clone(),
                        message: "a track it names is missing".into(),
                    },
                ));
                continue;
            };
            match link_motion(m, moving, reference, rate_hz) {
                Ok(c) => clips.push(c),
                Err(e) => errors.push(at(i, e)),
            }
        }
    }
    if errors.is_empty() {
        Ok((tracks, clips))
    } else {
        Err(errors)
    }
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

    const TRACK: &str = r#"{"format":"knowdemo.pose_track/1","id":"cup","object":"cup","frame":"camera",
"extent_m":[0.08,0.08,0.1],"samples":[
{"t_s":0.0,"translation":[0,0,1],"quaternion_wxyz":[1,0,0,0]},
{"t_s":0.1,"translation":[0,0,1],"quaternion_wxyz":[1.0005,0,0,0]},
{"t_s":0.05,"translation":[0,0,1],"quaternion_wxyz":[1,0,0,0]},
{"t_s":0.2,"translation":[0,0,1],"quaternion_wxyz":[1.2,0,0,0]}]}"#;

    #[test]
    fn track_files_report_every_bad_sample() {
        let errors = PoseTrack::from_json_str(TRACK, Path::new("t.json")).unwrap_err();
        let text: Vec<String> = errors.iter().map(|e| e.to_string()).collect();
        assert_eq!(text.len(), 2, "{text:?}");
        assert!(text[0].starts_with("t.json:5:"), "{}", text[0]);
        assert!(text[0].contains("$.samples[2].t_s: time goes backwards"));
        assert!(text[1].contains("$.samples[3].quaternion_wxyz: quaternion norm 1.2"));
    }

    #[test]
    fn nan_poses_are_reported_with_their_path() {
        let bad = TRACK
            .replace(
                "{\"t_s\":0.05,\"translation\":[0,0,1],\"quaternion_wxyz\":[1,0,0,0]},\n",
                "",
            )
            .replace("[1.2,0,0,0]", "[1,0,0,0]")
            .replace(
                "\"t_s\":0.1,\"translation\":[0,0,1]",
                "\"t_s\":0.1,\"translation\":[0,NaN,1]",
            );
        let errors = PoseTrack::from_json_str(&bad, Path::new("t.json")).unwrap_err();
        assert_eq!(errors.len(), 1);
        assert!(errors[0]
            .to_string()
            .contains("$.samples[1].translation[1]: not a finite number: NaN"));
        assert_eq!(
            replace_non_finite_literals("[\"NaN\", -Infinity]"),
            "[\"NaN\", null]"
        );
    }

    #[test]
    fn near_unit_quaternions_are_normalised() {
        let ok = TRACK.replace(
            "{\"t_s\":0.05,\"translation\":[0,0,1],\"quaternion_wxyz\":[1,0,0,0]},\n",
            "",
        );
        let ok = ok.replace("[1.2,0,0,0]", "[1,0,0,0]");
        let t = PoseTrack::from_json_str(&ok, Path::new("t.json")).unwrap();
        let q = t.camera_from_object.samples()[1].pose.rotation;
        assert!((q.into_inner().norm() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn empty_tracks_and_bad_frames_are_rejected() {
        let empty = r#"{"format":"knowdemo.pose_track/1","id":"a","object":"a","frame":"table",
"extent_m":[0.1,0.0,0.1],"samples":[]}"#;
        let errors = PoseTrack::from_json_str(empty, Path::new("e.json")).unwrap_err();
        let text: Vec<String> = errors.iter().map(|e| e.to_string()).collect();
        assert_eq!(text.len(), 3, "{text:?}");
        assert!(text[0].contains("$.frame: poses must be in the `camera` or `world` frame"));
        assert!(text[1].contains("$.extent_m: extent must be positive"));
        assert!(text[2].contains("$.samples: the track has no samples"));
        let malformed =
            PoseTrack::from_json_str("{\"format\": 1}", Path::new("m.json")).unwrap_err();
        assert!(
            malformed[0].to_string().starts_with("m.json:1:"),
            "{}",
            malformed[0]
        );
    }

    fn bundled(task: &str) -> (Vec<PoseTrack>, Vec<MotionClip>) {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("models/tasks")
            .join(task);
        let k = Knowledge::load(&dir.join("knowledge.json")).unwrap();
        load_task_motions(&dir, &k, 30.0).unwrap()
    }

    #[test]
    fn drawer_opening_retargets_to_a_larger_cabinet() {
        let (_, clips) = bundled("drawer_storage");
        let open = clips.iter().find(|c| c.id == "drawer_opening").unwrap();
        let s = open.reference_from_object.samples();
        let d = s.last().unwrap().pose.translation.vector - s[0].pose.translation.vector;
        // The drawer slides 0.25 m toward the camera along the cabinet's -y axis, without turning.
        assert!((d - Vector3::new(0.0, -0.25, 0.0)).norm() < 1e-4, "{d:?}");
        let target = Vector3::new(0.5, 0.6, 0.5);
        let r = open
            .reference_from_object
            .retargeted(&open.reference_extent_m, &target)
            .unwrap();
        let rs = r.samples();
        let dr = rs.last().unwrap().pose.translation.vector - rs[0].pose.translation.vector;
        assert!((dr.y + 0.25 * 0.6 / 0.4).abs() < 1e-4, "{dr:?}");
    }

    #[test]
    fn bundled_tracks_are_smooth_and_human_scale() {
        for task in [
            "drawer_storage",
            "two_fruit_placement",
            "close_microwave",
            "cup_in_drawer",
            "cup_to_cabinet",
        ] {
            let (tracks, clips) = bundled(task);
            assert!(!clips.is_empty(), "{task}");
            for t in &tracks {
                let s = t.camera_from_object.samples();
                let z = s[0].pose.translation.vector.z;
                assert!(
                    (0.7..1.4).contains(&z),
                    "{task}/{}: camera distance {z}",
                    t.id
                );
                let mut peak_speed: f64 = 0.0;
                let mut peak_accel: f64 = 0.0;
                for w in s.windows(3) {
                    let dt = w[1].t_s - w[0].t_s;
                    let v0 = (w[1].pose.translation.vector - w[0].pose.translation.vector) / dt;
                    let v1 = (w[2].pose.translation.vector - w[1].pose.translation.vector) / dt;
                    peak_speed = peak_speed.max(v1.norm());
                    peak_accel = peak_accel.max(((v1 - v0) / dt).norm());
                }
                assert!(
                    peak_speed < 1.0,
                    "{task}/{}: peak speed {peak_speed} m/s",
                    t.id
                );
                assert!(
                    peak_accel < 4.0,
                    "{task}/{}: peak acceleration {peak_accel} m/s^2",
                    t.id
                );
            }
        }
    }

    #[test]
    fn motion_clips_outside_their_tracks_name_the_knowledge_path() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/tasks/drawer_storage");
        let mut k = Knowledge::load(&dir.join("knowledge.json")).unwrap();
        k.references.motions[1].end_s = 20.0;
        let errors = load_task_motions(&dir, &k, 30.0).unwrap_err();
        assert_eq!(errors.len(), 1);
        let text = errors[0].to_string();
        assert!(text.contains("drawer_storage/knowledge.json: $.references.motions[1]: motion \"banana_insertion\": the clip [4, 20] s is not covered by track \"banana\" [0, 16] s"), "{text}");
    }
}
