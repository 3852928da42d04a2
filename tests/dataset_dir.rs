//! Dataset directories: adding episodes, the index as a cache, stray partial files, and the
//! `knowdemo dataset ls/select` commands on two episodes with different execution modes.

use std::path::Path;
use std::process::Command;

use knowdemo::dataset::sample::{drawer_storage_episode, drawer_storage_labels, Closure};
use knowdemo::dataset::{list_episodes, select_by_mode, DatasetError, DatasetWriter, EpisodeEntry};

fn two_mode_dataset(dir: &Path) -> Vec<EpisodeEntry> {
    let mut writer = DatasetWriter::open(dir).unwrap();
    writer
        .add(&drawer_storage_episode(5, Closure::HandleGrasp, 4, 3))
        .unwrap();
    writer
        .add(&drawer_storage_episode(7, Closure::PanelPush, 4, 3))
        .unwrap();
    writer.entries().to_vec()
}

fn knowdemo(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_knowdemo"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn modes_differ_and_are_stable_ids() {
    let handle = drawer_storage_labels(Closure::HandleGrasp).mode();
    let push = drawer_storage_labels(Closure::PanelPush).mode();
    assert_ne!(handle, push);
    assert_eq!(handle.subtask_order, push.subtask_order);
    assert_eq!(
        push.id(),
        "close:front_panel:surface_push,insert:body:grasp_transport:body,\
         open:handle:grasped_articulation:handle|open>insert>close"
    );
    // Reordering the subtasks changes the order, not the contact strategy.
    let mut reordered = drawer_storage_labels(Closure::PanelPush);
    reordered.subtasks.swap(0, 1);
    assert_eq!(reordered.mode().contact_strategy, push.contact_strategy);
    assert_ne!(reordered.mode().id(), push.id());
    // Target entities are not part of the mode.
    let mut other_target = drawer_storage_labels(Closure::PanelPush);
    other_target.subtasks[1].target_entities = vec!["banana_2".into()];
    assert_eq!(other_target.mode(), push);
}

#[test]
fn writer_numbers_episodes_and_index_is_a_rebuildable_cache() {
    let tmp = tempfile::tempdir().unwrap();
    let entries = two_mode_dataset(tmp.path());
    let files: Vec<&str> = entries.iter().map(|e| e.file.as_str()).collect();
    assert_eq!(
        files,
        [
            "episodes/episode_000000.mcap",
            "episodes/episode_000001.mcap"
        ]
    );
    assert_eq!(entries[0].frames, 5);
    assert_eq!(entries[1].frames, 7);
    assert!((entries[1].duration_s - 0.6).abs() < 1e-9);
    let index = std::fs::read_to_string(tmp.path().join("index.jsonl")).unwrap();
    assert_eq!(index.lines().count(), 2);

    assert_eq!(list_episodes(tmp.path()).unwrap(), entries);
    // Without the index, and with a damaged one, the listing is rebuilt from the files.
    std::fs::remove_file(tmp.path().join("index.jsonl")).unwrap();
    assert_eq!(list_episodes(tmp.path()).unwrap(), entries);
    std::fs::write(tmp.path().join("index.jsonl"), "{not json\n").unwrap();
    assert_eq!(list_episodes(tmp.path()).unwrap(), entries);
    // A stale entry (wrong size) is not trusted.
    let mut stale = entries[0].clone();
    stale.mode = "bogus|x".into();
    stale.size_bytes += 1;
    std::fs::write(
        tmp.path().join("index.jsonl"),
        serde_json::to_string(&stale).unwrap() + "\n",
    )
    .unwrap();
    assert_eq!(list_episodes(tmp.path()).unwrap(), entries);

    let selected = select_by_mode(&entries, &entries[1].mode);
    assert_eq!(selected, vec![&entries[1]]);

    // Reopening continues the numbering.
    let mut writer = DatasetWriter::open(tmp.path()).unwrap();
    let third = writer
        .add(&drawer_storage_episode(3, Closure::PanelPush, 0, 0))
        .unwrap();
    assert_eq!(third.file, "episodes/episode_000002.mcap");
    assert_eq!(select_by_mode(writer.entries(), &entries[1].mode).len(), 2);
}

#[test]
fn stray_partials_are_ignored_by_readers_and_cleaned_by_the_next_writer() {
    let tmp = tempfile::tempdir().unwrap();
    let entries = two_mode_dataset(tmp.path());
    let stray = tmp.path().join("episodes/.episode_000002.mcap.partial");
    std::fs::write(&stray, b"half an episode").unwrap();
    assert_eq!(list_episodes(tmp.path()).unwrap(), entries);
    DatasetWriter::open(tmp.path()).unwrap();
    assert!(!stray.exists());
}

#[test]
fn corrupt_episode_files_are_all_reported() {
    let tmp = tempfile::tempdir().unwrap();
    two_mode_dataset(tmp.path());
    std::fs::write(tmp.path().join("episodes/bad_a.mcap"), b"garbage").unwrap();
    std::fs::write(tmp.path().join("episodes/bad_b.mcap"), b"more garbage").unwrap();
    let err = list_episodes(tmp.path()).unwrap_err();
    let DatasetError::Unreadable { errors, .. } = &err else {
        panic!("unexpected error {err}")
    };
    assert_eq!(errors.len(), 2);
    let text = err.to_string();
    assert!(
        text.contains("bad_a.mcap") && text.contains("bad_b.mcap"),
        "{text}"
    );
}

#[test]
fn cli_ls_and_select_on_two_modes() {
    let tmp = tempfile::tempdir().unwrap();
    let entries = two_mode_dataset(tmp.path());
    let dir = tmp.path().to_str().unwrap();

    let ls = knowdemo(&["dataset", "ls", dir]);
    assert!(
        ls.status.success(),
        "{}",
        String::from_utf8_lossy(&ls.stderr)
    );
    let text = String::from_utf8(ls.stdout).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert!(lines[0].starts_with("episode"), "{text}");
    assert!(
        lines[1].starts_with("episodes/episode_000000.mcap") && lines[1].contains(&entries[0].mode)
    );
    assert!(
        lines[2].starts_with("episodes/episode_000001.mcap") && lines[2].contains(&entries[1].mode)
    );
    assert!(
        lines[2].contains("close(drawer_cabinet_1: front_panel surface_push)"),
        "{}",
        lines[2]
    );
    assert!(text.contains("2 episode(s), 2 execution mode(s)"), "{text}");

    let select = knowdemo(&["dataset", "select", dir, "--mode", &entries[1].mode]);
    assert!(select.status.success());
    let expected = format!("{}\n", tmp.path().join(&entries[1].file).display());
    assert_eq!(String::from_utf8(select.stdout).unwrap(), expected);

    let out = tmp.path().join("selected.txt");
    let select = knowdemo(&[
        "dataset",
        "select",
        dir,
        "--mode",
        &entries[0].mode,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(select.status.success());
    assert!(select.stdout.is_empty());
    assert_eq!(
        std::fs::read_to_string(&out).unwrap(),
        format!("{}\n", tmp.path().join(&entries[0].file).display())
    );

    let unknown = knowdemo(&["dataset", "select", dir, "--mode", "nope|x"]);
    assert_eq!(unknown.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&unknown.stderr);
    assert!(
        stderr.contains("nope|x") && stderr.contains(&entries[0].mode),
        "{stderr}"
    );

    let missing = knowdemo(&["dataset", "ls", tmp.path().join("absent").to_str().unwrap()]);
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("absent"));
}

#[test]
fn a_metadata_index_claiming_a_tebibyte_is_an_error_not_an_allocation() {
    let tmp = tempfile::tempdir().unwrap();
    let entries = two_mode_dataset(tmp.path());
    let file = tmp.path().join(&entries[0].file);
    let mut bytes = std::fs::read(&file).unwrap();
    let u64_at = |b: &[u8], i: usize| u64::from_le_bytes(b[i..i + 8].try_into().unwrap());
    // Footer: opcode, length, summary_start, summary_offset_start, summary_crc; then the magic.
    let footer = bytes.len() - 8 - 29;
    assert_eq!(bytes[footer], 0x02);
    let mut at = u64_at(&bytes, footer + 9) as usize;
    bytes[footer + 25..footer + 29].copy_from_slice(&[0; 4]);
    let mut patched = 0;
    while bytes[at] != 0x02 {
        if bytes[at] == 0x0d {
            bytes[at + 17..at + 25].copy_from_slice(&(1u64 << 40).to_le_bytes());
            patched += 1;
        }
        at += 9 + u64_at(&bytes, at + 1) as usize;
    }
    assert!(patched > 0);
    std::fs::write(&file, &bytes).unwrap();
    // `dataset ls` answers from the index; the reader itself must refuse the claim.
    let err = knowdemo::dataset::read_summary(&file)
        .unwrap_err()
        .to_string();
    assert!(err.contains(&entries[0].file), "{err}");
    assert!(err.contains("claims 1099511627776 bytes"), "{err}");
    assert!(err.contains("past the end of the"), "{err}");
}
