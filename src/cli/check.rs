//! `knowdemo check TASK_DIR`: validates a task folder's `knowledge.json` and the pose tracks it references and
//! prints a readable summary. Exit 0 when valid; exit 2 with every error when not.

use std::fmt::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

use crate::cli::InputError;
use crate::knowledge::{summary, Knowledge, KNOWLEDGE_FILE};
use crate::motion::{load_task_motions, MotionClip};

/// Rate at which motion clips are sampled for the summary, hertz.
const CLIP_RATE_HZ: f64 = 30.0;

/// Arguments of `knowdemo check`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A task folder (holding knowledge.json) or a knowledge file.
    pub task: PathBuf,
}

/// Validates and prints the summary.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let (file, dir) = if args.task.is_dir() {
        (args.task.join(KNOWLEDGE_FILE), args.task.clone())
    } else {
        let dir = args
            .task
            .parent()
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from("."));
        (args.task.clone(), dir)
    };
    let text = crate::fsutil::read_input(&file)
        .map_err(|e| {
            InputError(format!(
                "{}: cannot read the knowledge: {e}",
                file.display()
            ))
        })
        .map_err(anyhow::Error::new)?;
    let (knowledge, clips, lines) = check_text(&text, &file, &dir);
    if !lines.is_empty() {
        let n = lines.len();
        let mut msg = format!(
            "{} is not valid ({n} error{}):",
            dir.display(),
            if n == 1 { "" } else { "s" }
        );
        for l in &lines {
            let _ = write!(msg, "\n  {l}");
        }
        return Err(anyhow::Error::new(InputError(msg)));
    }
    let k = knowledge.context("the knowledge did not parse")?;
    print!("{}", summary(&k));
    println!("\nmotion clips (relative motion, sampled at {CLIP_RATE_HZ} Hz):");
    if clips.is_empty() {
        println!("  (none)");
    }
    for c in &clips {
        let s = c.reference_from_object.samples();
        let (Some(first), Some(last)) = (s.first(), s.last()) else {
            continue;
        };
        let d = last.pose.translation.vector - first.pose.translation.vector;
        let angle = (first.pose.rotation.inverse() * last.pose.rotation).angle();
        println!(
            "  {c}; net translation ({}, {}, {}) m, rotation {} rad",
            fixed3(d.x),
            fixed3(d.y),
            fixed3(d.z),
            fixed3(angle)
        );
    }
    println!("\nvalid: {}", file.display());
    Ok(ExitCode::SUCCESS)
}

/// Runs every check of `knowdemo check` on the knowledge text of `file` in the task folder `dir`: the
/// knowledge, its tracks and motion clips. Returns the knowledge (when it parsed), the clips and every error.
pub(crate) fn check_text(
    text: &str,
    file: &std::path::Path,
    dir: &std::path::Path,
) -> (Option<Knowledge>, Vec<MotionClip>, Vec<String>) {
    let (knowledge, mut errors) = Knowledge::parse_and_check(text, file);
    let mut lines: Vec<String> = errors.drain(..).map(|e| e.to_string()).collect();
    let mut clips = Vec::new();
    if let Some(k) = &knowledge {
        match load_task_motions(dir, k, CLIP_RATE_HZ) {
            Ok((_, c)) => clips = c,
            Err(es) => lines.extend(es.iter().map(|e| e.to_string())),
        }
    }
    (knowledge, clips, lines)
}

/// Three decimals without a sign on zero (`-0.000` reads as noise in a summary).
fn fixed3(x: f64) -> String {
    let r = (x * 1000.0).round() / 1000.0 + 0.0;
    format!("{r:.3}")
}
