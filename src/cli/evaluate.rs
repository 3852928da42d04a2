//! `knowdemo evaluate TASK_DIR --policy URI --episodes N --seed S --out DIR`: closed-loop evaluation of a
//! policy in the digital twin. Episode i starts from the initial state of the i-th attempt of the run
//! seeded S that reaches planning (the attempts `generate --seed S` makes, so policies are compared on the
//! same states), runs the policy until the knowledge's goals hold, the policy or the simulation fails, or
//! `--max-steps`, and is judged by `generate`'s monitors. Writes the episodes as MCAP (`dataset ls`
//! reads `DIR`) and `DIR/summary.json`; prints a table.
//!
//! Policies: `replay:DATASET_DIR` (a generated dataset's recorded actions, open loop, each from its own
//! attempt's initial state; the dataset's seed, rate, step and contact model are the run's),
//! `ws://HOST:PORT` (openpi's websocket protocol), `lerobot:PATH` (a LeRobot checkpoint folder, served by
//! the train venv's `knowdemo_bridge.lerobot_server` on 127.0.0.1 for the run: [`LeRobotServer`]).
//!
//! Exit status: 0 when the run finished (whatever the success rate), 2 for bad input (task folder,
//! policy URI, a replay dataset of another run, a LeRobot checkpoint that is missing or does not load, a
//! non-empty `--out`, a flag out of range), 1 when the bridge or the LeRobot policy server (no train venv)
//! cannot start or the output cannot be written, 130 after Ctrl-C (the finished episodes and the
//! summary are kept).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;

use crate::attempt::CandidateConfig;
use crate::dataset::journal::RunIdentity;
use crate::dataset::DatasetWriter;
use crate::evaluate::{
    evaluate, EpisodeResult, EvaluateSettings, EvaluateSummary, LeRobotError, LeRobotServer,
    PolicySource, ReplayDataset,
};
use crate::generate::TaskContext;
use crate::plan::run::RunItem;
use crate::validate::closed_loop::ActionSpace;
use crate::validate::{ContactModel, SimulationOptions};

use super::InputError;

/// Arguments of `knowdemo evaluate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A task folder holding knowledge.json and scene.json.
    pub task: PathBuf,
    /// The policy: `replay:DATASET_DIR`, `ws://HOST:PORT` (openpi's websocket protocol) or
    /// `lerobot:PATH` (a LeRobot checkpoint folder, run on CPU in the train venv).
    #[arg(long)]
    pub policy: String,
    /// Episodes to evaluate, each from the initial state of the next attempt that reaches planning.
    #[arg(long, default_value_t = 10)]
    pub episodes: usize,
    /// The run seed the initial states are sampled with (as `generate --seed`).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The output directory (episodes, index.jsonl, summary.json); must be empty or absent.
    #[arg(long)]
    pub out: PathBuf,
    /// Policy steps after which an episode ends.
    #[arg(long, default_value_t = 600)]
    pub max_steps: usize,
    /// Policy steps per second (default: --rate).
    #[arg(long)]
    pub control_hz: Option<f64>,
    /// The recording rate (frames per second), the dataset rate the policy was trained at.
    #[arg(long, default_value_t = 10.0)]
    pub rate: f64,
    /// What the policy's actions hold (the export's --action).
    #[arg(long, value_enum, default_value = "joint-position")]
    pub action: ActionSpace,
    /// Side of the square camera image in the observation (pixels).
    #[arg(long, default_value_t = 224)]
    pub image_size: u32,
    /// No image in the observation or the recording (a state-based policy).
    #[arg(long)]
    pub no_images: bool,
    /// Composite the observation's renders over this photo (8-bit RGB PNG or JPEG of the scene camera's
    /// size) instead of the scene camera's `background`.
    #[arg(long, value_name = "IMAGE")]
    pub background: Option<PathBuf>,
    /// The cameras of the observation and the recording, as the policy's dataset recorded them
    /// (`generate --cameras`): `front`, or `front,wrist` for `observation/wrist_image` too.
    #[arg(long, default_value = "front", value_parser = crate::dataset::parse_cameras)]
    pub cameras: crate::dataset::CameraSet,
    /// Drake's contact model in simulation.
    #[arg(long, value_enum, default_value_t = ContactModel::Point)]
    pub contact_model: ContactModel,
    /// The discrete plant's step (SAP), seconds.
    #[arg(long, default_value_t = 2e-3)]
    pub time_step: f64,
    /// Seconds to wait for a policy server to accept the connection.
    #[arg(long, default_value_t = 10.0)]
    pub open_timeout: f64,
    /// Seconds to wait for each of the policy server's replies.
    #[arg(long, default_value_t = 60.0)]
    pub reply_timeout: f64,
}

fn input(msg: String) -> anyhow::Error {
    anyhow::Error::new(InputError(msg))
}

fn check_args(args: &Args) -> anyhow::Result<()> {
    if args.episodes == 0 || args.max_steps == 0 {
        return Err(input(
            "--episodes and --max-steps must be at least 1".into(),
        ));
    }
    for (flag, v, max) in [
        ("--rate", args.rate, 100.0),
        ("--control-hz", args.control_hz.unwrap_or(args.rate), 500.0),
        ("--open-timeout", args.open_timeout, 3600.0),
        ("--reply-timeout", args.reply_timeout, 3600.0),
    ] {
        if !(v.is_finite() && v > 0.0 && v <= max) {
            return Err(input(format!("{flag} must be in (0, {max}], got {v}")));
        }
    }
    super::generate::check_cameras(args.cameras, args.no_images)?;
    super::generate::check_step_and_image(args.time_step, args.image_size)?;
    super::check_out_dir("--out", &args.out)?;
    let nonempty = std::fs::read_dir(&args.out).is_ok_and(|mut d| d.next().is_some());
    if nonempty {
        return Err(input(format!(
            "--out {} is not empty: evaluate writes a new directory",
            args.out.display()
        )));
    }
    Ok(())
}

/// The policy of `--policy`.
fn policy_source(uri: &str) -> anyhow::Result<PolicySource> {
    if let Some(dir) = uri.strip_prefix("replay:") {
        let dir = PathBuf::from(dir);
        let data = ReplayDataset::open(&dir).map_err(|e| input(format!("--policy {uri}: {e}")))?;
        return Ok(PolicySource::Replay(data));
    }
    if uri.starts_with("ws://") || uri.starts_with("wss://") {
        return Ok(PolicySource::Websocket {
            uri: uri.to_string(),
        });
    }
    Err(input(format!(
        "--policy {uri}: expected replay:DATASET_DIR, ws://HOST:PORT or lerobot:PATH"
    )))
}

/// A LeRobot error as the CLI reports it: bad input (exit 2) for the checkpoint's faults.
fn lerobot_error(uri: &str, e: LeRobotError) -> anyhow::Error {
    if e.is_input() {
        input(format!("--policy {uri}: {e}"))
    } else {
        anyhow::Error::new(e).context(format!("--policy {uri}"))
    }
}

/// A replayed dataset must come from the same run as the evaluated states: the same task and seed, and
/// the settings that decide its actions' meaning (rate, step, contact model).
fn check_replay(
    identity: &RunIdentity,
    task: &str,
    args: &Args,
    dir: &std::path::Path,
) -> anyhow::Result<()> {
    let ours = [
        ("--rate", args.rate.to_string()),
        ("--time-step", args.time_step.to_string()),
        ("--contact-model", format!("{:?}", args.contact_model)),
    ];
    let differs = |what: &str, theirs: &str| {
        input(format!(
            "--policy replay:{}: the dataset was generated with {what} {theirs}; evaluate with the same",
            dir.display()
        ))
    };
    if identity.task != task {
        return Err(differs("the task", &identity.task));
    }
    if identity.seed != args.seed {
        return Err(differs("--seed", &identity.seed.to_string()));
    }
    for (flag, value) in ours {
        if let Some(theirs) = identity.settings.get(flag) {
            if *theirs != value {
                return Err(differs(flag, theirs));
            }
        }
    }
    Ok(())
}

/// The plan requests of the first `episodes` attempts of the run that reach planning (at most 20 attempts
/// per episode are sampled).
fn requests(
    task: &std::path::Path,
    seed: u64,
    guidance: bool,
    reference_only: bool,
    episodes: usize,
) -> anyhow::Result<(
    crate::knowledge::Knowledge,
    crate::scene::SceneIndex,
    crate::attempt::CandidateRun,
    Vec<crate::plan::request::PlanRequest>,
)> {
    let mut out = Vec::new();
    let mut first = 0;
    let limit = episodes.saturating_mul(20);
    loop {
        let end = first + (episodes - out.len()).max(1);
        let config = CandidateConfig {
            first,
            budget: end,
            seed,
            guidance,
            reference_only,
        };
        let (knowledge, index, run) = super::candidates::load_task_run(task, &config)?;
        for item in crate::attempt::run_items(&run) {
            if let RunItem::Plan(request) = item {
                out.push(*request);
            }
        }
        if out.len() >= episodes || end >= limit {
            out.truncate(episodes);
            return Ok((knowledge, index, run, out));
        }
        first = end;
    }
}

fn print_summary(s: &EvaluateSummary) {
    let pct = |r: Option<f64>| r.map_or("-".to_string(), |r| format!("{:.0}%", 100.0 * r));
    println!(
        "\n{} with {}{}",
        s.task,
        s.policy,
        if s.interrupted { " (interrupted)" } else { "" }
    );
    println!(
        "  success: {}/{} episodes ({})",
        s.succeeded,
        s.episodes,
        pct(s.success_rate)
    );
    if let Some(t) = s.time_to_success_median_s {
        println!("  time to success: median {t:.1} s");
    }
    println!("per subtask (every condition held):");
    for (k, r) in &s.subtasks {
        println!("  {:>4}/{:<4} {:>5}  {k}", r.held, r.evaluated, pct(r.rate));
    }
    println!("per predicate:");
    for (k, r) in &s.predicates {
        println!("  {:>4}/{:<4} {:>5}  {k}", r.held, r.evaluated, pct(r.rate));
    }
    if !s.failures.is_empty() {
        println!("failures (first failure per episode):");
        for (k, n) in &s.failures {
            println!("  {n:>4}  {k}");
        }
    }
    if let Some(r) = s.real_time_factor {
        println!(
            "real-time factor: {r:.2} (without the policy's time: {:.2})",
            s.sim_real_time_factor.unwrap_or(r)
        );
    }
    println!("episodes: {}", s.out.display());
}

fn show(r: &EpisodeResult) {
    eprintln!(
        "episode {} (attempt {}): {} after {} steps, {:.1} s simulated{}",
        r.episode,
        r.attempt,
        if r.success { "success" } else { "failed" },
        r.steps,
        r.sim_time_s,
        r.failure
            .as_ref()
            .map(|f| format!(", {f}"))
            .unwrap_or_default()
    );
}

/// Evaluates, records and summarises.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    check_args(&args)?;
    let t = Instant::now();
    // a LeRobot checkpoint's server loads while the initial states are sampled
    let mut server = match args.policy.strip_prefix("lerobot:") {
        Some(path) => Some(
            LeRobotServer::spawn(std::path::Path::new(path))
                .map_err(|e| lerobot_error(&args.policy, e))?,
        ),
        None => None,
    };
    let policy = match &server {
        Some(_) => None,
        None => Some(policy_source(&args.policy)?),
    };
    let (mut guidance, mut reference_only) = (true, false);
    let knowledge_file = args.task.join(crate::knowledge::KNOWLEDGE_FILE);
    let task_name = crate::knowledge::Knowledge::load(&knowledge_file)
        .map_err(|e| input(e.to_string()))?
        .task;
    if let Some(PolicySource::Replay(data)) = &policy {
        if let Some(identity) = &data.identity {
            check_replay(identity, &task_name, &args, &data.dir)?;
            let flag = |k: &str| identity.settings.get(k).is_some_and(|v| v == "true");
            guidance = !flag("--no-guidance");
            reference_only = flag("--reference-only");
        }
    }
    let (knowledge, mut index, run, requests) = requests(
        &args.task,
        args.seed,
        guidance,
        reference_only,
        args.episodes,
    )?;
    super::generate::apply_background(&mut index, args.background.as_deref())?;
    if requests.len() < args.episodes {
        eprintln!(
            "only {} of {} attempts reached planning: evaluating {} episode(s)",
            requests.len(),
            args.episodes.saturating_mul(20),
            requests.len()
        );
    }
    let _backend = crate::backend::Backend::start().context("starting the Python bridge")?;
    let policy = match (policy, server.as_mut()) {
        (Some(policy), _) => policy,
        (None, Some(server)) => PolicySource::Websocket {
            uri: server
                .wait_ready(std::time::Duration::from_secs_f64(
                    crate::evaluate::lerobot::START_TIMEOUT_S,
                ))
                .map_err(|e| lerobot_error(&args.policy, e))?,
        },
        (None, None) => policy_source(&args.policy)?,
    };
    let mut dataset = DatasetWriter::open(&args.out)
        .with_context(|| format!("opening the output {}", args.out.display()))?;
    let settings = EvaluateSettings {
        action: args.action,
        control_hz: args.control_hz.unwrap_or(args.rate),
        rate_hz: args.rate,
        max_steps: args.max_steps,
        image_size: (!args.no_images).then_some(args.image_size),
        cameras: args.cameras,
        open_timeout_s: args.open_timeout,
        reply_timeout_s: args.reply_timeout,
        sim: SimulationOptions {
            contact_model: args.contact_model,
            time_step_s: args.time_step,
            control_dt_s: args.time_step.max(4e-3),
            ..SimulationOptions::default()
        },
        ..EvaluateSettings::default()
    };
    eprintln!(
        "evaluating {} on {} episode(s) of {} (seed {}) into {}",
        args.policy,
        requests.len(),
        run.task,
        args.seed,
        args.out.display()
    );
    let refs: Vec<_> = requests.iter().collect();
    let mut summary = evaluate(
        TaskContext {
            knowledge: &knowledge,
            grounding: &run.grounding,
            index: &index,
        },
        &refs,
        &policy,
        &settings,
        &mut dataset,
        EvaluateSummary::new(run.task.clone(), args.policy.clone(), args.out.clone()),
        show,
    )
    .context("evaluating the policy")?;
    summary.seed = args.seed;
    summary.wall_s = t.elapsed().as_secs_f64();
    let path = args.out.join("summary.json");
    let text = serde_json::to_string_pretty(&summary).context("serialising the summary")?;
    crate::fsutil::write_atomic(&path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    print_summary(&summary);
    Ok(if summary.interrupted {
        ExitCode::from(130)
    } else {
        ExitCode::SUCCESS
    })
}
