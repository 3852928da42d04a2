//! Times and frames: video evidence inside the source video, subtask intervals whose frames agree with their
//! times, and the slack both are checked with.

use super::Checker;
use crate::knowledge::{Interval, Problem, Provenance};

/// Slack allowed between a time and a frame index, in frames.
pub(super) const FRAME_SLACK: f64 = 1.5;
/// Slack on times, seconds.
pub(super) const TIME_SLACK_S: f64 = 1e-6;

impl<'a> Checker<'a> {
    pub(super) fn provenance(&mut self, p: &Provenance, path: &str) {
        let (fps, duration) = (self.k.source.fps, self.k.source.duration_s);
        match p {
            Provenance::Video {
                start_s,
                end_s,
                frames,
                ..
            } => {
                if !(start_s.is_finite()
                    && end_s.is_finite()
                    && *start_s >= -TIME_SLACK_S
                    && start_s <= end_s
                    && *end_s <= duration + TIME_SLACK_S)
                {
                    self.push(
                        format!("{path}.provenance"),
                        Problem::Time(format!(
                            "video evidence [{start_s}, {end_s}] s must satisfy 0 <= start_s <= end_s <= {duration} (the video's length)"
                        )),
                    );
                }
                for (i, f) in frames.iter().enumerate() {
                    let t = *f as f64 / fps;
                    if t < start_s - FRAME_SLACK / fps || t > end_s + FRAME_SLACK / fps {
                        self.push(
                            format!("{path}.provenance.frames[{i}]"),
                            Problem::Time(format!(
                                "frame {f} ({t:.3} s) lies outside the evidence clip [{start_s}, {end_s}] s"
                            )),
                        );
                    }
                }
            }
            Provenance::Deduction { rationale } => {
                if rationale.trim().is_empty() {
                    self.push(
                        format!("{path}.provenance.rationale"),
                        Problem::Empty {
                            what: "deduction rationale",
                        },
                    );
                }
            }
        }
    }

    pub(super) fn interval(&mut self, iv: &Interval, path: &str) {
        let (fps, duration) = (self.k.source.fps, self.k.source.duration_s);
        if !(iv.start_s.is_finite()
            && iv.end_s.is_finite()
            && iv.start_s >= -TIME_SLACK_S
            && iv.start_s < iv.end_s
            && iv.end_s <= duration + TIME_SLACK_S)
        {
            self.push(
                path.to_string(),
                Problem::Time(format!(
                    "interval [{}, {}] s must satisfy 0 <= start_s < end_s <= {duration} (the video's length)",
                    iv.start_s, iv.end_s
                )),
            );
            return;
        }
        for (name, frame, t) in [
            ("start_frame", iv.start_frame, iv.start_s),
            ("end_frame", iv.end_frame, iv.end_s),
        ] {
            if (frame as f64 - t * fps).abs() > FRAME_SLACK {
                self.push(
                    format!("{path}.{name}"),
                    Problem::Time(format!(
                        "frame {frame} does not match {t} s at {fps} fps (expected about {:.0})",
                        t * fps
                    )),
                );
            }
        }
    }
}
