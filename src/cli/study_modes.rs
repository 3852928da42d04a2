//! `knowdemo study modes --out DIR [--budget B] [--seed S] [--jobs N] [--images] [--complete]
//! [--from references]`: the paper's Table 1.
//! For Drawer Storage, Two-Fruit Placement and Close Microwave, reference-only against knowdemo: one
//! `generate` run each into `DIR/<task>/<config>/`, the execution modes its verified demonstrations show,
//! and the spread of Close Microwave's door contact positions. Writes `DIR/modes.csv`
//! (`task,config,verified_modes,verified_demos,attempts`), `DIR/modes.md`, `DIR/modes_contacts.csv` and
//! `DIR/modes_metrics.csv` (planning-quality metrics of the verified demonstrations' plans). `--complete`
//! runs knowdemo on the completed knowledge; `--from references` adds the rows `from_references`: knowdemo
//! on the knowledge with its variations removed and then completed.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;

use crate::attempt::CandidateConfig;
use crate::backend::planning::DrakeTaskBackend;
use crate::backend::workers::Simulator;
use crate::cli::progress::ProgressDisplay;
use crate::dataset::DatasetWriter;
use crate::generate::{generate, GenerateSettings, GenerateSummary, Stage, TaskContext};
use crate::study::modes::{
    configs, contact_spread, modes_csv, modes_markdown, run_dir, ContactSpread, ModesConfig,
    ModesRow, MODE_TASKS, SPREAD_TASK,
};

use super::candidates::KnowledgeSource;
use super::InputError;

/// Arguments of `knowdemo study modes`.
#[derive(Debug, clap::Args)]
pub struct ModesArgs {
    /// The study folder (replaced: its runs, CSVs and markdown are written anew).
    #[arg(long)]
    pub out: PathBuf,
    /// Attempts per task and configuration.
    #[arg(long, default_value_t = 10)]
    pub budget: usize,
    /// The run seed (the same for both configurations of a task).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Simulations at once (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Record 224x224 RGB images in the episodes (off: the study only needs the labels).
    #[arg(long)]
    pub images: bool,
    /// The task folders' parent.
    #[arg(long, default_value = "models/tasks")]
    pub tasks: PathBuf,
    /// Run the knowdemo configuration on the knowledge completed by `knowdemo complete`'s rules
    /// (variations derived and added to those written).
    #[arg(long)]
    pub complete: bool,
    /// `references`: add the configuration `from_references`, knowdemo on the knowledge with its
    /// variations removed and then completed, next to the hand-written one.
    #[arg(long, value_enum)]
    pub from: Option<FromKnowledge>,
}

/// What `--from` derives the extra configuration from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FromKnowledge {
    /// The references and goals only (the variations removed, then completed).
    References,
}

/// The knowledge a configuration runs on.
fn source(config: ModesConfig, complete: bool) -> KnowledgeSource {
    match config {
        ModesConfig::ReferenceOnly => KnowledgeSource::AsWritten,
        ModesConfig::Knowdemo => KnowledgeSource::completed(complete),
        ModesConfig::FromReferences => KnowledgeSource::FromReferences,
    }
}

/// The progress callback of a study's `generate` run named `name`: the bar, and a line per finished
/// attempt.
pub(super) fn report<'a>(
    progress: &'a ProgressDisplay,
    name: &'a str,
) -> impl FnMut(&crate::generate::Progress) + 'a {
    move |p| {
        progress.set(
            p.done,
            format!("{} planned, {} verified", p.planned, p.verified),
        );
        if p.stage == Stage::Done {
            progress.line(&format!(
                "{name}: {}/{} attempts, {} planned, {} verified",
                p.done, p.total, p.planned, p.verified
            ));
        }
    }
}

/// One study run: `generate` of a sampled task (`load_task_run`'s triple) into `dir`, which is cleared
/// first, with a progress bar and per-attempt lines named `name`.
pub(super) fn study_generate(
    backend: &mut DrakeTaskBackend,
    simulator: &mut Simulator,
    (knowledge, index, run): &(
        crate::knowledge::Knowledge,
        crate::scene::SceneIndex,
        crate::attempt::CandidateRun,
    ),
    dir: &Path,
    name: &str,
    settings: &GenerateSettings,
) -> anyhow::Result<GenerateSummary> {
    if dir.exists() {
        std::fs::remove_dir_all(dir).with_context(|| format!("clearing {}", dir.display()))?;
    }
    let items = crate::attempt::run_items(run);
    let mut dataset = DatasetWriter::open(dir)
        .with_context(|| format!("opening the dataset {}", dir.display()))?;
    let progress = ProgressDisplay::new(
        items.len(),
        name,
        "{prefix}: [{bar:24}] {pos}/{len} attempts, {msg} ({elapsed})",
    );
    let summary = generate(
        backend,
        TaskContext {
            knowledge,
            grounding: &run.grounding,
            index,
        },
        &items,
        &mut dataset,
        simulator,
        settings,
        GenerateSummary::default(),
        &mut |_, _| Ok(()),
        report(&progress, name),
    )
    .with_context(|| format!("generating {name}"))?;
    progress.finish();
    Ok(summary)
}

fn write(path: &Path, text: &str) -> anyhow::Result<()> {
    crate::fsutil::write_atomic(path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

/// Runs the study.
pub fn run(args: ModesArgs) -> anyhow::Result<ExitCode> {
    if args.budget == 0 || args.jobs == Some(0) {
        return Err(anyhow::Error::new(InputError(
            "--budget and --jobs must be at least 1".into(),
        )));
    }
    super::check_out_dir("--out", &args.out).map_err(anyhow::Error::new)?;
    let t = Instant::now();
    // Sample every run first: bad task folders fail before anything starts or is written.
    let mut runs = Vec::new();
    let configs = configs(args.from == Some(FromKnowledge::References));
    for task in MODE_TASKS {
        for &config in &configs {
            let candidates = CandidateConfig {
                first: 0,
                budget: args.budget,
                seed: args.seed,
                guidance: true,
                reference_only: config.reference_only(),
            };
            runs.push((
                task,
                config,
                super::candidates::load_task_run_as(
                    &args.tasks.join(task),
                    &candidates,
                    source(config, args.complete),
                )?,
            ));
        }
    }
    let mut backend = DrakeTaskBackend::start().context("starting the Python bridge")?;
    let mut simulator = super::start_simulator(args.jobs)?;
    let mut rows: Vec<ModesRow> = Vec::new();
    let mut spreads: Vec<ContactSpread> = Vec::new();
    let mut metrics =
        String::from("task,config,attempt,mode,duration_s,path_length_rad,max_jerk_rad_s3\n");
    let mut interrupted = false;
    for (task, config, prepared) in &runs {
        let (task, config) = (*task, *config);
        let dir = run_dir(&args.out, task, config);
        let settings = GenerateSettings {
            image_size: args.images.then_some(224),
            seed: args.seed,
            ..GenerateSettings::default()
        };
        let summary = study_generate(
            &mut backend,
            &mut simulator,
            prepared,
            &dir,
            &format!("{task} / {config}"),
            &settings,
        )?;
        let text = serde_json::to_string_pretty(&summary).context("serialising")?;
        write(&dir.join("summary.json"), &text)?;
        for o in summary.outcomes.iter().filter(|o| o.episode.is_some()) {
            let _ = writeln!(
                metrics,
                "{task},{config},{},{},{:.3},{:.4},{:.2}",
                o.attempt,
                o.mode.as_deref().unwrap_or(""),
                o.duration_s.unwrap_or(f64::NAN),
                o.path_length_rad.unwrap_or(f64::NAN),
                o.max_jerk.unwrap_or(f64::NAN),
            );
        }
        if task == SPREAD_TASK {
            spreads.extend(contact_spread(config, &prepared.2, &summary));
        }
        rows.push(ModesRow::from_summary(config, &summary));
        if summary.interrupted {
            interrupted = true;
            break;
        }
    }
    let command = format!(
        "knowdemo study modes --out {} --budget {} --seed {}{}{}",
        args.out.display(),
        args.budget,
        args.seed,
        if args.complete { " --complete" } else { "" },
        if args.from.is_some() {
            " --from references"
        } else {
            ""
        }
    );
    write(&args.out.join("modes.csv"), &modes_csv(&rows))?;
    let mut md = modes_markdown(&rows, &spreads, &command);
    let _ = writeln!(
        md,
        "\nWall time: {:.1} min.",
        t.elapsed().as_secs_f64() / 60.0
    );
    write(&args.out.join("modes.md"), &md)?;
    let mut contacts = String::from("task,config,subtask,part,x_m,y_m,z_m\n");
    for s in &spreads {
        for p in &s.positions {
            let _ = writeln!(
                contacts,
                "{},{},{},{},{:.4},{:.4},{:.4}",
                s.task, s.config, s.subtask, s.part, p[0], p[1], p[2]
            );
        }
    }
    write(&args.out.join("modes_contacts.csv"), &contacts)?;
    write(&args.out.join("modes_metrics.csv"), &metrics)?;
    print!("{md}");
    println!("wrote {}", args.out.join("modes.md").display());
    Ok(if interrupted {
        ExitCode::from(130)
    } else {
        ExitCode::SUCCESS
    })
}
