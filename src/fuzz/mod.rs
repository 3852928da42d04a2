//! A fuzz harness on the stable toolchain: mutations of the bundled and test files ([`corpus`]) read by the
//! real readers, in process, as the CLI reads them ([`target`]): the knowledge (with its tracks, as `check`
//! reads it), pose tracks (and the motion clips they give), scenes (with their assets, a sampled layout and
//! the `scene` summary), parts sidecars, URDFs and MCAP episodes.
//!
//! Each input is drawn from a seed file by [`mutate`]: one structure-aware change (JSON numbers replaced by
//! huge, negative or non-finite ones, deep nesting, duplicate keys, wrong types, long strings; URDF elements
//! and attributes; MCAP length, offset and CRC fields) and a few byte-level ones. Input `i` of a run with
//! seed `s` is the same on every machine (ChaCha8 seeded from `s`, the reader and `i`).
//!
//! Every input runs in a worker thread under [`std::panic::catch_unwind`] with a wall-clock limit: a panic,
//! an input that takes longer than the limit, and a broken invariant (a file rejected without an error,
//! valid knowledge that does not read back) are failures; any other outcome, accepted or rejected, is a
//! pass. Failing inputs are saved as `<artifacts>/<reader>/<hash>.bin`, with `<hash>.seed` naming the seed
//! file whose place the input took (the folder its relative paths resolve against); [`replay`] runs one.
//! In a binary that installs [`CountingAlloc`] as its global allocator, the bytes the worker holds are
//! counted: an input whose peak goes past [`Config::memory_limit`] is a failure too, and the run reports
//! the largest peak. An input that asks for more than the system gives (`scripts/fuzz` limits the run's
//! address space) aborts the process after the allocator names the input.

pub mod alloc;
mod corpus;
mod mutate;
mod target;

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::fmt;
use std::panic::{self, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sha2::{Digest, Sha256};

pub use alloc::CountingAlloc;
pub use target::Verdict;

/// The readers the harness drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Reader {
    /// `knowledge.json` with the tracks it references (`knowdemo check`).
    Knowledge,
    /// A pose track (`motion/*.json`) and the motion clips of its task.
    Track,
    /// `scene.json` with its assets, the `scene` summary and a sampled layout.
    Scene,
    /// An asset's parts sidecar (`<stem>.parts.json`) against its URDF.
    Sidecar,
    /// An asset's URDF (with its sidecar).
    Urdf,
    /// An MCAP episode (summary and frames).
    Mcap,
}

impl Reader {
    /// Every reader, in the order runs report them.
    pub const ALL: [Reader; 6] = [
        Reader::Knowledge,
        Reader::Track,
        Reader::Scene,
        Reader::Sidecar,
        Reader::Urdf,
        Reader::Mcap,
    ];

    /// The reader's name on the command line and in artifact folders.
    pub fn name(self) -> &'static str {
        match self {
            Reader::Knowledge => "knowledge",
            Reader::Track => "track",
            Reader::Scene => "scene",
            Reader::Sidecar => "sidecar",
            Reader::Urdf => "urdf",
            Reader::Mcap => "mcap",
        }
    }

    /// The reader named `name`.
    pub fn from_name(name: &str) -> Option<Reader> {
        Reader::ALL.into_iter().find(|r| r.name() == name)
    }

    fn format(self) -> mutate::Format {
        match self {
            Reader::Urdf => mutate::Format::Xml,
            Reader::Mcap => mutate::Format::Mcap,
            _ => mutate::Format::Json,
        }
    }
}

impl fmt::Display for Reader {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What a run does.
#[derive(Debug, Clone)]
pub struct Config {
    /// The repository root (holding `models/` and `tests/data/`).
    pub root: PathBuf,
    /// Inputs per reader.
    pub inputs: u64,
    /// The run's seed (input `i` depends on it, the reader and `i` only).
    pub seed: u64,
    /// The wall-clock limit of one input.
    pub time_limit: Duration,
    /// Where failing inputs go (`<artifacts>/<reader>/<hash>.bin`).
    pub artifacts: PathBuf,
    /// A reader stops after this many timeouts (each leaves a worker thread running).
    pub max_timeouts: u64,
    /// The most bytes one input may hold at once (measured with [`CountingAlloc`] installed).
    pub memory_limit: u64,
}

/// [`Config::memory_limit`]'s default: 1 GiB.
pub const DEFAULT_MEMORY_LIMIT: u64 = 1 << 30;

impl Config {
    /// `inputs` per reader from the files under `root`, seed 0, 2 s per input, artifacts in
    /// `<root>/fuzz/artifacts`.
    pub fn new(root: &Path, inputs: u64) -> Config {
        Config {
            root: root.to_path_buf(),
            inputs,
            seed: 0,
            time_limit: Duration::from_secs(2),
            artifacts: root.join("fuzz").join("artifacts"),
            max_timeouts: 5,
            memory_limit: DEFAULT_MEMORY_LIMIT,
        }
    }
}

/// How a failing input failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailureKind {
    /// The reader panicked.
    Panic,
    /// The input took longer than the time limit.
    Timeout,
    /// The reader returned, but broke one of its promises.
    Invariant,
    /// The input held more memory at once than [`Config::memory_limit`].
    Memory,
}

impl fmt::Display for FailureKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            FailureKind::Panic => "panic",
            FailureKind::Timeout => "timeout",
            FailureKind::Invariant => "broken invariant",
            FailureKind::Memory => "memory beyond the bound",
        })
    }
}

/// One failing input.
#[derive(Debug, Clone)]
pub struct Failure {
    pub kind: FailureKind,
    /// The input's index in the run.
    pub index: u64,
    /// The panic message (with its location), the timeout, or the broken invariant.
    pub message: String,
    /// The seed file whose place the input took.
    pub seed_file: PathBuf,
    /// Where the input was saved (`None` when saving failed: then `message` says why).
    pub saved: Option<PathBuf>,
}

/// What a run of one reader found.
#[derive(Debug, Clone)]
pub struct Report {
    pub reader: Reader,
    /// Seed files mutated.
    pub seeds: usize,
    /// Inputs run.
    pub inputs: u64,
    /// Inputs the reader accepted (the rest it rejected with an error, or failed on).
    pub accepted: u64,
    pub panics: u64,
    pub timeouts: u64,
    pub invariants: u64,
    /// Wall-clock time of the run.
    pub elapsed: Duration,
    /// Inputs that held more memory than the bound.
    pub memory: u64,
    /// The largest peak of one input's holdings, in bytes, and that input's index; `None` when the
    /// allocations were not counted ([`CountingAlloc`] is not the global allocator).
    pub peak: Option<(u64, u64)>,
    /// The failures with a distinct message (at most 50), each saved.
    pub failures: Vec<Failure>,
}

impl Report {
    /// Inputs per second.
    pub fn rate(&self) -> f64 {
        self.inputs as f64 / self.elapsed.as_secs_f64().max(1e-9)
    }

    /// Inputs that failed.
    pub fn failed(&self) -> u64 {
        self.panics + self.timeouts + self.invariants + self.memory
    }

    /// Whether no input failed.
    pub fn clean(&self) -> bool {
        self.failed() == 0
    }
}

/// How far a run is, for progress lines.
#[derive(Debug, Clone)]
pub struct Progress {
    pub reader: Reader,
    pub done: u64,
    pub total: u64,
    pub failures: u64,
    pub elapsed: Duration,
    /// The failure just saved (progress is reported at once for each).
    pub failure: Option<Failure>,
}

/// Why a run could not start.
#[derive(Debug, thiserror::Error)]
pub enum FuzzError {
    #[error("{reader}: no seed files found under {root}")]
    NoSeeds { reader: Reader, root: PathBuf },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{0}")]
    Seed(String),
}

/// The outcome of one input in a worker.
enum Outcome {
    Done(Verdict),
    Panic(String),
    Invariant(String),
}

thread_local! {
    /// Set in worker threads: their panics are recorded here instead of printed.
    static PANIC: RefCell<Option<Option<String>>> = const { RefCell::new(None) };
}

type Hook = Box<dyn Fn(&panic::PanicHookInfo<'_>) + Sync + Send + 'static>;

/// Installs a panic hook that records workers' panics (message and location) and passes others on; the
/// previous hook comes back when the guard drops.
struct HookGuard {
    previous: Option<Arc<Hook>>,
}

impl HookGuard {
    fn install() -> HookGuard {
        let previous: Arc<Hook> = Arc::new(panic::take_hook());
        let chained = previous.clone();
        panic::set_hook(Box::new(move |info| {
            let worker = PANIC.with(|p| p.borrow().is_some());
            if !worker {
                chained(info);
                return;
            }
            let payload = info.payload();
            let message = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "(a panic without a message)".to_string());
            let at = info
                .location()
                .map(|l| format!(" at {}:{}:{}", l.file(), l.line(), l.column()))
                .unwrap_or_default();
            PANIC.with(|p| *p.borrow_mut() = Some(Some(format!("{message}{at}"))));
        }));
        HookGuard {
            previous: Some(previous),
        }
    }
}

impl Drop for HookGuard {
    fn drop(&mut self) {
        if let Some(previous) = self.previous.take() {
            let _ = panic::take_hook();
            panic::set_hook(Box::new(move |info| previous(info)));
        }
    }
}

struct Job {
    index: u64,
    seed: usize,
    input: Vec<u8>,
}

/// A worker thread running inputs of one target.
struct Worker {
    jobs: mpsc::Sender<Job>,
    results: mpsc::Receiver<(u64, Outcome, u64)>,
}

impl Worker {
    fn spawn(target: Arc<target::Target>, scratch: PathBuf) -> Result<Worker, FuzzError> {
        let (jobs, job_rx) = mpsc::channel::<Job>();
        let (result_tx, results) = mpsc::channel();
        std::thread::Builder::new()
            .name("fuzz-worker".into())
            .stack_size(8 << 20)
            .spawn(move || {
                PANIC.with(|p| *p.borrow_mut() = Some(None));
                let mut state = target.state(&scratch);
                let reader = target.reader().name();
                while let Ok(job) = job_rx.recv() {
                    let held = alloc::start_input(reader, job.index);
                    let run = panic::catch_unwind(AssertUnwindSafe(|| {
                        target.exec(&mut state, job.seed, &job.input)
                    }));
                    let peak = alloc::peak_since(held);
                    let outcome = match run {
                        Ok(Ok(v)) => Outcome::Done(v),
                        Ok(Err(broken)) => Outcome::Invariant(broken),
                        Err(_) => Outcome::Panic(
                            PANIC
                                .with(|p| p.borrow_mut().replace(None).flatten())
                                .unwrap_or_else(|| "(no message)".into()),
                        ),
                    };
                    if result_tx.send((job.index, outcome, peak)).is_err() {
                        break;
                    }
                }
                let _ = std::fs::remove_dir_all(&scratch);
            })
            .map_err(|source| FuzzError::Io {
                path: PathBuf::from("<worker thread>"),
                source,
            })?;
        Ok(Worker { jobs, results })
    }

    /// Runs one input: its outcome and the peak of the worker's holdings during it; `None` when it did not
    /// finish within `limit`.
    fn run(&self, job: Job, limit: Duration) -> Option<(Outcome, u64)> {
        let index = job.index;
        self.jobs.send(job).ok()?;
        loop {
            match self.results.recv_timeout(limit) {
                Ok((i, outcome, peak)) if i == index => return Some((outcome, peak)),
                Ok(_) => continue,
                Err(_) => return None,
            }
        }
    }
}

fn memory_message(peak: u64, limit: u64) -> String {
    format!(
        "held up to {} at once, beyond the bound of {}",
        size(peak),
        size(limit)
    )
}

/// `bytes` in MiB, or in KiB below one MiB.
fn size(bytes: u64) -> String {
    if bytes < 1 << 20 {
        format!("{:.1} KiB", bytes as f64 / 1024.0)
    } else {
        format!("{:.1} MiB", bytes as f64 / (1u64 << 20) as f64)
    }
}

/// How far `report`'s run is after input `index`.
fn progress_at(
    report: &Report,
    index: u64,
    config: &Config,
    start: Instant,
    failure: Option<Failure>,
) -> Progress {
    Progress {
        reader: report.reader,
        done: index + 1,
        total: config.inputs,
        failures: report.failed(),
        elapsed: start.elapsed(),
        failure,
    }
}

/// The RNG of input `index` of `reader` in a run seeded `seed`.
fn input_rng(seed: u64, reader: Reader, index: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(((reader as u64) << 56) ^ index);
    rng
}

/// A scratch folder for files a reader must read from disk (MCAP): in memory when `/dev/shm` exists.
fn scratch_root() -> PathBuf {
    let shm = Path::new("/dev/shm");
    let base = if shm.is_dir() {
        shm.to_path_buf()
    } else {
        std::env::temp_dir()
    };
    base.join(format!("knowdemo-fuzz-{}", std::process::id()))
}

fn hash_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .take(8)
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Saves a failing input and the seed file it stood for; returns the input's path.
fn save(dir: &Path, input: &[u8], seed_file: &Path) -> std::io::Result<PathBuf> {
    std::fs::create_dir_all(dir)?;
    let hash = hash_hex(input);
    let path = dir.join(format!("{hash}.bin"));
    std::fs::write(&path, input)?;
    std::fs::write(
        dir.join(format!("{hash}.seed")),
        format!("{}\n", seed_file.display()),
    )?;
    Ok(path)
}

/// Runs `config.inputs` inputs of `reader`; `progress` is called about every second and for every failure
/// saved.
///
/// Errors: no seed files, or a seed that cannot be prepared (the MCAP seeds are written by the episode
/// writer into a scratch folder).
pub fn run(
    reader: Reader,
    config: &Config,
    mut progress: impl FnMut(&Progress),
) -> Result<Report, FuzzError> {
    let scratch = scratch_root().join(reader.name());
    let target = Arc::new(target::Target::new(reader, &config.root, &scratch)?);
    let _hook = HookGuard::install();
    let mut generation = 0u32;
    let mut next_scratch = || {
        generation += 1;
        scratch.join(format!("worker-{generation}"))
    };
    let mut worker = Worker::spawn(target.clone(), next_scratch())?;
    let start = Instant::now();
    let mut last_progress = start;
    let mut report = Report {
        reader,
        seeds: target.seeds(),
        inputs: 0,
        accepted: 0,
        panics: 0,
        timeouts: 0,
        invariants: 0,
        memory: 0,
        elapsed: Duration::ZERO,
        peak: alloc::installed().then_some((0, 0)),
        failures: Vec::new(),
    };
    let mut seen: BTreeMap<String, ()> = BTreeMap::new();
    for index in 0..config.inputs {
        let mut rng = input_rng(config.seed, reader, index);
        let seed = rng.random_range(0..target.seeds());
        let input = target.mutate(&mut rng, seed);
        let kept = input.clone();
        let outcome = worker.run(Job { index, seed, input }, config.time_limit);
        report.inputs += 1;
        let (outcome, peak) = match outcome {
            Some((o, p)) => (Some(o), p),
            None => (None, 0),
        };
        if let Some(largest) = &mut report.peak {
            if peak > largest.0 {
                *largest = (peak, index);
            }
        }
        let over = report.peak.is_some() && peak > config.memory_limit;
        let failure = match outcome {
            Some(Outcome::Done(_)) if over => {
                report.memory += 1;
                Some((
                    FailureKind::Memory,
                    memory_message(peak, config.memory_limit),
                ))
            }
            Some(Outcome::Done(Verdict::Accepted)) => {
                report.accepted += 1;
                None
            }
            Some(Outcome::Done(Verdict::Rejected(_))) => None,
            Some(Outcome::Panic(m)) => {
                report.panics += 1;
                Some((FailureKind::Panic, m))
            }
            Some(Outcome::Invariant(m)) => {
                report.invariants += 1;
                Some((FailureKind::Invariant, m))
            }
            None => {
                report.timeouts += 1;
                // The stuck worker is left to finish on its own; a fresh one takes the next input.
                worker = Worker::spawn(target.clone(), next_scratch())?;
                Some((
                    FailureKind::Timeout,
                    format!("no result within {:?}", config.time_limit),
                ))
            }
        };
        if let Some((kind, message)) = failure {
            let key = format!("{kind}: {}", message.lines().next().unwrap_or_default());
            if seen.len() < 50 && seen.insert(key, ()).is_none() {
                let seed_file = target.seed_file(seed).to_path_buf();
                let (saved, message) =
                    match save(&config.artifacts.join(reader.name()), &kept, &seed_file) {
                        Ok(p) => (Some(p), message),
                        Err(e) => (None, format!("{message} (not saved: {e})")),
                    };
                let failure = Failure {
                    kind,
                    index,
                    message,
                    seed_file,
                    saved,
                };
                progress(&progress_at(
                    &report,
                    index,
                    config,
                    start,
                    Some(failure.clone()),
                ));
                report.failures.push(failure);
            }
            if report.timeouts >= config.max_timeouts {
                break;
            }
        }
        if last_progress.elapsed() >= Duration::from_secs(1) {
            last_progress = Instant::now();
            progress(&progress_at(&report, index, config, start, None));
        }
    }
    report.elapsed = start.elapsed();
    drop(worker);
    let _ = std::fs::remove_dir_all(&scratch);
    Ok(report)
}

/// What [`replay`] found.
#[derive(Debug, Clone)]
pub struct Replay {
    /// The seed file the input stood for.
    pub seed_file: PathBuf,
    /// `None` when the input passed (its verdict is in `verdict`).
    pub failure: Option<(FailureKind, String)>,
    pub verdict: Option<Verdict>,
    pub elapsed: Duration,
    /// The peak of the input's holdings in bytes, when allocations are counted.
    pub peak: Option<u64>,
}

/// Runs the saved input `file` through `reader` once, in the place of the seed file named by the
/// `<hash>.seed` next to it (or, without one, in its own place).
///
/// Errors: the input or the seed cannot be read.
pub fn replay(
    reader: Reader,
    file: &Path,
    time_limit: Duration,
    memory_limit: u64,
    root: &Path,
) -> Result<Replay, FuzzError> {
    let input = std::fs::read(file).map_err(|source| FuzzError::Io {
        path: file.to_path_buf(),
        source,
    })?;
    let note = file.with_extension("seed");
    let seed_file = match std::fs::read_to_string(&note) {
        Ok(s) => PathBuf::from(s.trim()),
        Err(_) => file.to_path_buf(),
    };
    let seed_file = if seed_file.is_absolute() {
        seed_file
    } else {
        root.join(seed_file)
    };
    let scratch = scratch_root().join(format!("replay-{}", reader.name()));
    let target = Arc::new(target::Target::single(reader, &seed_file, &scratch)?);
    let _hook = HookGuard::install();
    let worker = Worker::spawn(target, scratch.join("worker"))?;
    let start = Instant::now();
    let outcome = worker.run(
        Job {
            index: 0,
            seed: 0,
            input,
        },
        time_limit,
    );
    let elapsed = start.elapsed();
    drop(worker);
    let _ = std::fs::remove_dir_all(&scratch);
    let peak = outcome
        .as_ref()
        .map(|(_, p)| *p)
        .filter(|_| alloc::installed());
    let over = peak.is_some_and(|p| p > memory_limit);
    let (failure, verdict) = match outcome.map(|(o, _)| o) {
        Some(Outcome::Done(_)) if over => (
            Some((
                FailureKind::Memory,
                memory_message(peak.unwrap_or(0), memory_limit),
            )),
            None,
        ),
        Some(Outcome::Done(v)) => (None, Some(v)),
        Some(Outcome::Panic(m)) => (Some((FailureKind::Panic, m)), None),
        Some(Outcome::Invariant(m)) => (Some((FailureKind::Invariant, m)), None),
        None => (
            Some((
                FailureKind::Timeout,
                format!("no result within {time_limit:?}"),
            )),
            None,
        ),
    };
    Ok(Replay {
        seed_file,
        failure,
        verdict,
        elapsed,
        peak,
    })
}

/// Input `index` of `reader` in a run with `config`, saved as a failing input is (under
/// `<artifacts>/<reader>/`, with the `.seed` note of its seed file); returns the input's path. For an
/// input that aborted the run (its allocation failed), so that it can be replayed.
///
/// Errors: the seeds cannot be prepared, or the input cannot be written.
pub fn save_input(reader: Reader, config: &Config, index: u64) -> Result<PathBuf, FuzzError> {
    let scratch = scratch_root().join(format!("save-{}", reader.name()));
    let target = target::Target::new(reader, &config.root, &scratch)?;
    let mut rng = input_rng(config.seed, reader, index);
    let seed = rng.random_range(0..target.seeds());
    let input = target.mutate(&mut rng, seed);
    let dir = config.artifacts.join(reader.name());
    let saved = save(&dir, &input, target.seed_file(seed)).map_err(|source| FuzzError::Io {
        path: dir.clone(),
        source,
    });
    let _ = std::fs::remove_dir_all(&scratch);
    saved
}
