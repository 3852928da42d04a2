//! The seed files of each reader: the bundled task folders and assets (`models/tasks/*/`, `models/assets/`)
//! and the test files (`tests/data/`); for MCAP, episodes written here by the episode writer (JPEG and PNG
//! images, zstd chunks, and one copy with uncompressed chunks whose records the mutator can reach).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::{FuzzError, Reader};
use crate::dataset::sample::{drawer_storage_episode, with_wrist_camera, Closure};
use crate::dataset::{write_episode_as, ImageFormat};

/// Every file under `dir` (sorted, recursively; symlinks not followed) for which `keep` holds.
fn walk(dir: &Path, keep: &dyn Fn(&Path) -> bool, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    paths.sort();
    for p in paths {
        let Ok(meta) = std::fs::symlink_metadata(&p) else {
            continue;
        };
        if meta.is_dir() {
            walk(&p, keep, out);
        } else if meta.is_file() && keep(&p) {
            out.push(p);
        }
    }
}

fn name_of(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

fn parent_name(p: &Path) -> String {
    p.parent().map(name_of).unwrap_or_default()
}

/// The seed files of `reader` under `root` (MCAP seeds are written into `scratch`).
///
/// Errors: the MCAP seeds cannot be written.
pub(crate) fn seed_files(
    reader: Reader,
    root: &Path,
    scratch: &Path,
) -> Result<Vec<PathBuf>, FuzzError> {
    let keep: Box<dyn Fn(&Path) -> bool> = match reader {
        Reader::Knowledge => Box::new(|p| name_of(p) == "knowledge.json"),
        Reader::Track => Box::new(|p| parent_name(p) == "motion" && name_of(p).ends_with(".json")),
        Reader::Scene => Box::new(|p| {
            name_of(p) == "scene.json"
                || (parent_name(p) == "scenes" && name_of(p).ends_with(".json"))
        }),
        Reader::Sidecar => Box::new(|p| name_of(p).ends_with(".parts.json")),
        Reader::Urdf => Box::new(|p| name_of(p).ends_with(".urdf")),
        Reader::Mcap => return mcap_seeds(scratch),
    };
    let dirs: &[&str] = match reader {
        Reader::Knowledge | Reader::Track | Reader::Scene => &["models/tasks", "tests/data"],
        _ => &["models/assets", "tests/data/assets"],
    };
    let mut out = Vec::new();
    for d in dirs {
        walk(&root.join(d), &keep, &mut out);
    }
    Ok(out)
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> FuzzError + '_ {
    move |source| FuzzError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Small synthetic Drawer Storage episodes, written by the episode writer: of the fixed camera (the first
/// format, JPEG and PNG, and uncompressed) and with the wrist camera too (the second format's topics and
/// metadata).
fn mcap_seeds(scratch: &Path) -> Result<Vec<PathBuf>, FuzzError> {
    std::fs::create_dir_all(scratch).map_err(io(scratch))?;
    let mut out = Vec::new();
    for (name, frames, closure, (w, h), format) in [
        (
            "handle_jpeg.mcap",
            4,
            Closure::HandleGrasp,
            (8, 6),
            ImageFormat::Jpeg,
        ),
        (
            "panel_png.mcap",
            3,
            Closure::PanelPush,
            (4, 4),
            ImageFormat::Png,
        ),
    ] {
        let path = scratch.join(name);
        let episode = drawer_storage_episode(frames, closure, w, h);
        write_episode_as(&path, &episode, format)
            .map_err(|e| FuzzError::Seed(format!("{}: {e}", path.display())))?;
        out.push(path);
    }
    let path = scratch.join("wrist_png.mcap");
    let episode = with_wrist_camera(drawer_storage_episode(3, Closure::PanelPush, 4, 4));
    write_episode_as(&path, &episode, ImageFormat::Png)
        .map_err(|e| FuzzError::Seed(format!("{}: {e}", path.display())))?;
    out.push(path);
    let first = out.first().cloned().unwrap_or_default();
    let bytes = std::fs::read(&first).map_err(io(&first))?;
    let plain =
        uncompressed(&bytes).map_err(|e| FuzzError::Seed(format!("{}: {e}", first.display())))?;
    let path = scratch.join("handle_uncompressed.mcap");
    std::fs::write(&path, plain).map_err(io(&path))?;
    out.push(path);
    Ok(out)
}

/// The same episode with uncompressed chunks (the records inside are then in plain sight) and an
/// attachment.
fn uncompressed(bytes: &[u8]) -> Result<Vec<u8>, mcap::McapError> {
    use mcap::records::Record;
    let mut writer = mcap::WriteOptions::new()
        .compression(None)
        .profile("")
        .create(std::io::Cursor::new(Vec::new()))?;
    let mut schemas: BTreeMap<u16, u16> = BTreeMap::new();
    let mut channels: BTreeMap<u16, u16> = BTreeMap::new();
    for record in mcap::read::ChunkFlattener::new(bytes)? {
        match record? {
            Record::Schema { header, data } => {
                let id = writer.add_schema(&header.name, &header.encoding, &data)?;
                schemas.insert(header.id, id);
            }
            Record::Channel(c) => {
                let schema = schemas.get(&c.schema_id).copied().unwrap_or(0);
                let id = writer.add_channel(schema, &c.topic, &c.message_encoding, &c.metadata)?;
                channels.insert(c.id, id);
            }
            Record::Message { header, data } => {
                let Some(&channel_id) = channels.get(&header.channel_id) else {
                    continue;
                };
                let header = mcap::records::MessageHeader {
                    channel_id,
                    ..header
                };
                writer.write_to_known_channel(&header, &data)?;
            }
            Record::Metadata(m) => writer.write_metadata(&m)?,
            _ => {}
        }
    }
    // An attachment, so that the attachment records and their index are read too.
    writer.attach(&mcap::Attachment {
        log_time: 1,
        create_time: 2,
        name: "knowledge.json".into(),
        media_type: "application/json".into(),
        data: std::borrow::Cow::Borrowed(br#"{"task": "drawer_storage"}"#),
    })?;
    writer.finish()?;
    Ok(writer.into_inner().into_inner())
}
