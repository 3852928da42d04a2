//! `knowdemo scene TASK_DIR [--seed S] [--render FILE.png]`: prints a scene's index (entities, parts,
//! joints, regions) and an initial state x0 (the nominal one, or one sampled from a seed), and renders it
//! from the task camera.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use nalgebra::Isometry3;

use crate::cli::InputError;
use crate::scene::{Layout, RegionKind, SceneError, SceneIndex, Shape};

/// Arguments of `knowdemo scene`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A task folder holding `scene.json`, or a scene file.
    pub task: PathBuf,
    /// Sample the initial state x0 from the scene's variation with this seed (default: the nominal state
    /// written in the file).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Render x0 from the task camera to this PNG (needs the Python bridge).
    #[arg(long)]
    pub render: Option<PathBuf>,
    /// Leave the robot out of the render.
    #[arg(long)]
    pub no_robot: bool,
    /// Composite the render over this photo (8-bit RGB PNG or JPEG of the camera's size) instead of the
    /// scene camera's `background`.
    #[arg(long, value_name = "IMAGE", requires = "render")]
    pub background: Option<PathBuf>,
    /// Print the index and x0 as JSON (`{"index": ..., "x0": ...}`; x0 in the layout format the bridge
    /// reads) instead of the text summary.
    #[arg(long)]
    pub json: bool,
}

/// The scene file of a task folder or file argument.
pub fn scene_file(task: &Path) -> PathBuf {
    if task.is_dir() {
        task.join("scene.json")
    } else {
        task.to_path_buf()
    }
}

/// Loads a scene; bad input becomes an [`InputError`] (exit 2).
pub fn load(task: &Path) -> anyhow::Result<SceneIndex> {
    let file = scene_file(task);
    SceneIndex::load(&file).map_err(|e| match e {
        SceneError::Io { .. } | SceneError::Syntax { .. } | SceneError::Invalid { .. } => {
            anyhow::Error::new(InputError(e.to_string()))
        }
    })
}

fn fmt_pose(p: &Isometry3<f64>) -> String {
    let t = p.translation.vector;
    let (r, pi, y) = p.rotation.euler_angles();
    format!(
        "xyz [{:.4}, {:.4}, {:.4}] rpy [{:.4}, {:.4}, {:.4}]",
        t.x, t.y, t.z, r, pi, y
    )
}

fn fmt_shape(s: &Shape) -> String {
    match *s {
        Shape::Box { size } => format!("box {:.3} x {:.3} x {:.3}", size.x, size.y, size.z),
        Shape::Cylinder { radius, height } => format!("cylinder r {radius:.3} h {height:.3}"),
        Shape::Sphere { radius } => format!("sphere r {radius:.3}"),
        Shape::Rectangle { size_x, size_y } => format!("rectangle {size_x:.3} x {size_y:.3}"),
        Shape::Disc { radius } => format!("disc r {radius:.3}"),
        Shape::Annulus {
            inner_radius,
            outer_radius,
        } => format!("annulus r {inner_radius:.3}..{outer_radius:.3}"),
        Shape::CylinderSide { radius, height } => {
            format!("cylinder side r {radius:.3} h {height:.3}")
        }
    }
}

/// The text summary of an index and a layout.
pub fn summary(index: &SceneIndex, layout: &Layout) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "scene {} (task {})", index.file.display(), index.task);
    if !index.description.is_empty() {
        let _ = writeln!(s, "  {}", index.description);
    }
    let c = &index.camera;
    let _ = writeln!(
        s,
        "camera {}: {}x{} px, fx {:.1} fy {:.1} cx {:.1} cy {:.1} (fov_y {:.1} deg), world_from_camera {}",
        c.name,
        c.width,
        c.height,
        c.fx,
        c.fy,
        c.cx,
        c.cy,
        c.fov_y_rad().to_degrees(),
        fmt_pose(&c.world_from_camera)
    );
    if let Some(b) = &c.background {
        let _ = writeln!(
            s,
            "  background {} (renders composited over it)",
            b.path.display()
        );
    }
    let r = crate::backend::scene::robot_of(index);
    let _ = writeln!(
        s,
        "robot {}{} (base {} at the origin{}), home {:?}",
        r.urdf.display(),
        if index.robot.is_none() {
            " (no robot block: the prepared Panda)"
        } else {
            ""
        },
        r.base_link,
        if r.urdf.is_file() {
            ""
        } else {
            "; not prepared: run scripts/setup"
        },
        r.home
    );
    let _ = writeln!(s, "entities ({}):", index.entities().len());
    for e in index.entities() {
        let mut flags = vec![if e.fixed { "fixed" } else { "free" }];
        if e.distractor {
            flags.push("distractor");
        }
        if e.optional {
            flags.push("optional");
        }
        if e.physics_only {
            flags.push("physics only");
        }
        let _ = writeln!(
            s,
            "  {} [{}] {} asset {}",
            e.id,
            e.object_type(),
            flags.join(", "),
            e.asset_path.display()
        );
        let _ = writeln!(
            s,
            "    links: {}",
            e.asset.links.keys().cloned().collect::<Vec<_>>().join(", ")
        );
        for j in e.asset.movable_joints() {
            let unit = if j.kind == crate::scene::JointKind::Prismatic {
                "m"
            } else {
                "rad"
            };
            let (lo, hi) = j.limits.map(|l| (l.lower, l.upper)).unwrap_or_default();
            let a = j.axis;
            let _ = writeln!(
                s,
                "    joint {} {:?} {} -> {}, axis [{:.3}, {:.3}, {:.3}], limits [{lo}, {hi}] {unit}",
                j.name, j.kind, j.parent, j.child, a.x, a.y, a.z
            );
        }
        for p in e.asset.parts.values() {
            let joint = e
                .asset
                .moving_joint(&p.link)
                .map(|j| format!(", joint {}", j.name))
                .unwrap_or_default();
            let parent = p
                .parent
                .as_ref()
                .map(|x| format!(", parent {x}"))
                .unwrap_or_default();
            let region = p
                .region
                .as_ref()
                .map(|r| {
                    let axis = r
                        .axis
                        .map(|a| format!(", axis [{:.2}, {:.2}, {:.2}]", a.x, a.y, a.z))
                        .unwrap_or_default();
                    format!(": {} {}{axis}", r.kind.as_str(), fmt_shape(&r.shape))
                })
                .unwrap_or_default();
            let _ = writeln!(
                s,
                "    part {} (link {}{parent}{joint}, {} collision pieces){region}",
                p.name,
                p.link,
                p.collisions.len()
            );
        }
    }
    let _ = writeln!(s, "regions:");
    for kind in [
        RegionKind::ContactPatch,
        RegionKind::ContainmentVolume,
        RegionKind::SupportRegion,
    ] {
        let names: Vec<String> = index.regions(kind).iter().map(|r| r.label()).collect();
        let _ = writeln!(s, "  {}: {}", kind.as_str(), names.join(", "));
    }
    match layout.seed {
        Some(seed) => {
            let _ = writeln!(s, "x0 (seed {seed}):");
        }
        None => {
            let _ = writeln!(s, "x0 (nominal):");
        }
    }
    for e in index.entities() {
        let Some(pose) = layout.world_from_entity.get(&e.id) else {
            let _ = writeln!(s, "  {}: absent", e.id);
            continue;
        };
        let joints = layout
            .joint_positions
            .get(&e.id)
            .map(|q| {
                q.iter()
                    .map(|(n, v)| format!(" {n}={v:.4}"))
                    .collect::<String>()
            })
            .unwrap_or_default();
        let _ = writeln!(s, "  {}: {}{joints}", e.id, fmt_pose(pose));
    }
    s
}

/// Runs `knowdemo scene`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut index = load(&args.task)?;
    super::generate::apply_background(&mut index, args.background.as_deref())?;
    let layout = match args.seed {
        Some(seed) => index.sample_layout(seed).map_err(|e| {
            anyhow::Error::new(InputError(format!("{}: {e}", index.file.display())))
        })?,
        None => index.nominal_layout().clone(),
    };
    if args.json {
        let doc = serde_json::json!({"index": index.to_json(), "x0": layout.to_json()});
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        print!("{}", summary(&index, &layout));
    }
    if let Some(out) = &args.render {
        let with_robot = !args.no_robot && crate::backend::scene::robot_of(&index).urdf.is_file();
        let out_abs = std::path::absolute(out).unwrap_or_else(|_| out.clone());
        let report = crate::backend::scene::render(&index, &layout, with_robot, &out_abs)
            .with_context(|| format!("rendering {}", index.file.display()))?;
        println!(
            "rendered {}x{} to {}{}",
            report.width,
            report.height,
            report.path.display(),
            if report.robot {
                " (with the robot)"
            } else {
                ""
            }
        );
    }
    Ok(ExitCode::SUCCESS)
}
