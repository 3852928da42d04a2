//! Each reader's input as the CLI reads it, with the seed file's context: the folder its relative paths
//! resolve against, the knowledge and the other tracks of a track's task, the URDF of a sidecar, the
//! sidecar of a URDF, the assets a scene names (loaded once and shared, as one `scene` run shares them).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use rand_chacha::ChaCha8Rng;

use super::corpus::seed_files;
use super::mutate::{self, Shape};
use super::{FuzzError, Reader};
use crate::cli::check::{check_text, CLIP_RATE_HZ};
use crate::knowledge::{summary, Knowledge, KNOWLEDGE_FILE};
use crate::motion::{link_motion, PoseTrack};
use crate::scene::{Asset, SceneIndex};

/// What a reader made of an input that did not fail.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    /// The input was read (and what follows reading it ran).
    Accepted,
    /// The reader refused the input with this error.
    Rejected(String),
}

type Urdf = (
    String,
    BTreeMap<String, crate::scene::Link>,
    Vec<crate::scene::Joint>,
);

enum Context {
    None,
    Track {
        knowledge: Option<Box<Knowledge>>,
        /// The id of the track record whose file this is.
        record: Option<String>,
        /// The task's other tracks by id.
        tracks: BTreeMap<String, PoseTrack>,
    },
    Sidecar {
        urdf: PathBuf,
        parsed: Option<Urdf>,
    },
    Urdf {
        sidecar: Option<String>,
    },
}

struct SeedFile {
    path: PathBuf,
    bytes: Vec<u8>,
    shape: Shape,
    context: Context,
}

/// A reader with its seeds.
pub(crate) struct Target {
    reader: Reader,
    seeds: Vec<SeedFile>,
}

/// A worker's own state: its scratch folder and the assets its scenes loaded.
pub(crate) struct State {
    scratch: PathBuf,
    assets: BTreeMap<PathBuf, Arc<Asset>>,
}

fn context(reader: Reader, path: &Path) -> Context {
    match reader {
        Reader::Track => track_context(path),
        Reader::Sidecar => {
            let name = path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let stem = name.strip_suffix(".parts.json").unwrap_or(&name);
            let urdf = path.with_file_name(format!("{stem}.urdf"));
            let parsed = crate::fsutil::read_input(&urdf)
                .ok()
                .and_then(|t| Asset::parse_urdf(&urdf, &t).ok());
            Context::Sidecar { urdf, parsed }
        }
        Reader::Urdf => Context::Urdf {
            sidecar: crate::fsutil::read_input(&Asset::sidecar_path(path)).ok(),
        },
        _ => Context::None,
    }
}

/// The knowledge of the task folder holding `motion/<track>.json`, the record of the track and the
/// task's other tracks.
fn track_context(path: &Path) -> Context {
    let dir = path
        .parent()
        .and_then(Path::parent)
        .unwrap_or(Path::new("."));
    let knowledge = Knowledge::load(&dir.join(KNOWLEDGE_FILE))
        .ok()
        .map(Box::new);
    let mut record = None;
    let mut tracks = BTreeMap::new();
    if let Some(k) = &knowledge {
        for rec in &k.references.tracks {
            let file = dir.join(&rec.file);
            if file == path {
                record = Some(rec.id.clone());
            } else if let Ok(t) = PoseTrack::load(&file) {
                tracks.insert(rec.id.clone(), t);
            }
        }
    }
    Context::Track {
        knowledge,
        record,
        tracks,
    }
}

fn utf8(input: &[u8]) -> Result<&str, Verdict> {
    std::str::from_utf8(input).map_err(|_| Verdict::Rejected("not UTF-8".into()))
}

/// A rejection: its message must name the file (or one of `files`).
fn rejected(message: String, files: &[&Path]) -> Result<Verdict, String> {
    let named = files.iter().any(|f| {
        f.file_name()
            .is_some_and(|n| message.contains(n.to_string_lossy().as_ref()))
    });
    if message.trim().is_empty() {
        return Err("rejected with an empty error message".into());
    }
    if !named {
        return Err(format!(
            "the error does not name the file ({}): {message}",
            files
                .iter()
                .map(|f| f.display().to_string())
                .collect::<Vec<_>>()
                .join(" or ")
        ));
    }
    Ok(Verdict::Rejected(message))
}

/// What every loaded asset must answer without failing: each link's pose at the zero configuration.
fn exercise_asset(asset: &Asset) {
    let zero: BTreeMap<String, f64> = asset
        .movable_joints()
        .map(|j| (j.name.clone(), 0.0))
        .collect();
    for (name, link) in &asset.links {
        let _ = asset.root_from_link(name, &zero);
        let _ = link.collision_aabb();
    }
}

impl Target {
    /// The seeds of `reader` under `root`.
    ///
    /// Errors: none found, or the MCAP seeds cannot be written into `scratch`.
    pub(crate) fn new(reader: Reader, root: &Path, scratch: &Path) -> Result<Target, FuzzError> {
        let mut seeds = Vec::new();
        for path in seed_files(reader, root, &scratch.join("seeds"))? {
            let bytes = std::fs::read(&path).map_err(|source| FuzzError::Io {
                path: path.clone(),
                source,
            })?;
            let context = context(reader, &path);
            if matches!(context, Context::Sidecar { parsed: None, .. }) {
                // A sidecar whose URDF does not parse is never read.
                continue;
            }
            seeds.push(SeedFile {
                shape: Shape::scan(reader.format(), &bytes),
                path,
                bytes,
                context,
            });
        }
        if seeds.is_empty() {
            return Err(FuzzError::NoSeeds {
                reader,
                root: root.to_path_buf(),
            });
        }
        Ok(Target { reader, seeds })
    }

    /// One seed, `path`, only for its context (a replay).
    pub(crate) fn single(
        reader: Reader,
        path: &Path,
        _scratch: &Path,
    ) -> Result<Target, FuzzError> {
        let bytes = std::fs::read(path).unwrap_or_default();
        Ok(Target {
            reader,
            seeds: vec![SeedFile {
                shape: Shape::scan(reader.format(), &bytes),
                context: context(reader, path),
                path: path.to_path_buf(),
                bytes,
            }],
        })
    }

    pub(crate) fn reader(&self) -> Reader {
        self.reader
    }

    pub(crate) fn seeds(&self) -> usize {
        self.seeds.len()
    }

    pub(crate) fn seed_file(&self, seed: usize) -> &Path {
        self.seeds
            .get(seed)
            .map_or(Path::new(""), |s| s.path.as_path())
    }

    pub(crate) fn state(&self, scratch: &Path) -> State {
        let _ = std::fs::create_dir_all(scratch);
        State {
            scratch: scratch.to_path_buf(),
            assets: BTreeMap::new(),
        }
    }

    /// A mutation of seed `seed`.
    pub(crate) fn mutate(&self, rng: &mut ChaCha8Rng, seed: usize) -> Vec<u8> {
        let all: Vec<mutate::Seed<'_>> = self
            .seeds
            .iter()
            .map(|s| mutate::Seed {
                bytes: &s.bytes,
                shape: &s.shape,
            })
            .collect();
        let Some(one) = all.get(seed) else {
            return Vec::new();
        };
        mutate::mutate(rng, self.reader.format(), one, &all)
    }

    /// Reads `input` in the place of seed `seed`. `Err` is a broken invariant.
    pub(crate) fn exec(
        &self,
        state: &mut State,
        seed: usize,
        input: &[u8],
    ) -> Result<Verdict, String> {
        let Some(seed) = self.seeds.get(seed) else {
            return Err("no such seed".into());
        };
        let file = seed.path.as_path();
        match self.reader {
            Reader::Knowledge => knowledge(file, input),
            Reader::Track => track(file, &seed.context, input),
            Reader::Scene => scene(file, state, input),
            Reader::Sidecar => sidecar(file, &seed.context, input),
            Reader::Urdf => urdf(file, &seed.context, input),
            Reader::Mcap => mcap(state, input),
        }
    }
}

/// `knowdemo check`: the knowledge and the tracks it references; valid knowledge must read back.
fn knowledge(file: &Path, input: &[u8]) -> Result<Verdict, String> {
    let text = match utf8(input) {
        Ok(t) => t,
        Err(v) => return Ok(v),
    };
    let dir = file.parent().unwrap_or(Path::new("."));
    let (k, _clips, lines) = check_text(text, file, dir, CLIP_RATE_HZ);
    match k {
        Some(k) if lines.is_empty() => {
            let _ = summary(&k);
            let _ = k.admissible_orders(16);
            let again = k
                .to_json_pretty()
                .map_err(|e| format!("valid knowledge does not serialize: {e}"))?;
            let back = Knowledge::from_json_str(&again, file)
                .map_err(|e| format!("written knowledge does not read back: {e}"))?;
            if back != k {
                return Err("written knowledge reads back different".into());
            }
            Ok(Verdict::Accepted)
        }
        _ if lines.is_empty() => Err("rejected without an error".into()),
        _ => Ok(Verdict::Rejected(lines.join("\n"))),
    }
}

/// A track file, then the motion clips of its task that use it.
fn track(file: &Path, context: &Context, input: &[u8]) -> Result<Verdict, String> {
    let text = match utf8(input) {
        Ok(t) => t,
        Err(v) => return Ok(v),
    };
    let t = match PoseTrack::from_json_str(text, file) {
        Ok(t) => t,
        Err(es) if es.is_empty() => return Err("rejected without an error".into()),
        Err(es) => {
            let message = es
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join("\n");
            return rejected(message, &[file]);
        }
    };
    let (a, b) = t.camera_from_object.time_range();
    let _ = t.camera_from_object.at(0.5 * (a + b));
    if let Context::Track {
        knowledge: Some(k),
        record: Some(id),
        tracks,
    } = context
    {
        for m in &k.references.motions {
            if m.moving != *id && m.relative_to != *id {
                continue;
            }
            let side = |track_id: &String| {
                if track_id == id {
                    Some(&t)
                } else {
                    tracks.get(track_id)
                }
            };
            if let (Some(moving), Some(reference)) = (side(&m.moving), side(&m.relative_to)) {
                let _ = link_motion(m, moving, reference, CLIP_RATE_HZ);
            }
        }
    }
    Ok(Verdict::Accepted)
}

/// `knowdemo scene`: the scene with its assets, its summary, and layouts sampled from two seeds.
fn scene(file: &Path, state: &mut State, input: &[u8]) -> Result<Verdict, String> {
    let text = match utf8(input) {
        Ok(t) => t,
        Err(v) => return Ok(v),
    };
    let index = match SceneIndex::from_text_with_assets(file, text.to_string(), &mut state.assets) {
        Ok(i) => i,
        Err(e) => return rejected(e.to_string(), &[file]),
    };
    let _ = crate::cli::scene::summary(&index, index.nominal_layout());
    let _ = index.to_json();
    for seed in 0..2 {
        if let Ok(layout) = index.sample_layout(seed) {
            let _ = layout.to_json();
        }
    }
    Ok(Verdict::Accepted)
}

/// A parts sidecar against its (parsed) URDF.
fn sidecar(file: &Path, context: &Context, input: &[u8]) -> Result<Verdict, String> {
    let Context::Sidecar {
        urdf,
        parsed: Some(parsed),
    } = context
    else {
        return Ok(Verdict::Rejected(
            "the sidecar's URDF does not parse".into(),
        ));
    };
    let text = match utf8(input) {
        Ok(t) => t,
        Err(v) => return Ok(v),
    };
    match Asset::from_parsed_urdf(urdf, parsed.clone(), text.to_string()) {
        Ok(asset) => {
            exercise_asset(&asset);
            Ok(Verdict::Accepted)
        }
        Err(e) => rejected(e.to_string(), &[file, urdf]),
    }
}

/// A URDF with its sidecar.
fn urdf(file: &Path, context: &Context, input: &[u8]) -> Result<Verdict, String> {
    let text = match utf8(input) {
        Ok(t) => t,
        Err(v) => return Ok(v),
    };
    let parsed = match Asset::parse_urdf(file, text) {
        Ok(p) => p,
        Err(e) => return rejected(e.to_string(), &[file]),
    };
    let Context::Urdf {
        sidecar: Some(sidecar),
    } = context
    else {
        return Ok(Verdict::Rejected("no sidecar".into()));
    };
    match Asset::from_parsed_urdf(file, parsed, sidecar.clone()) {
        Ok(asset) => {
            exercise_asset(&asset);
            Ok(Verdict::Accepted)
        }
        Err(e) => rejected(e.to_string(), &[file, &Asset::sidecar_path(file)]),
    }
}

/// An episode file: its summary, then all of it.
fn mcap(state: &mut State, input: &[u8]) -> Result<Verdict, String> {
    let path = state.scratch.join("input.mcap");
    std::fs::write(&path, input).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    if let Err(e) = crate::dataset::read_summary(&path) {
        return rejected(e.to_string(), &[&path]);
    }
    match crate::dataset::read_episode(&path) {
        Ok(_) => Ok(Verdict::Accepted),
        Err(e) => rejected(e.to_string(), &[&path]),
    }
}
