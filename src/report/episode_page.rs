//! One episode's page: its execution labels and attempt, the camera images as a strip (a sampled subset,
//! written beside the page), joint positions, velocities and the gripper over time with the gripper's
//! grasp and release marked, and its 3-D replay.

use crate::dataset::episode::ARM_JOINT_NAMES;
use crate::dataset::{Episode, EpisodeEntry, StoredCameraImages, StoredImage};
use crate::generate::AttemptOutcome;

use super::charts::{format_value, time_series, Series};
use super::html::{escape, figure, note, page, table, Cell};
use super::ReportError;

/// A file the page refers to, to be written beside it.
#[derive(Debug, Clone, PartialEq)]
pub struct Asset {
    /// Path relative to the page's directory.
    pub path: String,
    pub data: Vec<u8>,
}

/// `count` indices spread evenly over `0..len` (first and last included), in order, without repeats.
pub fn sample_indices(len: usize, count: usize) -> Vec<usize> {
    if len == 0 || count == 0 {
        return Vec::new();
    }
    if count >= len {
        return (0..len).collect();
    }
    if count == 1 {
        return vec![0];
    }
    let mut out: Vec<usize> = (0..count)
        .map(|i| ((i * (len - 1)) as f64 / (count - 1) as f64).round() as usize)
        .collect();
    out.dedup();
    out
}

/// The instants the gripper command changes: `(time, "grasp")` when it closes, `(time, "release")` when
/// it opens.
pub fn gripper_events(episode: &Episode) -> Vec<(f64, String)> {
    let mut out = Vec::new();
    let mut last = episode.frames.first().map(|f| f.action.gripper_close);
    for f in episode.frames.iter().skip(1) {
        let now = f.action.gripper_close;
        if last != Some(now) {
            out.push((f.time_s, if now { "grasp" } else { "release" }.to_string()));
        }
        last = Some(now);
    }
    out
}

fn extension(format: &str) -> &str {
    match format {
        "jpeg" | "jpg" => "jpg",
        "png" => "png",
        _ => "bin",
    }
}

/// What an episode page shows besides the episode itself.
#[derive(Debug, Clone, Copy)]
pub struct EpisodeContext<'a> {
    pub entry: &'a EpisodeEntry,
    /// The attempt that recorded it.
    pub outcome: Option<&'a AttemptOutcome>,
    /// The replay page relative to this page, when one was written.
    pub replay: Option<&'a str>,
    /// Why there is no replay, when there is none.
    pub no_replay: Option<&'a str>,
    /// Images in the strip at most.
    pub images: usize,
}

/// A strip of up to `count` of `images` (evenly spaced) into `body`, their files `<prefix>_<frame>.<ext>`
/// into `assets`.
fn image_strip(
    body: &mut String,
    assets: &mut Vec<Asset>,
    episode: &Episode,
    images: &[StoredImage],
    prefix: &str,
    count: usize,
) {
    let shown = sample_indices(images.len(), count);
    body.push_str(&format!(
        "<p>{} of the episode's {} images, evenly spaced.</p>\n<div class=\"strip\">",
        shown.len(),
        images.len()
    ));
    for k in shown {
        let Some(image) = images.get(k) else { continue };
        let path = format!("{prefix}_{:06}.{}", image.frame, extension(&image.format));
        let time = episode.frames.get(image.frame).map_or(0.0, |f| f.time_s);
        body.push_str(&format!(
            "<figure><img src=\"{}\" alt=\"frame {}\"><figcaption>{time:.1} s</figcaption></figure>",
            escape(&path),
            image.frame
        ));
        assets.push(Asset {
            path,
            data: image.data.clone(),
        });
    }
    body.push_str("</div>\n");
}

/// The page of one episode and the image files it shows (in `<stem>/`, beside the page, where `stem`
/// is the episode file's stem).
///
/// Errors: [`ReportError::Chart`].
pub fn episode_page(
    cx: EpisodeContext<'_>,
    episode: &Episode,
    camera_images: &StoredCameraImages,
) -> Result<(String, Vec<Asset>), ReportError> {
    let images = &camera_images.front;
    let entry = cx.entry;
    let stem = std::path::Path::new(&entry.file)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| entry.file.replace('/', "_"));
    let mut body = String::new();
    let mut rows = vec![
        vec![Cell::Text("file".into()), Cell::Text(entry.file.clone())],
        vec![
            Cell::Text("instruction".into()),
            Cell::Text(episode.task.clone()),
        ],
        vec![
            Cell::Text("execution mode".into()),
            Cell::Text(entry.mode.clone()),
        ],
        vec![
            Cell::Text("frames".into()),
            Cell::Num(episode.frames.len().to_string()),
        ],
        vec![
            Cell::Text("duration (s)".into()),
            Cell::Num(format!("{:.2}", episode.duration_s())),
        ],
        vec![
            Cell::Text("rate (Hz)".into()),
            Cell::Num(format_value(episode.rate_hz)),
        ],
    ];
    if let Some(o) = cx.outcome {
        rows.push(vec![
            Cell::Text("attempt".into()),
            Cell::Num(o.attempt.to_string()),
        ]);
        let opt = |v: Option<f64>| v.map(format_value).unwrap_or_else(|| "-".into());
        rows.push(vec![
            Cell::Text("plan duration (s)".into()),
            Cell::Num(opt(o.duration_s)),
        ]);
        rows.push(vec![
            Cell::Text("joint path length (rad)".into()),
            Cell::Num(opt(o.path_length_rad)),
        ]);
        rows.push(vec![
            Cell::Text("max joint jerk (rad/s^3)".into()),
            Cell::Num(opt(o.max_jerk)),
        ]);
        rows.push(vec![
            Cell::Text("min clearance (mm)".into()),
            Cell::Num(opt(o.min_clearance_m.map(|c| c * 1e3))),
        ]);
        rows.push(vec![
            Cell::Text("planning (s)".into()),
            Cell::Num(format!("{:.2}", o.planning_s)),
        ]);
        rows.push(vec![
            Cell::Text("simulation (s)".into()),
            Cell::Num(format!("{:.2}", o.simulation_s)),
        ]);
    }
    body.push_str(&table(&["", ""], &rows));
    body.push_str("<h2 id=\"labels\">Execution labels</h2>\n");
    let label_rows: Vec<Vec<Cell>> = episode
        .labels
        .subtasks
        .iter()
        .map(|s| {
            vec![
                Cell::Text(s.subtask.clone()),
                Cell::Text(s.target_entities.join(", ")),
                Cell::Text(s.contact_part.clone()),
                Cell::Text(s.interaction_mode.clone()),
                Cell::Text(s.grasp_strategy.clone().unwrap_or_else(|| "-".into())),
            ]
        })
        .collect();
    body.push_str(&table(
        &[
            "subtask (in execution order)",
            "target entities",
            "contact part",
            "interaction mode",
            "grasp strategy",
        ],
        &label_rows,
    ));
    body.push_str("<h2 id=\"replay\">3-D replay</h2>\n");
    match cx.replay {
        Some(replay) => body.push_str(&format!(
            "<p><a href=\"{0}\">Open the replay on its own page</a> (Drake's Meshcat: drag to orbit; \
             play, pause and the time slider at the bottom). The robot and the objects move as recorded; \
             the articulated parts stay at the attempt's initial state (episodes record no joint of the \
             scene's assets).</p>\n<iframe class=\"replay\" src=\"{0}\" title=\"3-D replay\"></iframe>\n",
            escape(replay)
        )),
        None => body.push_str(&note("no-replay", cx.no_replay.unwrap_or("No replay was written."))),
    }
    body.push_str("<h2 id=\"images\">Camera</h2>\n");
    let mut assets = Vec::new();
    if images.is_empty() {
        body.push_str("<p>The episode holds no images.</p>\n");
    } else {
        image_strip(
            &mut body,
            &mut assets,
            episode,
            images,
            &format!("{stem}/frame"),
            cx.images,
        );
    }
    if !camera_images.wrist.is_empty() {
        body.push_str("<h2 id=\"wrist-images\">Wrist camera</h2>\n");
        let prefix = format!("{stem}/wrist_frame");
        image_strip(
            &mut body,
            &mut assets,
            episode,
            &camera_images.wrist,
            &prefix,
            cx.images,
        );
    }
    body.push_str("<h2 id=\"signals\">Joint states and gripper</h2>\n");
    let events = gripper_events(episode);
    body.push_str(
        "<p>Dashed lines: the gripper command closes (grasp) or opens (release), the boundaries between \
         the subtasks' grasps and releases (the episode records no other subtask times).</p>\n",
    );
    let t: Vec<f64> = episode.frames.iter().map(|f| f.time_s).collect();
    let joints = |f: fn(&crate::dataset::Frame) -> &[f64; 7]| -> Vec<Series> {
        ARM_JOINT_NAMES
            .iter()
            .enumerate()
            .map(|(j, name)| Series {
                name: (*name).to_string(),
                values: episode
                    .frames
                    .iter()
                    .map(|fr| f(fr).get(j).copied().unwrap_or(f64::NAN))
                    .collect(),
            })
            .collect()
    };
    let q = time_series(
        "Joint positions",
        "rad",
        &t,
        &joints(|f| &f.joint_positions_rad),
        &events,
    )?;
    body.push_str(&figure("joint-positions", q.as_deref(), "No frames."));
    let qd = time_series(
        "Joint velocities",
        "rad/s",
        &t,
        &joints(|f| &f.joint_velocities_rad_s),
        &events,
    )?;
    body.push_str(&figure("joint-velocities", qd.as_deref(), "No frames."));
    let gripper = [
        Series {
            name: "width (m)".into(),
            values: episode.frames.iter().map(|f| f.gripper_width_m).collect(),
        },
        Series {
            name: "command (closed = 0.08)".into(),
            values: episode
                .frames
                .iter()
                .map(|f| {
                    if f.action.gripper_close {
                        crate::robot::GRIPPER_MAX_WIDTH_M
                    } else {
                        0.0
                    }
                })
                .collect(),
        },
    ];
    let g = time_series("Gripper", "m", &t, &gripper, &events)?;
    body.push_str(&figure("gripper", g.as_deref(), "No frames."));
    let title = format!("Episode {}", entry.file);
    Ok((
        page(
            &title,
            &[
                ("../index.html", "run"),
                ("../index.html#episodes", "episodes"),
            ],
            &body,
        ),
        assets,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sampled_indices_span_the_range() {
        assert_eq!(sample_indices(10, 3), vec![0, 5, 9]);
        assert_eq!(sample_indices(3, 8), vec![0, 1, 2]);
        assert_eq!(sample_indices(5, 1), vec![0]);
        assert!(sample_indices(0, 4).is_empty());
        assert_eq!(sample_indices(100, 12).len(), 12);
    }

    #[test]
    fn gripper_events_mark_each_change() {
        let mut e = crate::dataset::sample::drawer_storage_episode(
            6,
            crate::dataset::sample::Closure::HandleGrasp,
            8,
            8,
        );
        for (k, f) in e.frames.iter_mut().enumerate() {
            f.time_s = k as f64;
            f.action.gripper_close = (2..4).contains(&k);
        }
        assert_eq!(
            gripper_events(&e),
            vec![(2.0, "grasp".to_string()), (4.0, "release".to_string())]
        );
    }
}
