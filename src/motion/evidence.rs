//! Motion evidence from a task's pose tracks (the paper's relative motion): per pair of tracks, the spans in
//! which one moves relative to the other with their start and end relative poses, and contact candidates
//! (spans in which a hand track or a moved object comes close to another object). What `knowdemo evidence`
//! prints and what `knowdemo extract` shows the vision-language model.
//!
//! Tracks are compared on a common grid at [`EvidenceOptions::rate_hz`], only at times both tracks observe
//! (inside their sample range and not within a gap: a pose is never interpolated across a gap). Relative
//! speed is the finite difference of ^aT_b(t) between grid points. Distances between objects are the smallest
//! distance of one bounding box's centre and corners to the other box (an upper bound of the boxes'
//! separation; the box is centred on the track's origin with the track's `extent_m`).

use std::path::Path;

use nalgebra::{Isometry3, Point3, Vector3};
use serde::Serialize;

use super::{MotionError, PoseTrack};

/// The value of [`Evidence::format`].
pub const EVIDENCE_FORMAT: &str = "knowdemo.evidence/1";

/// The object id of a track that follows the demonstrator's hand (a marker on the back of the hand).
pub const HAND_OBJECT: &str = "hand";

/// Tunables of the evidence, each with its unit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EvidenceOptions {
    /// Rate of the common time grid, hertz.
    pub rate_hz: f64,
    /// Relative translational speed above which a pair counts as moving, metres per second.
    pub moving_speed_m_s: f64,
    /// Relative angular speed above which a pair counts as moving, radians per second.
    pub moving_angular_rad_s: f64,
    /// Moving runs separated by less than this are merged into one span, seconds.
    pub merge_gap_s: f64,
    /// Spans shorter than this are dropped, seconds.
    pub min_span_s: f64,
    /// Spans whose net relative translation is below this and rotation below `min_rotation_rad` are
    /// dropped, metres.
    pub min_translation_m: f64,
    /// See `min_translation_m`, radians.
    pub min_rotation_rad: f64,
    /// A hand or moved object this close to another object is a contact candidate, metres.
    pub contact_distance_m: f64,
}

impl Default for EvidenceOptions {
    fn default() -> Self {
        EvidenceOptions {
            rate_hz: 10.0,
            moving_speed_m_s: 0.02,
            moving_angular_rad_s: 0.1,
            merge_gap_s: 0.3,
            min_span_s: 0.2,
            min_translation_m: 0.01,
            min_rotation_rad: 0.05,
            contact_distance_m: 0.03,
        }
    }
}

/// A pose in evidence: translation (m) and quaternion `[w, x, y, z]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseValue {
    pub translation: [f64; 3],
    pub quaternion_wxyz: [f64; 4],
}

impl From<&Isometry3<f64>> for PoseValue {
    fn from(p: &Isometry3<f64>) -> Self {
        let t = p.translation.vector;
        let q = p.rotation.into_inner();
        let r = |x: f64| (x * 1e6).round() / 1e6 + 0.0;
        PoseValue {
            translation: [r(t.x), r(t.y), r(t.z)],
            quaternion_wxyz: [r(q.w), r(q.i), r(q.j), r(q.k)],
        }
    }
}

/// A track as the evidence sees it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrackInfo {
    pub id: String,
    pub object: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub part: Option<String>,
    pub frame: String,
    pub samples: usize,
    pub start_s: f64,
    pub end_s: f64,
    /// Runs without a pose, `[start_s, end_s]`.
    pub gaps: Vec<[f64; 2]>,
    /// Path length of the track's origin in its frame, metres (how much it moved at all).
    pub path_length_m: f64,
}

/// A span in which `moving` moves relative to `relative_to` (the one of the pair that moves more in the
/// tracks' own frame is `moving`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RelativeMotionSpan {
    pub moving: String,
    pub relative_to: String,
    pub start_s: f64,
    pub end_s: f64,
    /// ^{relative_to}T_{moving} at the start and the end.
    pub start: PoseValue,
    pub end: PoseValue,
    /// Net translation in `relative_to`'s frame, metres.
    pub net_translation_m: [f64; 3],
    /// Net rotation angle, radians.
    pub rotation_rad: f64,
    /// Path length of the relative translation, metres.
    pub path_length_m: f64,
    /// Largest relative speed, metres per second.
    pub peak_speed_m_s: f64,
}

/// A span in which a hand or a moved object is within the contact distance of another object.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ContactCandidate {
    /// The hand or moved object's track.
    pub track: String,
    /// The other track.
    pub other: String,
    pub start_s: f64,
    pub end_s: f64,
    /// Time of the closest approach, seconds.
    pub closest_s: f64,
    /// Distance at the closest approach, metres (see the module doc).
    pub min_distance_m: f64,
    /// Whether the two move relative to each other during the span (false: they move together, as a
    /// carried object with the hand).
    pub relative_motion: bool,
}

/// The motion evidence of a set of tracks.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Evidence {
    pub format: String,
    pub options: EvidenceOptions,
    pub tracks: Vec<TrackInfo>,
    pub relative_motion: Vec<RelativeMotionSpan>,
    pub contact_candidates: Vec<ContactCandidate>,
}

/// Errors of [`load_tracks`] and [`evidence`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvidenceError {
    #[error("{}: cannot list the tracks: {message}", dir.display())]
    Dir {
        dir: std::path::PathBuf,
        message: String,
    },
    #[error("{}: no pose tracks (*.json) found", dir.display())]
    NoTracks { dir: std::path::PathBuf },
    #[error("{0}")]
    Track(Box<MotionError>),
    #[error("two tracks have the id {id:?} ({} and {})", first.display(), second.display())]
    DuplicateId {
        id: String,
        first: std::path::PathBuf,
        second: std::path::PathBuf,
    },
    #[error("track {track:?} is in the {found:?} frame but track {first:?} in {expected:?}; every track must use one frame")]
    MixedFrames {
        track: String,
        found: String,
        first: String,
        expected: String,
    },
    #[error("evidence option {name} must be positive and finite, found {value}")]
    BadOption { name: &'static str, value: f64 },
}

/// The folder holding a task's tracks: `dir/motion` when it exists, else `dir` itself.
pub fn tracks_dir(dir: &Path) -> std::path::PathBuf {
    let motion = dir.join("motion");
    if motion.is_dir() {
        motion
    } else {
        dir.to_path_buf()
    }
}

/// Loads every `*.json` pose track of [`tracks_dir`]`(dir)`, sorted by file name, with their files; every
/// problem is returned.
pub fn load_tracks(dir: &Path) -> Result<Vec<(std::path::PathBuf, PoseTrack)>, Vec<EvidenceError>> {
    let folder = tracks_dir(dir);
    let entries = std::fs::read_dir(&folder).map_err(|e| {
        vec![EvidenceError::Dir {
            dir: folder.clone(),
            message: e.to_string(),
        }]
    })?;
    let mut files: Vec<std::path::PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().is_some_and(|x| x == "json")
                && !p
                    .file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with('.'))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(vec![EvidenceError::NoTracks { dir: folder }]);
    }
    let mut errors = Vec::new();
    let mut out: Vec<(std::path::PathBuf, PoseTrack)> = Vec::new();
    for f in files {
        match PoseTrack::load(&f) {
            Ok(t) => {
                if let Some((first, _)) = out.iter().find(|(_, o)| o.id == t.id) {
                    errors.push(EvidenceError::DuplicateId {
                        id: t.id.clone(),
                        first: first.clone(),
                        second: f.clone(),
                    });
                }
                out.push((f, t));
            }
            Err(es) => errors.extend(es.into_iter().map(|e| EvidenceError::Track(Box::new(e)))),
        }
    }
    if let Some((_, first)) = out.first() {
        for (_, t) in out.iter().filter(|(_, t)| t.frame != first.frame) {
            errors.push(EvidenceError::MixedFrames {
                track: t.id.clone(),
                found: t.frame.clone(),
                first: first.id.clone(),
                expected: first.frame.clone(),
            });
        }
    }
    if errors.is_empty() {
        Ok(out)
    } else {
        Err(errors)
    }
}

/// Whether `track` observes time `t_s`: inside its samples and not between the samples around a gap.
fn observed(track: &PoseTrack, t_s: f64) -> bool {
    let s = track.camera_from_object.samples();
    let (start, end) = track.camera_from_object.time_range();
    if !(t_s >= start && t_s <= end) {
        return false;
    }
    let i = s.partition_point(|p| p.t_s <= t_s);
    let (Some(a), Some(b)) = (i.checked_sub(1).and_then(|j| s.get(j)), s.get(i)) else {
        return true;
    };
    a.t_s == t_s || !track.gaps.iter().any(|&(g0, g1)| g0 < b.t_s && g1 > a.t_s)
}

/// The path length of the track's origin along its samples, metres.
fn path_length(track: &PoseTrack) -> f64 {
    track
        .camera_from_object
        .samples()
        .windows(2)
        .map(|w| match w {
            [a, b] => (b.pose.translation.vector - a.pose.translation.vector).norm(),
            _ => 0.0,
        })
        .sum()
}

/// Smallest distance of `b`'s box centre and corners to `a`'s box (poses in one frame).
fn box_distance_one_way(
    a: &Isometry3<f64>,
    a_half: &Vector3<f64>,
    b: &Isometry3<f64>,
    b_half: &Vector3<f64>,
) -> f64 {
    let mut best = f64::INFINITY;
    for k in 0..9u8 {
        let local = if k == 8 {
            Vector3::zeros()
        } else {
            let s = |bit: u8| if k & bit == 0 { -1.0 } else { 1.0 };
            Vector3::new(s(1) * b_half.x, s(2) * b_half.y, s(4) * b_half.z)
        };
        let p = a.inverse_transform_point(&(b * Point3::from(local)));
        let outside = Vector3::new(
            (p.x.abs() - a_half.x).max(0.0),
            (p.y.abs() - a_half.y).max(0.0),
            (p.z.abs() - a_half.z).max(0.0),
        );
        best = best.min(outside.norm());
    }
    best
}

/// The distance between two tracks' boxes (see the module doc), metres.
pub fn box_distance(a: &PoseTrack, pa: &Isometry3<f64>, b: &PoseTrack, pb: &Isometry3<f64>) -> f64 {
    let (ha, hb) = (a.extent_m / 2.0, b.extent_m / 2.0);
    box_distance_one_way(pa, &ha, pb, &hb).min(box_distance_one_way(pb, &hb, pa, &ha))
}

/// One grid point of a pair: time, both poses, the relative pose.
struct PairSample {
    t_s: f64,
    a: Isometry3<f64>,
    b: Isometry3<f64>,
    a_from_b: Isometry3<f64>,
}

fn pair_samples(a: &PoseTrack, b: &PoseTrack, rate_hz: f64) -> Vec<PairSample> {
    let (a0, a1) = a.camera_from_object.time_range();
    let (b0, b1) = b.camera_from_object.time_range();
    let times = super::uniform_times(a0.max(b0), a1.min(b1), rate_hz);
    times
        .into_iter()
        .filter(|&t| observed(a, t) && observed(b, t))
        .filter_map(|t| {
            let pa = a.camera_from_object.at(t).ok()?;
            let pb = b.camera_from_object.at(t).ok()?;
            Some(PairSample {
                t_s: t,
                a: pa,
                b: pb,
                a_from_b: pa.inverse() * pb,
            })
        })
        .collect()
}

/// Runs `(first, last)` of sample indices over which `flag` holds for every consecutive pair; runs separated
/// by less than `merge_gap_s` are merged. Consecutive samples more than two grid steps apart (an unobserved
/// stretch) never belong to, or join, a run.
fn runs(
    samples: &[PairSample],
    rate_hz: f64,
    merge_gap_s: f64,
    flag: impl Fn(&PairSample, &PairSample) -> bool,
) -> Vec<(usize, usize)> {
    let max_step_s = 2.0 / rate_hz + 1e-9;
    let contiguous = |i: usize| {
        samples
            .get(i..=i + 1)
            .is_some_and(|w| w[1].t_s - w[0].t_s <= max_step_s)
    };
    let mut out: Vec<(usize, usize)> = Vec::new();
    for i in 0..samples.len().saturating_sub(1) {
        if !contiguous(i) || !flag(&samples[i], &samples[i + 1]) {
            continue;
        }
        match out.last_mut() {
            Some(last)
                if samples[i].t_s - samples[last.1].t_s < merge_gap_s + 1e-9
                    && (last.1..i).all(contiguous) =>
            {
                last.1 = i + 1
            }
            _ => out.push((i, i + 1)),
        }
    }
    out
}

fn speeds(p: &PairSample, q: &PairSample) -> (f64, f64) {
    let dt = q.t_s - p.t_s;
    let d = p.a_from_b.inverse() * q.a_from_b;
    (d.translation.vector.norm() / dt, d.rotation.angle() / dt)
}

fn round6(x: f64) -> f64 {
    (x * 1e6).round() / 1e6 + 0.0
}

/// The evidence of `tracks` (any order; output sorted by track id, then time).
///
/// Errors: [`EvidenceError::BadOption`] for a non-positive or non-finite tunable.
pub fn evidence(
    tracks: &[PoseTrack],
    options: &EvidenceOptions,
) -> Result<Evidence, EvidenceError> {
    for (name, value) in [
        ("rate_hz", options.rate_hz),
        ("moving_speed_m_s", options.moving_speed_m_s),
        ("moving_angular_rad_s", options.moving_angular_rad_s),
        ("merge_gap_s", options.merge_gap_s),
        ("min_span_s", options.min_span_s),
        ("min_translation_m", options.min_translation_m),
        ("min_rotation_rad", options.min_rotation_rad),
        ("contact_distance_m", options.contact_distance_m),
    ] {
        if !(value.is_finite() && value > 0.0) {
            return Err(EvidenceError::BadOption { name, value });
        }
    }
    let mut sorted: Vec<&PoseTrack> = tracks.iter().collect();
    sorted.sort_by(|a, b| a.id.cmp(&b.id));
    let infos: Vec<TrackInfo> = sorted
        .iter()
        .map(|t| {
            let (start_s, end_s) = t.camera_from_object.time_range();
            TrackInfo {
                id: t.id.clone(),
                object: t.object.clone(),
                part: t.part.clone(),
                frame: t.frame.clone(),
                samples: t.camera_from_object.samples().len(),
                start_s,
                end_s,
                gaps: t.gaps.iter().map(|&(a, b)| [a, b]).collect(),
                path_length_m: round6(path_length(t)),
            }
        })
        .collect();
    let mut spans = Vec::new();
    let mut contacts = Vec::new();
    for (i, a) in sorted.iter().enumerate() {
        for b in sorted.iter().skip(i + 1) {
            let samples = pair_samples(a, b, options.rate_hz);
            let moving = |p: &PairSample, q: &PairSample| {
                let (v, w) = speeds(p, q);
                v > options.moving_speed_m_s || w > options.moving_angular_rad_s
            };
            let mut pair_spans = Vec::new();
            for (s, e) in runs(&samples, options.rate_hz, options.merge_gap_s, moving) {
                let (Some(first), Some(last)) = (samples.get(s), samples.get(e)) else {
                    continue;
                };
                let net = first.a_from_b.inverse() * last.a_from_b;
                let net_translation =
                    last.a_from_b.translation.vector - first.a_from_b.translation.vector;
                if last.t_s - first.t_s < options.min_span_s
                    || (net_translation.norm() < options.min_translation_m
                        && net.rotation.angle() < options.min_rotation_rad)
                {
                    continue;
                }
                let window = &samples[s..=e];
                let own = |pose: fn(&PairSample) -> &Isometry3<f64>| -> f64 {
                    window
                        .windows(2)
                        .map(|w| match w {
                            [p, q] => {
                                (pose(q).translation.vector - pose(p).translation.vector).norm()
                                    + 0.1 * (pose(p).rotation.inverse() * pose(q).rotation).angle()
                            }
                            _ => 0.0,
                        })
                        .sum()
                };
                let b_moves_more = own(|p| &p.b) >= own(|p| &p.a);
                let (mover, reference) = if b_moves_more { (b, a) } else { (a, b) };
                let rel = |p: &PairSample| {
                    if b_moves_more {
                        p.a_from_b
                    } else {
                        p.a_from_b.inverse()
                    }
                };
                let (r0, r1) = (rel(first), rel(last));
                let d = r1.translation.vector - r0.translation.vector;
                let mut path = 0.0;
                let mut peak: f64 = 0.0;
                for w in window.windows(2) {
                    if let [p, q] = w {
                        path += (rel(q).translation.vector - rel(p).translation.vector).norm();
                        peak = peak.max(speeds(p, q).0);
                    }
                }
                pair_spans.push((first.t_s, last.t_s));
                spans.push(RelativeMotionSpan {
                    moving: mover.id.clone(),
                    relative_to: reference.id.clone(),
                    start_s: round6(first.t_s),
                    end_s: round6(last.t_s),
                    start: PoseValue::from(&r0),
                    end: PoseValue::from(&r1),
                    net_translation_m: [round6(d.x), round6(d.y), round6(d.z)],
                    rotation_rad: round6((r0.rotation.inverse() * r1.rotation).angle()),
                    path_length_m: round6(path),
                    peak_speed_m_s: round6(peak),
                });
            }
            if a.object == b.object {
                continue; // parts of one object touch by construction
            }
            let moved = |t: &PoseTrack| path_length(t) >= options.min_translation_m;
            let candidates: Vec<(&PoseTrack, &PoseTrack)> =
                if b.object == HAND_OBJECT || (moved(b) && a.object != HAND_OBJECT) {
                    vec![(b, a)]
                } else if a.object == HAND_OBJECT || moved(a) {
                    vec![(a, b)]
                } else {
                    vec![]
                };
            for (track, other) in candidates {
                let near =
                    |p: &PairSample| box_distance(a, &p.a, b, &p.b) < options.contact_distance_m;
                for (s, e) in runs(&samples, options.rate_hz, options.merge_gap_s, |p, q| {
                    near(p) && near(q)
                }) {
                    let window = &samples[s..=e];
                    let (closest_s, min_distance) = window
                        .iter()
                        .map(|p| (p.t_s, box_distance(a, &p.a, b, &p.b)))
                        .fold((f64::NAN, f64::INFINITY), |best, x| {
                            if x.1 < best.1 {
                                x
                            } else {
                                best
                            }
                        });
                    let (t0, t1) = (window[0].t_s, window[window.len() - 1].t_s);
                    contacts.push(ContactCandidate {
                        track: track.id.clone(),
                        other: other.id.clone(),
                        start_s: round6(t0),
                        end_s: round6(t1),
                        closest_s: round6(closest_s),
                        min_distance_m: round6(min_distance),
                        relative_motion: pair_spans.iter().any(|&(m0, m1)| m0 < t1 && m1 > t0),
                    });
                }
            }
        }
    }
    let key = |m: &str, r: &str, t: f64| (m.to_string(), r.to_string(), (t * 1e6).round() as i64);
    spans.sort_by_key(|s| key(&s.moving, &s.relative_to, s.start_s));
    contacts.sort_by_key(|c| key(&c.track, &c.other, c.start_s));
    Ok(Evidence {
        format: EVIDENCE_FORMAT.into(),
        options: *options,
        tracks: infos,
        relative_motion: spans,
        contact_candidates: contacts,
    })
}

impl std::fmt::Display for Evidence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "tracks ({} frame):",
            self.tracks.first().map_or("?", |t| t.frame.as_str())
        )?;
        for t in &self.tracks {
            let part = t
                .part
                .as_deref()
                .map(|p| format!(".{p}"))
                .unwrap_or_default();
            writeln!(
                f,
                "  {:<14} {}{part}: {} samples over {:.2}-{:.2} s, {} gap(s), moved {:.3} m",
                t.id,
                t.object,
                t.samples,
                t.start_s,
                t.end_s,
                t.gaps.len(),
                t.path_length_m
            )?;
        }
        writeln!(
            f,
            "\nrelative motion (moving > {} m/s or {} rad/s):",
            self.options.moving_speed_m_s, self.options.moving_angular_rad_s
        )?;
        if self.relative_motion.is_empty() {
            writeln!(f, "  (none)")?;
        } else {
            writeln!(
                f,
                "  {:<14} {:<14} {:>7} {:>7} {:>27} {:>8} {:>8}",
                "moving",
                "relative_to",
                "start_s",
                "end_s",
                "net translation (m)",
                "rot rad",
                "peak m/s"
            )?;
        }
        for s in &self.relative_motion {
            let [x, y, z] = s.net_translation_m;
            writeln!(
                f,
                "  {:<14} {:<14} {:>7.2} {:>7.2} {:>27} {:>8.3} {:>8.3}",
                s.moving,
                s.relative_to,
                s.start_s,
                s.end_s,
                format!("({x:.3}, {y:.3}, {z:.3})"),
                s.rotation_rad,
                s.peak_speed_m_s
            )?;
        }
        writeln!(
            f,
            "\ncontact candidates (closer than {} m):",
            self.options.contact_distance_m
        )?;
        if self.contact_candidates.is_empty() {
            writeln!(f, "  (none)")?;
        } else {
            writeln!(
                f,
                "  {:<14} {:<14} {:>7} {:>7} {:>9} {:>8}  relative motion",
                "track", "other", "start_s", "end_s", "closest_s", "min m"
            )?;
        }
        for c in &self.contact_candidates {
            writeln!(
                f,
                "  {:<14} {:<14} {:>7.2} {:>7.2} {:>9.2} {:>8.3}  {}",
                c.track,
                c.other,
                c.start_s,
                c.end_s,
                c.closest_s,
                c.min_distance_m,
                if c.relative_motion {
                    "yes"
                } else {
                    "no (together)"
                }
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::{PoseSeries, TimedPose};

    fn track(
        id: &str,
        object: &str,
        extent: f64,
        pose: impl Fn(f64) -> Isometry3<f64>,
    ) -> PoseTrack {
        let samples = (0..=40)
            .map(|k| {
                let t = k as f64 * 0.1;
                TimedPose {
                    t_s: t,
                    pose: pose(t),
                }
            })
            .collect();
        PoseTrack {
            id: id.into(),
            object: object.into(),
            part: None,
            frame: "world".into(),
            extent_m: Vector3::repeat(extent),
            camera_from_object: PoseSeries::new(samples).unwrap(),
            gaps: vec![],
        }
    }

    fn at(x: f64) -> Isometry3<f64> {
        Isometry3::translation(x, 0.0, 0.0)
    }

    #[test]
    fn a_pushed_box_moves_relative_to_the_table_and_touches_the_hand() {
        // The box rests until 1 s, slides 0.3 m by 3 s, rests again; the hand follows it touching its side.
        let s = |t: f64| ((t - 1.0) / 2.0).clamp(0.0, 1.0);
        let table = track("table", "table", 0.02, |_| {
            Isometry3::translation(0.0, 0.5, 0.0)
        });
        let cube = track("cube", "cube", 0.1, move |t| at(0.3 * s(t)));
        let hand = track("hand", HAND_OBJECT, 0.04, move |t| at(0.3 * s(t) - 0.07));
        let e = evidence(&[table, cube, hand], &EvidenceOptions::default()).unwrap();
        let cube_on_table: Vec<_> = e
            .relative_motion
            .iter()
            .filter(|m| m.moving == "cube" && m.relative_to == "table")
            .collect();
        assert_eq!(cube_on_table.len(), 1, "{e}");
        let m = cube_on_table[0];
        assert!(
            m.start_s >= 0.9 && m.start_s <= 1.3 && m.end_s >= 2.7 && m.end_s <= 3.1,
            "{m:?}"
        );
        assert!((m.net_translation_m[0] - 0.3).abs() < 0.02, "{m:?}");
        // The hand and the cube move together: no relative motion, one contact candidate all along.
        assert!(!e
            .relative_motion
            .iter()
            .any(|m| m.moving == "hand" && m.relative_to == "cube"));
        let touch: Vec<_> = e
            .contact_candidates
            .iter()
            .filter(|c| c.track == "hand" && c.other == "cube")
            .collect();
        assert_eq!(touch.len(), 1, "{e}");
        assert!(
            !touch[0].relative_motion && touch[0].min_distance_m < 0.011,
            "{:?}",
            touch[0]
        );
        // The table is far from both.
        assert!(!e
            .contact_candidates
            .iter()
            .any(|c| c.other == "table" || c.track == "table"));
        let text = e.to_string();
        assert!(text.contains("cube           table"), "{text}");
    }

    #[test]
    fn gaps_are_not_bridged() {
        let s = |t: f64| ((t - 1.0) / 2.0).clamp(0.0, 1.0);
        let table = track("table", "table", 0.02, |_| {
            Isometry3::translation(0.0, 0.5, 0.0)
        });
        let mut cube = track("cube", "cube", 0.1, move |t| at(0.3 * s(t)));
        // Drop the samples between 0.5 and 3.5 s: the whole motion lies in a gap.
        let kept: Vec<TimedPose> = cube
            .camera_from_object
            .samples()
            .iter()
            .copied()
            .filter(|p| p.t_s < 0.45 || p.t_s > 3.55)
            .collect();
        cube.camera_from_object = PoseSeries::new(kept).unwrap();
        cube.gaps = vec![(0.5, 3.5)];
        let e = evidence(&[table, cube], &EvidenceOptions::default()).unwrap();
        assert!(e.relative_motion.is_empty(), "{e}");
        assert_eq!(e.tracks[0].gaps, vec![[0.5, 3.5]]);
    }

    #[test]
    fn tracker_fields_parse_and_bad_ones_are_named() {
        let text = r#"{"format":"knowdemo.pose_track/1","id":"box","object":"box","frame":"world",
"extent_m":[0.1,0.1,0.1],"samples":[
{"t_s":0.0,"frame":0,"translation":[0,0,1],"quaternion_wxyz":[1,0,0,0],"reprojection_px":0.2},
{"t_s":0.2,"frame":2,"translation":[0,0,1],"quaternion_wxyz":[1,0,0,0],"reprojection_px":0.3}],
"gaps":[{"start_s":0.1,"end_s":0.1,"start_frame":1,"end_frame":1}]}"#;
        let t = PoseTrack::from_json_str(text, Path::new("t.json")).unwrap();
        assert_eq!(t.frame, "world");
        assert_eq!(t.gaps, vec![(0.1, 0.1)]);
        assert!(!observed(&t, 0.1) && observed(&t, 0.0));
        let bad = text
            .replace("\"reprojection_px\":0.3", "\"reprojection_px\":-1")
            .replace(
                "\"start_s\":0.1,\"end_s\":0.1",
                "\"start_s\":0.1,\"end_s\":0.05",
            );
        let errors = PoseTrack::from_json_str(&bad, Path::new("t.json")).unwrap_err();
        let text: Vec<String> = errors.iter().map(|e| e.to_string()).collect();
        assert_eq!(text.len(), 2, "{text:?}");
        assert!(
            text.iter()
                .any(|e| e.contains("$.gaps[0]: the gap [0.1, 0.05] s")),
            "{text:?}"
        );
        assert!(
            text.iter()
                .any(|e| e.contains("$.samples[1].reprojection_px: -1 is not a valid")),
            "{text:?}"
        );
    }

    #[test]
    fn bundled_drawer_evidence_finds_the_drawer_opening() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/tasks/drawer_storage");
        let tracks: Vec<PoseTrack> = load_tracks(&dir)
            .unwrap()
            .into_iter()
            .map(|(_, t)| t)
            .collect();
        let e = evidence(&tracks, &EvidenceOptions::default()).unwrap();
        let opening = e
            .relative_motion
            .iter()
            .find(|m| m.moving == "drawer" && m.relative_to == "cabinet")
            .unwrap_or_else(|| panic!("{e}"));
        assert!(
            (opening.net_translation_m[1] + 0.25).abs() < 0.01,
            "{opening:?}"
        );
    }
}
