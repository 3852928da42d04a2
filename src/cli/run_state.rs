//! A generation run's dataset directory before the run starts: a new run, a `--resume` of an interrupted
//! one, or an `--append` of other attempts of the same run. Checks the directory's `run.json` against this
//! invocation (naming the first differing setting), reads the journal of finished attempts and removes the
//! episode files that no journal line owns (written by an attempt that did not finish).

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use sha2::{Digest, Sha256};

use crate::dataset::index::{episode_number, EPISODES_DIR};
use crate::dataset::journal::{
    read_journal, read_run, write_run, JournalLine, RunFile, RunIdentity, RUN_FILE,
};

use super::InputError;

/// What a run starts from.
#[derive(Debug)]
pub struct RunState {
    /// The attempts earlier sessions finished (every range the directory holds), in attempt order.
    pub previous: Vec<JournalLine>,
    /// The journal's length in whole lines (a damaged last line is cut off when it is opened).
    pub journal_len: u64,
    /// This process's session number.
    pub session: u64,
    /// Wall-clock seconds of the earlier sessions (each up to its last finished attempt).
    pub earlier_wall_s: f64,
}

impl RunState {
    /// The attempts finished by earlier sessions.
    pub fn finished(&self) -> BTreeSet<u64> {
        self.previous.iter().map(|l| l.attempt).collect()
    }
}

fn input(msg: String) -> anyhow::Error {
    anyhow::Error::new(InputError(msg))
}

/// SHA-256 (hex) of the task folder's files that decide a run's episodes: `knowledge.json`, `scene.json`
/// and the motion tracks under `motion/`.
pub fn task_inputs(task: &Path) -> anyhow::Result<BTreeMap<String, String>> {
    let mut files = vec!["knowledge.json".to_string(), "scene.json".to_string()];
    if let Ok(read) = std::fs::read_dir(task.join("motion")) {
        let mut tracks: Vec<String> = read
            .flatten()
            .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
            .map(|e| format!("motion/{}", e.file_name().to_string_lossy()))
            .collect();
        tracks.sort();
        files.extend(tracks);
    }
    let mut inputs = BTreeMap::new();
    for rel in files {
        let path = task.join(&rel);
        let bytes = std::fs::read(&path).map_err(|e| input(format!("{}: {e}", path.display())))?;
        let digest = Sha256::digest(&bytes);
        let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
        inputs.insert(rel, hex);
    }
    Ok(inputs)
}

fn overlaps(a: (u64, u64), b: (u64, u64)) -> bool {
    a.0 < b.1 && b.0 < a.1
}

/// Removes `DIR/episodes/episode_N.mcap` for N in `range` that no journal line records as its episode.
fn remove_unowned(
    dir: &Path,
    range: (u64, u64),
    owned: &BTreeSet<String>,
) -> anyhow::Result<usize> {
    let episodes = dir.join(EPISODES_DIR);
    let Ok(read) = std::fs::read_dir(&episodes) else {
        return Ok(0);
    };
    let mut removed = 0;
    for item in read.flatten() {
        // writer temporaries (`.episode_N.mcap.partial`) have no episode number
        let name = item.file_name().to_string_lossy().into_owned();
        let file = format!("{EPISODES_DIR}/{name}");
        let Some(n) = episode_number(&file) else {
            continue;
        };
        if (range.0..range.1).contains(&n) && !owned.contains(&file) {
            let path = item.path();
            std::fs::remove_file(&path).map_err(|e| input(format!("{}: {e}", path.display())))?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// Prepares `dir` for the attempts `range` of the run `identity`: refuses a directory of another run (the
/// first differing setting named), a non-empty one without `--resume`/`--append`, overlapping attempts on
/// `--append`; writes `run.json`; returns what earlier sessions finished.
pub fn prepare(
    dir: &Path,
    identity: &RunIdentity,
    range: (u64, u64),
    resume: bool,
    append: bool,
) -> anyhow::Result<RunState> {
    if dir.exists() && !dir.is_dir() {
        return Err(input(format!(
            "--out {}: exists and is not a directory",
            dir.display()
        )));
    }
    let existing = read_run(dir).map_err(|e| input(e.to_string()))?;
    let holds_files = std::fs::read_dir(dir).is_ok_and(|mut r| r.next().is_some());
    let mut run = match existing {
        None if holds_files && (resume || !append) => {
            let verb = if resume { "resume" } else { "write to" };
            return Err(input(format!(
                "{}: not empty and has no {RUN_FILE}: not a generation run to {verb}; choose another --out",
                dir.display()
            )));
        }
        None => RunFile {
            identity: identity.clone(),
            attempts: vec![range],
        },
        Some(run) => {
            if let Some((what, theirs, ours)) = run.identity.difference(identity) {
                return Err(input(format!(
                    "{}: holds a run with another {what} ({theirs}; this invocation: {ours}); use the same \
                     settings, or choose another --out",
                    dir.join(RUN_FILE).display()
                )));
            }
            if resume {
                if run.attempts != [range] {
                    return Err(input(format!(
                        "{}: holds attempts {}; --resume continues exactly those (pass --attempts {})",
                        dir.join(RUN_FILE).display(),
                        show_ranges(&run.attempts),
                        show_ranges(&run.attempts)
                    )));
                }
                run
            } else if append {
                if let Some(r) = run.attempts.iter().find(|r| overlaps(**r, range)) {
                    return Err(input(format!(
                        "{}: already holds attempts {}..{}, which overlap --attempts {}..{}",
                        dir.join(RUN_FILE).display(),
                        r.0,
                        r.1,
                        range.0,
                        range.1
                    )));
                }
                let mut run = run;
                run.attempts.push(range);
                run.attempts.sort_unstable();
                run
            } else {
                return Err(input(format!(
                    "{}: already holds attempts {} of this run; pass --resume to continue an interrupted \
                     run, --append to add other attempts, or choose another --out",
                    dir.display(),
                    show_ranges(&run.attempts)
                )));
            }
        }
    };
    std::fs::create_dir_all(dir).map_err(|e| input(format!("--out {}: {e}", dir.display())))?;
    let (lines, journal_len) = read_journal(dir).map_err(|e| input(e.to_string()))?;
    let session = lines.iter().map(|l| l.session + 1).max().unwrap_or(0);
    let mut walls: BTreeMap<u64, f64> = BTreeMap::new();
    for l in &lines {
        let w = walls.entry(l.session).or_default();
        *w = w.max(l.elapsed_s);
    }
    let owned: BTreeSet<String> = lines
        .iter()
        .filter_map(|l| l.episode.as_ref().map(|e| e.file.clone()))
        .collect();
    let removed = remove_unowned(dir, range, &owned)?;
    if removed > 0 {
        eprintln!(
            "removed {removed} episode file(s) of unfinished attempts from {}",
            dir.display()
        );
    }
    run.identity = identity.clone();
    write_run(dir, &run).map_err(|e| input(e.to_string()))?;
    Ok(RunState {
        previous: lines,
        journal_len,
        session,
        earlier_wall_s: walls.values().sum(),
    })
}

/// `a..b, c..d`.
pub fn show_ranges(ranges: &[(u64, u64)]) -> String {
    ranges
        .iter()
        .map(|(a, b)| format!("{a}..{b}"))
        .collect::<Vec<_>>()
        .join(", ")
}
