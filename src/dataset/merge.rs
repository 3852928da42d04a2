//! Merging shard directories of one generation run (`knowdemo dataset merge`): the shards must come from
//! one run (the same [`RunIdentity`]), hold disjoint attempt ranges and be finished (every attempt of their
//! ranges journaled); the merged directory holds their episodes, an index and a journal in attempt order,
//! and a `run.json` with the union of the ranges, so it is byte for byte (episodes and index) what one run
//! over the union writes. It is written into a temporary sibling and renamed into place.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use super::index::{write_index, EPISODES_DIR};
use super::journal::{
    attempts_of, read_journal, read_run, write_journal, write_run, JournalLine, RunFile,
    RunIdentity, RUN_FILE,
};
use super::EpisodeEntry;

/// Why shards cannot be merged. Every variant names the shard it is about.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    #[error("no shard to merge")]
    NoShards,
    #[error("{}: not a generation run's directory (no readable {RUN_FILE}): {reason}", shard.display())]
    NotARun { shard: PathBuf, reason: String },
    #[error("{}: another run than {}: its {what} is {theirs}, not {ours}", shard.display(), first.display())]
    OtherRun {
        shard: PathBuf,
        first: PathBuf,
        what: String,
        theirs: String,
        ours: String,
    },
    #[error("{} and {}: both hold attempts {}..{}", a.display(), b.display(), range.0, range.1)]
    Overlap {
        a: PathBuf,
        b: PathBuf,
        range: (u64, u64),
    },
    #[error("{}: unfinished: {count} attempt(s) of its range are not in its journal (first: {first}); resume it with `knowdemo generate ... --resume` first", shard.display())]
    Unfinished {
        shard: PathBuf,
        count: usize,
        first: u64,
    },
    #[error("{}: the journal records episode {file}, which is not there", shard.display())]
    MissingEpisode { shard: PathBuf, file: String },
    #[error("--out {}: exists and is not empty", out.display())]
    OutNotEmpty { out: PathBuf },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Dataset(#[from] super::DatasetError),
}

/// What a merge wrote.
#[derive(Debug)]
pub struct Merged {
    pub identity: RunIdentity,
    /// The attempt ranges of the merged directory, coalesced.
    pub attempts: Vec<(u64, u64)>,
    /// Attempt ranges between the first and the last attempt that no shard holds.
    pub gaps: Vec<(u64, u64)>,
    /// The journal lines, in attempt order (sessions renumbered so each shard's stay distinct).
    pub lines: Vec<JournalLine>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> MergeError + '_ {
    move |source| MergeError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Merges `shards` into `out`; `finish(tmp_dir, &merged)` writes further files (the summary) into the
/// temporary directory before it is renamed to `out`.
///
/// Errors: [`MergeError`], naming the shard; nothing is left at `out` on error.
pub fn merge_shards(
    shards: &[PathBuf],
    out: &Path,
    finish: impl FnOnce(&Path, &Merged) -> Result<(), MergeError>,
) -> Result<Merged, MergeError> {
    let Some(first) = shards.first() else {
        return Err(MergeError::NoShards);
    };
    if std::fs::read_dir(out).is_ok_and(|mut r| r.next().is_some()) || out.is_file() {
        return Err(MergeError::OutNotEmpty {
            out: out.to_path_buf(),
        });
    }
    // every shard: one run, finished
    let mut runs: Vec<(PathBuf, RunFile, Vec<JournalLine>)> = Vec::new();
    for shard in shards {
        let run = match read_run(shard) {
            Ok(Some(run)) => run,
            Ok(None) => {
                return Err(MergeError::NotARun {
                    shard: shard.clone(),
                    reason: "not found".into(),
                })
            }
            Err(e) => {
                return Err(MergeError::NotARun {
                    shard: shard.clone(),
                    reason: e.to_string(),
                })
            }
        };
        if let Some((_, first_run, _)) = runs.first() {
            if let Some((what, ours, theirs)) = first_run.identity.difference(&run.identity) {
                return Err(MergeError::OtherRun {
                    shard: shard.clone(),
                    first: first.clone(),
                    what,
                    theirs,
                    ours,
                });
            }
        }
        let (lines, _) = read_journal(shard)?;
        let journaled: BTreeSet<u64> = lines.iter().map(|l| l.attempt).collect();
        let missing: Vec<u64> = attempts_of(&run.attempts)
            .filter(|a| !journaled.contains(a))
            .collect();
        if let Some(&first_missing) = missing.first() {
            return Err(MergeError::Unfinished {
                shard: shard.clone(),
                count: missing.len(),
                first: first_missing,
            });
        }
        for line in &lines {
            if let Some(e) = &line.episode {
                if !shard.join(&e.file).is_file() {
                    return Err(MergeError::MissingEpisode {
                        shard: shard.clone(),
                        file: e.file.clone(),
                    });
                }
            }
        }
        runs.push((shard.clone(), run, lines));
    }
    // disjoint ranges; gaps between them
    let mut ranges: Vec<((u64, u64), &PathBuf)> = runs
        .iter()
        .flat_map(|(shard, run, _)| run.attempts.iter().map(move |r| (*r, shard)))
        .collect();
    ranges.sort_by_key(|(r, _)| *r);
    let mut attempts: Vec<(u64, u64)> = Vec::new();
    let mut gaps = Vec::new();
    for pair in ranges.windows(2) {
        let [(a, sa), (b, sb)] = pair else { continue };
        if b.0 < a.1 {
            return Err(MergeError::Overlap {
                a: (*sa).clone(),
                b: (*sb).clone(),
                range: (b.0, a.1.min(b.1)),
            });
        }
        if b.0 > a.1 {
            gaps.push((a.1, b.0));
        }
    }
    for (r, _) in &ranges {
        match attempts.last_mut() {
            Some(last) if last.1 == r.0 => last.1 = r.1,
            _ => attempts.push(*r),
        }
    }
    // the merged directory, written aside
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "merged".into());
    let tmp = out.with_file_name(format!(".{name}.merge-partial"));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
    }
    let result = (|| {
        let episodes = tmp.join(EPISODES_DIR);
        std::fs::create_dir_all(&episodes).map_err(io(&episodes))?;
        let mut lines = Vec::new();
        let mut entries: Vec<EpisodeEntry> = Vec::new();
        let mut session_offset = 0;
        for (shard, _, shard_lines) in &runs {
            let sessions = shard_lines.iter().map(|l| l.session + 1).max().unwrap_or(0);
            for line in shard_lines {
                if let Some(e) = &line.episode {
                    let (from, to) = (shard.join(&e.file), tmp.join(&e.file));
                    if std::fs::hard_link(&from, &to).is_err() {
                        std::fs::copy(&from, &to).map_err(io(&from))?;
                    }
                    entries.push(e.clone());
                }
                let mut line = line.clone();
                line.session += session_offset;
                lines.push(line);
            }
            session_offset += sessions;
        }
        lines.sort_by_key(|l| l.attempt);
        entries.sort_by(|a, b| a.file.cmp(&b.file));
        write_index(&tmp, &entries)?;
        write_journal(&tmp, &lines)?;
        let identity = runs
            .first()
            .map(|(_, r, _)| r.identity.clone())
            .ok_or(MergeError::NoShards)?;
        write_run(
            &tmp,
            &RunFile {
                identity: identity.clone(),
                attempts: attempts.clone(),
            },
        )?;
        let merged = Merged {
            identity,
            attempts: attempts.clone(),
            gaps: gaps.clone(),
            lines,
        };
        finish(&tmp, &merged)?;
        if out.exists() {
            std::fs::remove_dir(out).map_err(io(out))?;
        }
        std::fs::rename(&tmp, out).map_err(io(out))?;
        Ok(merged)
    })();
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    result
}
