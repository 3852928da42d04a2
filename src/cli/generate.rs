//! `knowdemo generate TASK_DIR --budget B --seed S --out DIR`: the main job. Samples B candidate attempts,
//! plans each completely, simulates the plan in Drake, accepts it by the subtask monitors, the knowledge's
//! goals and the execution-label check, and records each verified demonstration as an MCAP episode in
//! `DIR/episodes/` (listed by `DIR/index.jsonl`). Prints a progress bar while it runs and a final table;
//! writes `DIR/summary.json`. Ctrl-C stops after the current step: finished episodes stay, the summary
//! says `"interrupted": true`. With `--report`, writes the dataset's HTML report into `DIR/report`.
//!
//! A run is a deterministic function of (task, settings, seed, attempts): `--attempts START..END` runs a
//! range of it (`--budget N` is `0..N`), `--resume` continues an interrupted directory from its journal,
//! `--append` adds other attempts of the same run (see `docs/cluster.md`).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;

use crate::attempt::CandidateConfig;
use crate::backend::planning::DrakeTaskBackend;
use crate::cli::progress::ProgressDisplay;
use crate::dataset::journal::{Journal, JournalLine, RunIdentity, JOURNAL_FILE};
use crate::dataset::DatasetWriter;
use crate::generate::{
    generate, AttemptRecord, GenerateSettings, GenerateSummary, Progress, Stage, TaskContext,
};
use crate::validate::{ContactModel, SimulationOptions};

use super::InputError;

/// Arguments of `knowdemo generate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A task folder holding knowledge.json and scene.json.
    pub task: PathBuf,
    /// The attempt budget B: candidates sampled (each planned, simulated and checked); the attempts
    /// 0..B of the run. Default 10.
    #[arg(long, conflicts_with = "attempts")]
    pub budget: Option<usize>,
    /// The attempts START..END (END exclusive) of the run seeded --seed, instead of --budget: shards of
    /// one run, merged with `knowdemo dataset merge`, give the same episodes as one run over them all.
    #[arg(long, value_name = "START..END", value_parser = parse_attempts)]
    pub attempts: Option<(u64, u64)>,
    /// Continue an interrupted run in --out: its finished attempts (verified or failed, from
    /// DIR/journal.jsonl) are kept and the others run; the result equals an uninterrupted run's.
    #[arg(long, conflicts_with = "append")]
    pub resume: bool,
    /// The run seed (layouts, grasps, placements, planner).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The dataset directory (episodes, index.jsonl, summary.json).
    #[arg(long)]
    pub out: PathBuf,
    /// Add other attempts of the same run (same task, settings and seed) to the dataset in DIR.
    #[arg(long)]
    pub append: bool,
    /// Turn task guidance off (strategy and approach rule drawn uniformly).
    #[arg(long)]
    pub no_guidance: bool,
    /// Keep only the demonstrated contacts and the observed order.
    #[arg(long)]
    pub reference_only: bool,
    /// Generate from the knowledge completed by `knowdemo complete`'s rules (variations derived from the
    /// goals and the scene's parts, added to those written); the episodes record the completed knowledge.
    #[arg(long)]
    pub complete: bool,
    /// Side of the square RGB images rendered from the task's fixed camera (pixels).
    #[arg(long, default_value_t = 224)]
    pub image_size: u32,
    /// Record without images.
    #[arg(long)]
    pub no_images: bool,
    /// Composite the renders over this photo (8-bit RGB PNG or JPEG of the scene camera's size) instead
    /// of the scene camera's `background`.
    #[arg(long, value_name = "IMAGE")]
    pub background: Option<PathBuf>,
    /// The cameras recorded, comma-separated: `front` (the task's fixed external camera) and `wrist`
    /// (on the Panda's hand, moving with it; same image size); `front` is always among them.
    #[arg(long, default_value = "front", value_parser = crate::dataset::parse_cameras)]
    pub cameras: crate::dataset::CameraSet,
    /// How images are stored in the MCAP (Foxglove `CompressedImage`): jpeg (quality 90, 4:4:4) or png
    /// (lossless, several times larger).
    #[arg(long, value_enum, default_value = "jpeg")]
    pub image_format: crate::dataset::ImageFormat,
    /// The dataset rate (frames per second).
    #[arg(long, default_value_t = 10.0)]
    pub rate: f64,
    /// Also record the rollout of every simulated attempt that fails verification, as
    /// `DIR/failed/attempt_<attempt>.mcap`, up to 1 s past the moment its failure was observed (not part
    /// of the dataset; `knowdemo report` replays them).
    #[arg(long)]
    pub record_failed: bool,
    #[command(flatten)]
    pub speed: crate::cli::SpeedArgs,
    /// Drake's contact model in simulation (point: about twice as fast as hydroelastic).
    #[arg(long, value_enum, default_value_t = ContactModel::Point)]
    pub contact_model: ContactModel,
    /// Simulations run at once, each in its own worker process (1: in this process). Default: the
    /// number of cores.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Write the HTML report of the dataset at the end (DIR/report, as `knowdemo report DIR`).
    #[arg(long)]
    pub report: bool,
    /// The discrete plant's step (SAP), seconds; the controller updates at the same period or 4 ms,
    /// whichever is longer.
    #[arg(long, default_value_t = 2e-3)]
    pub time_step: f64,
}

fn input(msg: String) -> anyhow::Error {
    anyhow::Error::new(InputError(msg))
}

fn parse_attempts(text: &str) -> Result<(u64, u64), String> {
    crate::dataset::journal::parse_range(text)
}

/// The attempt range of the invocation: `--attempts`, or `0..--budget`.
fn attempt_range(args: &Args) -> (u64, u64) {
    args.attempts
        .unwrap_or((0, args.budget.unwrap_or(10) as u64))
}

/// Every setting that decides the episodes' bytes, by its flag (the run's identity besides task and seed).
fn identity_settings(args: &Args) -> std::collections::BTreeMap<String, String> {
    let mut s = std::collections::BTreeMap::new();
    let mut put = |k: &str, v: String| {
        s.insert(k.to_string(), v);
    };
    put("--no-guidance", args.no_guidance.to_string());
    put("--reference-only", args.reference_only.to_string());
    // Only a completed run enters the identity: runs on the knowledge as written keep theirs.
    if args.complete {
        put("--complete", "true".into());
    }
    put(
        "--image-size",
        if args.no_images {
            "none".into()
        } else {
            args.image_size.to_string()
        },
    );
    // Only a run with the wrist camera enters the identity: runs of the fixed camera keep theirs.
    if args.cameras.wrist {
        put("--cameras", args.cameras.as_flag().into());
    }
    put("--rate", args.rate.to_string());
    put("--speed", args.speed.speed.to_string());
    put("--transit-speed", args.speed.transit_speed.to_string());
    // Only another planner than the default enters the identity: runs of the default keep theirs.
    if args.speed.planner != crate::plan::task::PlannerChoice::default() {
        put("--planner", args.speed.planner.as_str().into());
    }
    // Likewise only another image format than the default (JPEG).
    if args.image_format != crate::dataset::ImageFormat::default() {
        put("--image-format", args.image_format.as_str().into());
    }
    put("--contact-model", format!("{:?}", args.contact_model));
    put("--time-step", args.time_step.to_string());
    put("version", env!("CARGO_PKG_VERSION").to_string());
    s
}

fn check_args(args: &Args) -> anyhow::Result<()> {
    if args.budget == Some(0) {
        return Err(input("--budget must be at least 1".into()));
    }
    args.speed.options().map_err(anyhow::Error::new)?;
    if !(args.rate.is_finite() && args.rate > 0.0 && args.rate <= 100.0) {
        return Err(input(format!(
            "--rate must be in (0, 100] Hz, got {}",
            args.rate
        )));
    }
    if args.jobs == Some(0) {
        return Err(input("--jobs must be at least 1".into()));
    }
    check_cameras(args.cameras, args.no_images)?;
    check_step_and_image(args.time_step, args.image_size)
}

/// Puts `--background IMAGE` on the scene camera in place of its own background (an [`InputError`] naming
/// the flag and the file when the image is unreadable or of another size than the camera's image).
pub(super) fn apply_background(
    index: &mut crate::scene::SceneIndex,
    flag: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    match flag {
        Some(path) => index
            .set_background(path)
            .map_err(|e| input(format!("--background: {e}"))),
        None => Ok(()),
    }
}

/// `--cameras` with the wrist camera needs images: refused with `--no-images` (generate's and evaluate's).
pub(super) fn check_cameras(
    cameras: crate::dataset::CameraSet,
    no_images: bool,
) -> anyhow::Result<()> {
    if cameras.wrist && no_images {
        return Err(input(format!(
            "--cameras {} records images: it cannot go with --no-images",
            cameras.as_flag()
        )));
    }
    Ok(())
}

/// `--time-step` in [0.0001, 0.01] s and `--image-size` in [16, 1024] pixels (generate's and evaluate's).
pub(super) fn check_step_and_image(time_step: f64, image_size: u32) -> anyhow::Result<()> {
    if !(time_step.is_finite() && (1e-4..=1e-2).contains(&time_step)) {
        return Err(input(format!(
            "--time-step must be between 0.0001 and 0.01 s, got {time_step}"
        )));
    }
    if !(16..=1024).contains(&image_size) {
        return Err(input(format!(
            "--image-size must be between 16 and 1024 pixels, got {image_size}"
        )));
    }
    Ok(())
}

/// The progress display: a bar on a terminal, a line per finished attempt otherwise (logs).
struct AttemptProgress {
    display: ProgressDisplay,
    start: Instant,
    last_done: usize,
}

impl AttemptProgress {
    fn show(&mut self, p: &Progress) {
        let stage = if p.stage == Stage::Done {
            ""
        } else {
            p.stage.name()
        };
        self.display.set(
            p.done,
            format!("{} planned, {} verified {stage}", p.planned, p.verified),
        );
        if p.done > self.last_done {
            let elapsed = self.start.elapsed().as_secs_f64();
            let eta = if p.done > 0 && p.done < p.total {
                let left = elapsed / p.done as f64 * (p.total - p.done) as f64;
                format!(", about {} left", minutes(left))
            } else {
                String::new()
            };
            self.display.line(&format!(
                "{}/{} attempts, {} planned, {} verified, {}{}",
                p.done,
                p.total,
                p.planned,
                p.verified,
                minutes(elapsed),
                eta
            ));
        }
        self.last_done = p.done;
    }
}

fn minutes(s: f64) -> String {
    if s < 60.0 {
        format!("{s:.0} s")
    } else {
        format!("{:.1} min", s / 60.0)
    }
}

/// Prints the final table of a generation run.
pub(crate) fn print_summary(s: &GenerateSummary) {
    let pct = |a: usize, b: usize| {
        if b == 0 {
            "-".to_string()
        } else {
            format!("{:.0}%", 100.0 * a as f64 / b as f64)
        }
    };
    println!(
        "\n{}{}",
        s.task,
        if s.interrupted { " (interrupted)" } else { "" }
    );
    println!("  {:<28} {:>6}", "attempts", s.attempts);
    println!(
        "  {:<28} {:>6}",
        "candidates (reached planning)", s.candidates
    );
    println!("  {:<28} {:>6}", "planned (complete task plans)", s.planned);
    println!("  {:<28} {:>6}", "simulated", s.simulated);
    println!(
        "  {:<28} {:>6}  ({} of plans)",
        "verified",
        s.verified,
        pct(s.verified, s.planned)
    );
    super::plan::print_trajopt(&s.trajopt);
    if !s.modes.is_empty() {
        println!("execution modes (verified demonstrations):");
        for (mode, n) in &s.modes {
            println!("  {n:>4}  {mode}");
        }
    }
    if !s.failures.is_empty() {
        println!("failures (stage:subtask/predicate, first failure per attempt):");
        for (k, v) in &s.failures {
            println!("  {v:>4}  {k}");
        }
    }
    if !s.predicate_failures.is_empty() {
        println!("failed monitors (every failed predicate of simulated attempts):");
        for (k, v) in &s.predicate_failures {
            println!("  {v:>4}  {k}");
        }
    }
    println!("time per stage (s):");
    for (k, v) in &s.time_s {
        println!("  {k:<28} {v:>9.2}");
    }
    if let Some(r) = s.verified_per_minute {
        println!("verified demonstrations per minute: {r:.2}");
    }
    if let Some(r) = s.real_time_factor {
        println!("simulation real-time factor: {r:.2}");
    }
    println!("dataset: {}", s.dataset.display());
}

/// Generates, records and summarises.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    check_args(&args)?;
    super::check_out_dir("--out", &args.out).map_err(anyhow::Error::new)?;
    let t = Instant::now();
    let range = attempt_range(&args);
    let mut task = super::candidates::load_task_as(
        &args.task,
        super::candidates::KnowledgeSource::completed(args.complete),
    )?;
    apply_background(&mut task.index, args.background.as_deref())?;
    let mut settings = identity_settings(&args);
    // Only a run whose camera has a background enters it (its pixels decide the episodes' images): runs
    // without one keep their identity.
    if let (false, Some(b)) = (args.no_images, &task.index.camera.background) {
        settings.insert("background".into(), b.sha256.clone());
    }
    let identity = RunIdentity {
        task: task.knowledge.task.clone(),
        inputs: super::run_state::task_inputs(&args.task)?,
        seed: args.seed,
        settings,
    };
    let config = CandidateConfig {
        first: range.0 as usize,
        budget: range.1 as usize,
        seed: args.seed,
        guidance: !args.no_guidance,
        reference_only: args.reference_only,
    };
    // Resolve and sample before the run folder is touched: a task that does not resolve writes nothing.
    let run = super::candidates::task_run(&task, &config)?;
    let state = super::run_state::prepare(&args.out, &identity, range, args.resume, args.append)?;
    let finished = state.finished();
    let super::candidates::CheckedTask {
        knowledge, index, ..
    } = task;
    let sampling_s = t.elapsed().as_secs_f64();
    let items: Vec<_> = crate::attempt::run_items(&run)
        .into_iter()
        .filter(|item| !finished.contains(&(item.candidate() as u64)))
        .collect();
    let mut backend = DrakeTaskBackend::start().context("starting the Python bridge")?;
    let mut dataset = DatasetWriter::open(&args.out)
        .with_context(|| format!("opening the dataset {}", args.out.display()))?
        .with_image_format(args.image_format);
    let settings = GenerateSettings {
        plan: args.speed.options().map_err(anyhow::Error::new)?,
        sim: SimulationOptions {
            contact_model: args.contact_model,
            time_step_s: args.time_step,
            control_dt_s: args.time_step.max(4e-3),
            ..SimulationOptions::default()
        },
        rate_hz: args.rate,
        image_size: (!args.no_images).then_some(args.image_size),
        cameras: args.cameras,
        seed: args.seed,
        record_failed: args.record_failed,
        ..GenerateSettings::default()
    };
    let mut simulator = super::start_simulator(args.jobs)?;
    let mut bar = AttemptProgress {
        display: ProgressDisplay::new(
            items.len(),
            "",
            "[{bar:24}] {pos}/{len} attempts, {msg} ({elapsed}, about {eta} left)",
        ),
        start: t,
        last_done: 0,
    };
    let mut earlier = GenerateSummary::default();
    for line in &state.previous {
        let record: AttemptRecord =
            serde_json::from_value(line.record.clone()).with_context(|| {
                format!(
                    "{}: attempt {}: not a record of this version of knowdemo",
                    args.out.join(JOURNAL_FILE).display(),
                    line.attempt
                )
            })?;
        earlier.add(&record);
    }
    if state.previous.is_empty() {
        eprintln!(
            "generating attempts {}..{} of {} (seed {}) into {}, {} simulation(s) at once",
            range.0,
            range.1,
            run.task,
            args.seed,
            args.out.display(),
            simulator.capacity()
        );
    } else {
        eprintln!(
            "resuming {}: {} attempt(s) finished earlier, {} to run, {} simulation(s) at once",
            args.out.display(),
            state.previous.len(),
            items.len(),
            simulator.capacity()
        );
    }
    let mut journal = Journal::open(&args.out, state.journal_len)
        .with_context(|| format!("opening the journal in {}", args.out.display()))?;
    let session = state.session;
    let mut on_attempt = |record: &AttemptRecord, entry: Option<&crate::dataset::EpisodeEntry>| {
        let value =
            serde_json::to_value(record).map_err(|e| crate::dataset::DatasetError::Malformed {
                path: args.out.join(JOURNAL_FILE),
                reason: format!("cannot serialise attempt {}: {e}", record.outcome.attempt),
            })?;
        journal.append(&JournalLine {
            attempt: record.outcome.attempt as u64,
            session,
            elapsed_s: t.elapsed().as_secs_f64(),
            episode: entry.cloned(),
            record: value,
        })
    };
    let mut summary = generate(
        &mut backend,
        TaskContext {
            knowledge: &knowledge,
            grounding: &run.grounding,
            index: &index,
        },
        &items,
        &mut dataset,
        &mut simulator,
        &settings,
        earlier,
        &mut on_attempt,
        |p| bar.show(p),
    )
    .context("generating demonstrations")?;
    bar.display.finish();
    *summary.time_s.entry("sampling".into()).or_default() += sampling_s;
    let total = state.earlier_wall_s + t.elapsed().as_secs_f64();
    summary.time_s.insert("total".into(), total);
    summary.finish(total);
    let path = args.out.join("summary.json");
    let text = serde_json::to_string_pretty(&summary).context("serialising the summary")?;
    crate::fsutil::write_atomic(&path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    print_summary(&summary);
    super::plan::print_bridge_stats(backend.backend());
    if args.report {
        let options = crate::report::ReportOptions::for_dir(&args.out);
        let report = super::report::write(&args.out, Some(&args.task), options)?;
        println!("report: {}", report.index.display());
    }
    Ok(if summary.interrupted {
        ExitCode::from(130)
    } else {
        ExitCode::SUCCESS
    })
}
