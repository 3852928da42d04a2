//! `knowdemo generate TASK_DIR --budget B --seed S --out DIR`: the main job. Samples B candidate attempts,
//! plans each completely, simulates the plan in Drake, accepts it by the subtask monitors, the knowledge's
//! goals and the execution-label check, and records each verified demonstration as an MCAP episode in
//! `DIR/episodes/` (listed by `DIR/index.jsonl`). Prints a progress bar while it runs and a final table;
//! writes `DIR/summary.json`. Ctrl-C stops after the current step: finished episodes stay, the summary
//! says `"interrupted": true`.

use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;

use crate::attempt::CandidateConfig;
use crate::backend::planning::DrakeTaskBackend;
use crate::backend::workers::Simulator;
use crate::dataset::DatasetWriter;
use crate::generate::{generate, GenerateSettings, GenerateSummary, Progress, TaskContext};
use crate::validate::{ContactModel, SimulationOptions};

use super::InputError;

/// Arguments of `knowdemo generate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A task folder holding knowledge.json and scene.json.
    pub task: PathBuf,
    /// The attempt budget B: candidates sampled (each planned, simulated and checked).
    #[arg(long, default_value_t = 10)]
    pub budget: usize,
    /// The run seed (layouts, grasps, placements, planner).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The dataset directory (episodes, index.jsonl, summary.json).
    #[arg(long)]
    pub out: PathBuf,
    /// Add to the episodes already in DIR instead of refusing a non-empty dataset.
    #[arg(long)]
    pub append: bool,
    /// Turn task guidance off (strategy and approach rule drawn uniformly).
    #[arg(long)]
    pub no_guidance: bool,
    /// Keep only the demonstrated contacts and the observed order.
    #[arg(long)]
    pub reference_only: bool,
    /// Side of the square RGB images rendered from the task's fixed camera (pixels).
    #[arg(long, default_value_t = 224)]
    pub image_size: u32,
    /// Record without images.
    #[arg(long)]
    pub no_images: bool,
    /// The dataset rate (frames per second).
    #[arg(long, default_value_t = 10.0)]
    pub rate: f64,
    #[command(flatten)]
    pub speed: crate::cli::SpeedArgs,
    /// Drake's contact model in simulation (point: about twice as fast as hydroelastic).
    #[arg(long, value_enum, default_value_t = ContactModel::Point)]
    pub contact_model: ContactModel,
    /// Simulations run at once, each in its own worker process (1: in this process). Default: the
    /// number of cores.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// The discrete plant's step (SAP), seconds; the controller updates at the same period or 4 ms,
    /// whichever is longer.
    #[arg(long, default_value_t = 2e-3)]
    pub time_step: f64,
}

fn input(msg: String) -> anyhow::Error {
    anyhow::Error::new(InputError(msg))
}

fn check_args(args: &Args) -> anyhow::Result<()> {
    if args.budget == 0 {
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
    if !(args.time_step.is_finite() && (1e-4..=1e-2).contains(&args.time_step)) {
        return Err(input(format!(
            "--time-step must be between 0.0001 and 0.01 s, got {}",
            args.time_step
        )));
    }
    if !(16..=1024).contains(&args.image_size) {
        return Err(input(format!(
            "--image-size must be between 16 and 1024 pixels, got {}",
            args.image_size
        )));
    }
    Ok(())
}

/// The progress display: a bar on a terminal, a line per finished attempt otherwise (logs).
struct ProgressBar {
    tty: bool,
    start: Instant,
    last_done: usize,
}

impl ProgressBar {
    fn show(&mut self, p: &Progress) {
        let elapsed = self.start.elapsed().as_secs_f64();
        let eta = if p.done > 0 && p.done < p.total {
            let left = elapsed / p.done as f64 * (p.total - p.done) as f64;
            format!(", about {} left", minutes(left))
        } else {
            String::new()
        };
        let line = format!(
            "{}/{} attempts, {} planned, {} verified, {}{}",
            p.done,
            p.total,
            p.planned,
            p.verified,
            minutes(elapsed),
            eta
        );
        let mut err = std::io::stderr();
        if self.tty {
            const WIDTH: usize = 24;
            let filled = (p.done * WIDTH).checked_div(p.total).unwrap_or(0);
            let bar: String = "#".repeat(filled) + &".".repeat(WIDTH - filled);
            let stage = if p.stage == "done" { "" } else { p.stage };
            let _ = write!(err, "\r\x1b[2K[{bar}] {line} {stage}");
        } else if p.done > self.last_done {
            let _ = writeln!(err, "{line}");
        }
        self.last_done = p.done;
        let _ = err.flush();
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
    let t = Instant::now();
    if !args.append {
        if let Ok(existing) = crate::dataset::list_episodes(&args.out) {
            if !existing.is_empty() {
                return Err(input(format!(
                    "{}: already holds {} episode(s); pass --append to add to them, or choose another --out",
                    args.out.display(),
                    existing.len()
                )));
            }
        }
    }
    let config = CandidateConfig {
        budget: args.budget,
        seed: args.seed,
        guidance: !args.no_guidance,
        reference_only: args.reference_only,
    };
    let (knowledge, index, run) = super::candidates::load_task_run(&args.task, &config)?;
    let sampling_s = t.elapsed().as_secs_f64();
    let items = crate::attempt::run_items(&run);
    let mut backend = DrakeTaskBackend::start().context("starting the Python bridge")?;
    let mut dataset = DatasetWriter::open(&args.out)
        .with_context(|| format!("opening the dataset {}", args.out.display()))?;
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
        seed: args.seed,
        ..GenerateSettings::default()
    };
    let jobs = args
        .jobs
        .unwrap_or_else(crate::backend::workers::default_jobs);
    let exe = std::env::current_exe().context("locating the knowdemo binary for the workers")?;
    let mut simulator = Simulator::new(jobs, exe).context("starting the simulation workers")?;
    let mut bar = ProgressBar {
        tty: std::io::stderr().is_terminal(),
        start: t,
        last_done: 0,
    };
    eprintln!(
        "generating {} attempts of {} (seed {}) into {}, {} simulation(s) at once",
        items.len(),
        run.task,
        args.seed,
        args.out.display(),
        simulator.capacity()
    );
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
        |p| bar.show(p),
    )
    .context("generating demonstrations")?;
    if bar.tty {
        eprintln!();
    }
    summary.time_s.insert("sampling".into(), sampling_s);
    let total = t.elapsed().as_secs_f64();
    summary.time_s.insert("total".into(), total);
    summary.verified_per_minute = (total > 0.0).then(|| summary.verified as f64 * 60.0 / total);
    let path = args.out.join("summary.json");
    let text = serde_json::to_string_pretty(&summary).context("serialising the summary")?;
    crate::fsutil::write_atomic(&path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    print_summary(&summary);
    super::plan::print_bridge_stats(backend.backend().bridge());
    Ok(if summary.interrupted {
        ExitCode::from(130)
    } else {
        ExitCode::SUCCESS
    })
}
