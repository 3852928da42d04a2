//! Writes the synthetic pose tracks of the five bundled tasks (`models/tasks/<task>/motion/*.json`), in the
//! form a FoundationPose-style tracker writes: `camera_from_object` at every frame of a 30 fps video, the
//! source camera about 1 m from the objects, looking slightly down. Motions are minimum-jerk segments with
//! human-scale durations. Deterministic: the same files every run.
//!
//! Run through `scripts/gen-motion` (or `cargo run --example gen_motion -- models/tasks`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use knowdemo::motion::interpolate;

const FPS: f64 = 30.0;

/// Minimum-jerk progress from 0 at `t0` to 1 at `t1` (held outside).
fn mj(t: f64, t0: f64, t1: f64) -> f64 {
    let u = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
    u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
}

fn pose(x: f64, y: f64, z: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
    )
}

/// A piecewise motion: hold the first keyframe, then minimum-jerk segments between consecutive keyframes
/// `(t_start_of_motion, t_end_of_motion, pose_at_end)`.
fn keyframed(
    t: f64,
    start: Isometry3<f64>,
    segments: &[(f64, f64, Isometry3<f64>)],
) -> Isometry3<f64> {
    let mut current = start;
    for (t0, t1, target) in segments {
        if t <= *t0 {
            return current;
        }
        if t < *t1 {
            return interpolate(&current, target, mj(t, *t0, *t1));
        }
        current = *target;
    }
    current
}

/// `camera_from_scene` for a camera at `eye` looking at `target` (optical frame: x right, y down, z forward),
/// the scene frame having z up.
fn camera_from_scene(eye: Point3<f64>, target: Point3<f64>) -> Isometry3<f64> {
    let z = (target - eye).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let y = z.cross(&x);
    let rot = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[x, y, z]));
    let scene_from_camera = Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&rot),
    );
    scene_from_camera.inverse()
}

struct Track {
    id: &'static str,
    object: &'static str,
    part: Option<&'static str>,
    extent: [f64; 3],
    scene_from_object: Box<dyn Fn(f64) -> Isometry3<f64>>,
}

fn write_task(root: &Path, task: &str, duration_s: f64, tracks: Vec<Track>) -> std::io::Result<()> {
    let camera = camera_from_scene(Point3::new(0.05, -0.85, 0.75), Point3::new(0.0, 0.2, 0.25));
    let dir: PathBuf = root.join(task).join("motion");
    std::fs::create_dir_all(&dir)?;
    let frames = (duration_s * FPS).round() as u64;
    for tr in tracks {
        let mut s = String::new();
        let part = tr
            .part
            .map(|p| format!("  \"part\": \"{p}\",\n"))
            .unwrap_or_default();
        let _ = write!(
            s,
            "{{\n  \"format\": \"knowdemo.pose_track/1\",\n  \"id\": \"{}\",\n  \"object\": \"{}\",\n{part}  \"frame\": \"camera\",\n  \"tracker\": \"synthetic (scripts/gen-motion): minimum-jerk keyframes, FoundationPose-style camera_from_object\",\n  \"extent_m\": [{}, {}, {}],\n  \"samples\": [\n",
            tr.id, tr.object, tr.extent[0], tr.extent[1], tr.extent[2]
        );
        for f in 0..=frames {
            let t = f as f64 / FPS;
            let p = camera * (tr.scene_from_object)(t);
            let v = p.translation.vector;
            let mut q = p.rotation.into_inner();
            if q.w < 0.0 {
                q = -q;
            }
            let _ = writeln!(
                s,
                "    {{\"t_s\": {:.6}, \"frame\": {f}, \"translation\": [{:.6}, {:.6}, {:.6}], \"quaternion_wxyz\": [{:.8}, {:.8}, {:.8}, {:.8}]}}{}",
                t,
                v.x,
                v.y,
                v.z,
                q.w,
                q.i,
                q.j,
                q.k,
                if f == frames { "" } else { "," }
            );
        }
        s.push_str("  ]\n}\n");
        let s = s
            .replace("-0.000000,", "0.000000,")
            .replace("-0.000000]", "0.000000]");
        std::fs::write(dir.join(format!("{}.json", tr.id)), s)?;
    }
    Ok(())
}

fn cabinet() -> Isometry3<f64> {
    pose(0.0, 0.3, 0.0, 0.0)
}

/// The upper drawer at opening `q` metres (pulled toward the camera, -y).
fn drawer(q: f64) -> Isometry3<f64> {
    cabinet() * pose(0.0, -q, 0.35, 0.0)
}

fn drawer_storage(root: &Path) -> std::io::Result<()> {
    let opening = |t: f64| 0.25 * mj(t, 1.0, 3.2) - 0.25 * mj(t, 10.5, 13.2);
    let in_drawer = pose(0.0, -0.08, -0.04, 0.0);
    let banana = move |t: f64| {
        if t >= 8.2 {
            return drawer(opening(t)) * in_drawer;
        }
        let start = pose(0.3, -0.05, 0.02, 0.3);
        let target = drawer(0.25) * in_drawer;
        let above = Isometry3::from_parts(
            Translation3::from(target.translation.vector + Vector3::new(0.0, 0.0, 0.14)),
            target.rotation,
        );
        keyframed(
            t,
            start,
            &[
                (4.8, 5.8, pose(0.3, -0.05, 0.25, 0.3)),
                (5.8, 7.2, above),
                (7.2, 8.0, target),
            ],
        )
    };
    write_task(
        root,
        "drawer_storage",
        16.0,
        vec![
            Track {
                id: "cabinet",
                object: "cabinet",
                part: None,
                extent: [0.4, 0.4, 0.5],
                scene_from_object: Box::new(|_| cabinet()),
            },
            Track {
                id: "drawer",
                object: "cabinet",
                part: Some("drawer"),
                extent: [0.36, 0.35, 0.12],
                scene_from_object: Box::new(move |t| drawer(opening(t))),
            },
            Track {
                id: "banana",
                object: "banana",
                part: None,
                extent: [0.19, 0.04, 0.035],
                scene_from_object: Box::new(banana),
            },
        ],
    )
}

fn two_fruit_placement(root: &Path) -> std::io::Result<()> {
    let plate = pose(0.0, 0.2, 0.0, 0.0);
    let banana = |t: f64| {
        keyframed(
            t,
            pose(0.25, -0.05, 0.02, 0.4),
            &[
                (1.2, 2.2, pose(0.25, -0.05, 0.2, 0.4)),
                (2.2, 4.0, pose(0.05, 0.2, 0.15, 0.0)),
                (4.0, 5.0, pose(0.05, 0.2, 0.035, 0.0)),
            ],
        )
    };
    let orange = |t: f64| {
        keyframed(
            t,
            pose(-0.25, -0.05, 0.0375, 0.0),
            &[
                (7.2, 8.2, pose(-0.25, -0.05, 0.2, 0.2)),
                (8.2, 10.0, pose(-0.06, 0.2, 0.16, 0.3)),
                (10.0, 11.0, pose(-0.06, 0.2, 0.0525, 0.3)),
            ],
        )
    };
    write_task(
        root,
        "two_fruit_placement",
        14.0,
        vec![
            Track {
                id: "plate",
                object: "plate",
                part: None,
                extent: [0.24, 0.24, 0.02],
                scene_from_object: Box::new(move |_| plate),
            },
            Track {
                id: "banana",
                object: "banana",
                part: None,
                extent: [0.19, 0.04, 0.035],
                scene_from_object: Box::new(banana),
            },
            Track {
                id: "orange",
                object: "orange",
                part: None,
                extent: [0.075, 0.075, 0.075],
                scene_from_object: Box::new(orange),
            },
        ],
    )
}

fn close_microwave(root: &Path) -> std::io::Result<()> {
    let microwave = pose(0.0, 0.3, 0.0, 0.0);
    // Door frame at the hinge (left front edge); the joint opens toward the camera.
    let angle = |t: f64| 1.6 - 1.6 * mj(t, 1.8, 4.2);
    let door =
        move |t: f64| microwave * pose(-0.25, -0.175, 0.0, 0.0) * pose(0.0, 0.0, 0.0, -angle(t));
    write_task(
        root,
        "close_microwave",
        8.0,
        vec![
            Track {
                id: "microwave",
                object: "microwave",
                part: None,
                extent: [0.5, 0.35, 0.3],
                scene_from_object: Box::new(move |_| microwave),
            },
            Track {
                id: "door",
                object: "microwave",
                part: Some("door"),
                extent: [0.5, 0.03, 0.3],
                scene_from_object: Box::new(door),
            },
        ],
    )
}

fn tilt(p: Isometry3<f64>, roll: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        p.translation,
        p.rotation * UnitQuaternion::from_euler_angles(roll, 0.0, 0.0),
    )
}

fn cup_in_drawer(root: &Path) -> std::io::Result<()> {
    let target = drawer(0.25) * pose(0.0, -0.08, -0.055, 0.0);
    let cup = move |t: f64| {
        let above = pose(target.translation.x, target.translation.y, 0.58, 0.0);
        keyframed(
            t,
            pose(0.1, 0.3, 0.5, 0.0),
            &[
                (1.4, 2.4, pose(0.1, 0.3, 0.68, 0.0)),
                // The hand reorients the cup while carrying it forward, then sets it upright again.
                (2.4, 4.2, tilt(pose(0.05, 0.1, 0.64, 0.2), 0.6)),
                (4.2, 5.5, above),
                (5.5, 7.0, target),
            ],
        )
    };
    write_task(
        root,
        "cup_in_drawer",
        10.0,
        vec![
            Track {
                id: "cabinet",
                object: "cabinet",
                part: None,
                extent: [0.4, 0.4, 0.5],
                scene_from_object: Box::new(|_| cabinet()),
            },
            Track {
                id: "drawer",
                object: "cabinet",
                part: Some("drawer"),
                extent: [0.36, 0.35, 0.12],
                scene_from_object: Box::new(|_| drawer(0.25)),
            },
            Track {
                id: "cup",
                object: "cup",
                part: None,
                extent: [0.08, 0.08, 0.1],
                scene_from_object: Box::new(cup),
            },
        ],
    )
}

fn cup_to_cabinet(root: &Path) -> std::io::Result<()> {
    let cup = |t: f64| {
        keyframed(
            t,
            pose(0.0, -0.02, 0.0, 0.0),
            &[
                // Slid out from under the extended drawer, toward the camera, barely lifted.
                (1.4, 3.0, pose(0.0, -0.25, 0.03, 0.0)),
                (3.0, 4.5, pose(0.0, -0.25, 0.65, 0.0)),
                (4.5, 6.5, pose(0.05, 0.3, 0.6, -0.3)),
                (6.5, 7.8, pose(0.05, 0.3, 0.5, -0.3)),
            ],
        )
    };
    write_task(
        root,
        "cup_to_cabinet",
        10.0,
        vec![
            Track {
                id: "cabinet",
                object: "cabinet",
                part: None,
                extent: [0.4, 0.4, 0.5],
                scene_from_object: Box::new(|_| cabinet()),
            },
            Track {
                id: "cup",
                object: "cup",
                part: None,
                extent: [0.08, 0.08, 0.1],
                scene_from_object: Box::new(cup),
            },
        ],
    )
}

fn main() -> std::process::ExitCode {
    let root = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("models/tasks"));
    let result = drawer_storage(&root)
        .and_then(|()| two_fruit_placement(&root))
        .and_then(|()| close_microwave(&root))
        .and_then(|()| cup_in_drawer(&root))
        .and_then(|()| cup_to_cabinet(&root));
    match result {
        Ok(()) => {
            println!("wrote the pose tracks under {}", root.display());
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::from(1)
        }
    }
}
