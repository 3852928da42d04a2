//! The cameras an episode records, by name: `front` (the task's fixed external camera, the paper's) and
//! `wrist` (the camera on the Panda's hand, [`crate::dataset::WristCamera`]). `generate --cameras` and
//! `evaluate --cameras` take them as a comma-separated list; the names are also the exports' feature
//! names (`observation.images.<name>`, robomimic `obs/<name>_image`).

/// Name of the task's fixed external camera.
pub const FRONT: &str = "front";
/// Name of the camera on the Panda's hand.
pub const WRIST: &str = crate::dataset::episode::WRIST_FRAME_ID;
/// Every camera name, in the order episodes and exports list them.
pub const NAMES: [&str; 2] = [FRONT, WRIST];

/// Which cameras a run records. The fixed camera is always among them (an episode's images and its
/// calibration are the fixed camera's); the wrist camera is optional.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CameraSet {
    /// Whether the wrist camera is recorded too.
    pub wrist: bool,
}

impl CameraSet {
    /// The set as `--cameras` writes it: `front` or `front,wrist`.
    pub fn as_flag(&self) -> &'static str {
        if self.wrist {
            "front,wrist"
        } else {
            FRONT
        }
    }

    /// The wrist camera a run with images of side `image_size` records (`None`: no images, or no
    /// `wrist` in the set).
    pub fn wrist_camera(&self, image_size: Option<u32>) -> Option<crate::dataset::WristCamera> {
        image_size
            .filter(|_| self.wrist)
            .map(crate::dataset::WristCamera::panda)
    }

    /// The camera names of the set, in [`NAMES`] order.
    pub fn names(&self) -> Vec<&'static str> {
        NAMES
            .into_iter()
            .filter(|n| *n == FRONT || self.wrist)
            .collect()
    }
}

/// The cameras an episode file has images of ([`FRONT`], then [`WRIST`]), from its summary's message
/// counts.
pub fn recorded(summary: &crate::dataset::EpisodeSummary) -> Vec<&'static str> {
    use crate::dataset::schema::{TOPIC_IMAGE, TOPIC_WRIST_IMAGE};
    [(FRONT, TOPIC_IMAGE), (WRIST, TOPIC_WRIST_IMAGE)]
        .into_iter()
        .filter(|(_, topic)| summary.message_counts.get(*topic).is_some_and(|&n| n > 0))
        .map(|(camera, _)| camera)
        .collect()
}

/// Parses a `--cameras` list: names from [`NAMES`] separated by commas (spaces around them are
/// ignored), each at most once, `front` among them.
///
/// Errors: a message naming the unknown, repeated or missing camera.
pub fn parse_cameras(text: &str) -> Result<CameraSet, String> {
    let mut set = CameraSet::default();
    let mut front = false;
    for name in text.split(',').map(str::trim) {
        let seen = match name {
            FRONT => std::mem::replace(&mut front, true),
            WRIST => std::mem::replace(&mut set.wrist, true),
            "" => return Err(format!("empty camera name in `{text}`")),
            other => {
                return Err(format!(
                    "unknown camera `{other}` (known: {})",
                    NAMES.join(", ")
                ))
            }
        };
        if seen {
            return Err(format!("camera `{name}` is listed twice"));
        }
    }
    if !front {
        return Err(format!(
            "`{text}` lacks `{FRONT}`: every episode records the task's fixed camera"
        ));
    }
    Ok(set)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camera_lists_parse_to_their_sets() {
        assert_eq!(parse_cameras("front"), Ok(CameraSet { wrist: false }));
        assert_eq!(parse_cameras("front,wrist"), Ok(CameraSet { wrist: true }));
        assert_eq!(
            parse_cameras(" wrist , front"),
            Ok(CameraSet { wrist: true })
        );
        assert_eq!(CameraSet { wrist: true }.as_flag(), "front,wrist");
        assert_eq!(CameraSet { wrist: false }.names(), vec!["front"]);
        assert_eq!(CameraSet { wrist: true }.names(), vec!["front", "wrist"]);
        for flag in ["front", "front,wrist"] {
            assert_eq!(parse_cameras(flag).map(|s| s.as_flag()), Ok(flag));
        }
    }

    #[test]
    fn bad_camera_lists_say_what_is_wrong() {
        let unknown = parse_cameras("front,side").unwrap_err();
        assert!(unknown.contains("unknown camera `side`"), "{unknown}");
        assert!(unknown.contains("front, wrist"), "{unknown}");
        assert!(parse_cameras("front,front")
            .unwrap_err()
            .contains("`front` is listed twice"));
        assert!(parse_cameras("wrist")
            .unwrap_err()
            .contains("lacks `front`"));
        assert!(parse_cameras("").unwrap_err().contains("empty camera name"));
        assert!(parse_cameras("front,")
            .unwrap_err()
            .contains("empty camera name"));
    }
}
