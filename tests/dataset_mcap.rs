//! Episode MCAP files: written by `knowdemo::dataset`, read back with the Rust `mcap` reader, with
//! `read_episode`, and with the Python `mcap` package; atomic writes under failure.

use std::collections::BTreeMap;
use std::path::Path;

use knowdemo::dataset::sample::{drawer_storage_episode, Closure};
use knowdemo::dataset::{
    read_episode, read_episode_stored_images, read_summary, schema, write_episode,
    write_episode_as, DatasetError, EpisodeWriter, ExecutionLabels, ImageFormat,
};

const FRAMES: usize = 6;

fn dir_names(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn rust_reader_sees_exact_schemas_counts_and_metadata() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("ep.mcap");
    let episode = drawer_storage_episode(FRAMES, Closure::HandleGrasp, 8, 6);
    let summary = write_episode(&path, &episode).unwrap();
    assert_eq!(summary.frames, FRAMES as u64);
    assert_eq!(dir_names(tmp.path()), vec!["ep.mcap".to_owned()]);

    let bytes = std::fs::read(&path).unwrap();
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let mut schemas: BTreeMap<String, (String, String, String)> = BTreeMap::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let channel = &message.channel;
        let s = channel.schema.as_ref().expect("every channel has a schema");
        schemas.insert(
            channel.topic.clone(),
            (
                s.name.clone(),
                s.encoding.clone(),
                channel.message_encoding.clone(),
            ),
        );
        serde_json::from_slice::<serde_json::Value>(&s.data).expect("schema text is JSON");
        let body: serde_json::Value =
            serde_json::from_slice(&message.data).expect("message is JSON");
        let stamp = &body["timestamp"];
        assert_eq!(
            stamp["sec"].as_u64().unwrap() * 1_000_000_000 + stamp["nsec"].as_u64().unwrap(),
            message.log_time
        );
        *counts.entry(channel.topic.clone()).or_default() += 1;
    }
    let expected_schemas: BTreeMap<String, (String, String, String)> = [
        ("/joint_states", "foxglove.JointStates"),
        ("/scene/joint_states", "foxglove.JointStates"),
        ("/tf", "foxglove.FrameTransform"),
        ("/tcp_pose", "foxglove.PoseInFrame"),
        ("/actions", "knowdemo.Action"),
        ("/camera/image", "foxglove.CompressedImage"),
        ("/camera/calibration", "foxglove.CameraCalibration"),
    ]
    .into_iter()
    .map(|(t, s)| {
        (
            t.to_owned(),
            (s.to_owned(), "jsonschema".to_owned(), "json".to_owned()),
        )
    })
    .collect();
    assert_eq!(schemas, expected_schemas);
    let n = FRAMES as u64;
    let objects = 2;
    let expected_counts: BTreeMap<String, u64> = [
        ("/joint_states", n),
        ("/scene/joint_states", n),     // the drawer's joint
        ("/tf", n * (1 + objects) + 1), // TCP + objects per frame, the camera once
        ("/tcp_pose", n),
        ("/actions", n),
        ("/camera/image", n),
        ("/camera/calibration", n),
    ]
    .into_iter()
    .map(|(t, c)| (t.to_owned(), c))
    .collect();
    assert_eq!(counts, expected_counts);
    assert_eq!(summary.message_counts, expected_counts);

    // Metadata records, through the summary's index.
    let mcap_summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut metadata = BTreeMap::new();
    for index in &mcap_summary.metadata_indexes {
        let m = mcap::read::metadata(&bytes, index).unwrap();
        metadata.insert(m.name.clone(), m.metadata);
    }
    let names: Vec<&str> = metadata.keys().map(String::as_str).collect();
    assert_eq!(
        names,
        ["bindings", "episode", "knowledge", "labels", "task"]
    );
    assert_eq!(metadata["task"]["instruction"], episode.task);
    let labels: ExecutionLabels = serde_json::from_str(&metadata["labels"]["json"]).unwrap();
    assert_eq!(labels, episode.labels);
    assert_eq!(metadata["labels"]["mode"], episode.mode().id());
    let knowledge: serde_json::Value =
        serde_json::from_str(&metadata["knowledge"]["json"]).unwrap();
    assert_eq!(knowledge, episode.knowledge);
    let bindings: serde_json::Value = serde_json::from_str(&metadata["bindings"]["json"]).unwrap();
    assert_eq!(bindings, episode.bindings);
    assert_eq!(metadata["episode"]["frames"], FRAMES.to_string());

    // A sample message of each kind has Foxglove's field structure.
    let first_image = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .find(|m| m.channel.topic == schema::TOPIC_IMAGE)
        .unwrap();
    let image: serde_json::Value = serde_json::from_slice(&first_image.data).unwrap();
    assert_eq!(image["format"], "jpeg");
    let data = base64::Engine::decode(
        &base64::engine::general_purpose::STANDARD,
        image["data"].as_str().unwrap(),
    )
    .unwrap();
    assert_eq!(data[..2], [0xFF, 0xD8], "not a JPEG stream");
}

#[test]
fn read_episode_round_trips_frames_within_rounding() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("ep.mcap");
    let episode = drawer_storage_episode(FRAMES, Closure::PanelPush, 4, 3);
    // PNG keeps the images exactly; JPEG (the default) within a few levels.
    write_episode_as(&path, &episode, ImageFormat::Png).unwrap();
    let back = read_episode(&path).unwrap();
    let jpeg_path = tmp.path().join("jpeg.mcap");
    write_episode(&jpeg_path, &episode).unwrap();
    for (a, b) in read_episode(&jpeg_path)
        .unwrap()
        .frames
        .iter()
        .zip(&episode.frames)
    {
        let (a, b) = (a.image.as_ref().unwrap(), b.image.as_ref().unwrap());
        assert_eq!((a.width, a.height), (b.width, b.height));
        let worst = a
            .data
            .iter()
            .zip(&b.data)
            .map(|(x, y)| x.abs_diff(*y))
            .max();
        assert!(worst.unwrap() <= 12, "JPEG differs by {worst:?}");
    }
    assert_eq!(back.task, episode.task);
    assert_eq!(back.labels, episode.labels);
    assert_eq!(back.knowledge, episode.knowledge);
    assert_eq!(back.bindings, episode.bindings);
    assert_eq!(back.camera, episode.camera);
    assert_eq!(back.rate_hz, episode.rate_hz);
    assert_eq!(back.frames.len(), episode.frames.len());
    for (a, b) in back.frames.iter().zip(&episode.frames) {
        assert!((a.time_s - b.time_s).abs() < 1e-9);
        for (x, y) in a.joint_positions_rad.iter().zip(&b.joint_positions_rad) {
            assert!((x - y).abs() < 1e-12);
        }
        assert!((a.gripper_width_m - b.gripper_width_m).abs() < 1e-12);
        assert!(
            (a.world_from_tcp.translation.vector - b.world_from_tcp.translation.vector).norm()
                < 1e-12
        );
        assert!(
            a.world_from_tcp
                .rotation
                .angle_to(&b.world_from_tcp.rotation)
                < 1e-9
        );
        assert_eq!(
            a.world_from_objects.keys().collect::<Vec<_>>(),
            b.world_from_objects.keys().collect::<Vec<_>>()
        );
        // The scene's joints come back exactly (JSON numbers round-trip f64).
        assert_eq!(a.scene_joint_positions, b.scene_joint_positions);
        assert!((a.action.translation_m - b.action.translation_m).norm() < 1e-12);
        assert!((a.action.rotation_vector_rad - b.action.rotation_vector_rad).norm() < 1e-12);
        assert_eq!(a.action.gripper_close, b.action.gripper_close);
        assert_eq!(a.image, b.image);
    }
    // The drawer moves in the sample, and its joint is read back frame by frame.
    let drawer =
        |f: &knowdemo::dataset::Frame| f.scene_joint_positions["drawer_cabinet_1/drawer_joint"];
    assert!(drawer(&back.frames[0]) > drawer(back.frames.last().unwrap()));
    // The gripper command really varies in the sample (closed in the middle third).
    assert!(back.frames.iter().any(|f| f.action.gripper_close));
    assert!(back.frames.iter().any(|f| !f.action.gripper_close));
}

#[test]
fn invalid_frame_mid_way_leaves_neither_final_nor_partial_file() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("ep.mcap");
    let episode = drawer_storage_episode(FRAMES, Closure::HandleGrasp, 8, 6);
    let mut writer = EpisodeWriter::create(&path, episode.header()).unwrap();
    for frame in &episode.frames[..3] {
        writer.write_frame(frame).unwrap();
    }
    // The partial file exists while writing; the final name does not.
    assert_eq!(dir_names(tmp.path()), vec![".ep.mcap.partial".to_owned()]);
    let mut broken = episode.frames[3].clone();
    if let Some(image) = broken.image.as_mut() {
        image.data.truncate(10); // the injected error: a truncated image
    }
    let err = writer.write_frame(&broken).unwrap_err();
    match &err {
        DatasetError::InvalidEpisode { issues, .. } => {
            assert_eq!(issues.len(), 1, "{issues:?}");
            assert_eq!(issues[0].path, "frames[3].image.data");
        }
        other => panic!("unexpected error {other}"),
    }
    assert!(dir_names(tmp.path()).is_empty());
    // The writer is poisoned: later frames and finish fail, and still nothing appears.
    assert!(matches!(
        writer.write_frame(&episode.frames[4]),
        Err(DatasetError::WriterFailed { .. })
    ));
    assert!(matches!(
        writer.finish(),
        Err(DatasetError::WriterFailed { .. })
    ));
    assert!(dir_names(tmp.path()).is_empty());
}

#[test]
fn dropped_unfinished_writer_and_failed_rewrite_keep_the_old_file() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("ep.mcap");
    let good = drawer_storage_episode(FRAMES, Closure::HandleGrasp, 4, 3);
    write_episode(&path, &good).unwrap();
    let before = std::fs::read(&path).unwrap();

    // Dropped half way (e.g. a panic or an early return in the caller).
    {
        let mut writer = EpisodeWriter::create(&path, good.header()).unwrap();
        writer.write_frame(&good.frames[0]).unwrap();
    }
    assert_eq!(dir_names(tmp.path()), vec!["ep.mcap".to_owned()]);
    assert_eq!(std::fs::read(&path).unwrap(), before);

    // A whole-episode write with several problems reports them all and touches nothing.
    let mut bad = good.clone();
    bad.task = " ".into();
    bad.frames[2].time_s = bad.frames[1].time_s;
    bad.frames[4].joint_positions_rad[0] = f64::NAN;
    let err = write_episode(&path, &bad).unwrap_err();
    let DatasetError::InvalidEpisode { issues, .. } = &err else {
        panic!("unexpected error {err}")
    };
    let paths: Vec<&str> = issues.iter().map(|i| i.path.as_str()).collect();
    assert_eq!(
        paths,
        ["task", "frames[2].time_s", "frames[4].joint_positions_rad"]
    );
    assert_eq!(dir_names(tmp.path()), vec!["ep.mcap".to_owned()]);
    assert_eq!(std::fs::read(&path).unwrap(), before);
}

#[test]
fn header_and_empty_episode_are_rejected_before_anything_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("ep.mcap");
    let mut episode = drawer_storage_episode(FRAMES, Closure::HandleGrasp, 4, 3);
    episode.rate_hz = 0.0;
    episode.labels.subtasks[1].subtask = "open".into();
    let Err(err) = EpisodeWriter::create(&path, episode.header()) else {
        panic!("header accepted")
    };
    let DatasetError::InvalidEpisode { issues, .. } = &err else {
        panic!("unexpected error {err}")
    };
    let paths: Vec<&str> = issues.iter().map(|i| i.path.as_str()).collect();
    assert_eq!(paths, ["rate_hz", "labels.subtasks[1].subtask"]);
    assert!(dir_names(tmp.path()).is_empty());

    let episode = drawer_storage_episode(FRAMES, Closure::HandleGrasp, 4, 3);
    let writer = EpisodeWriter::create(&path, episode.header()).unwrap();
    assert!(matches!(
        writer.finish(),
        Err(DatasetError::InvalidEpisode { .. })
    ));
    assert!(dir_names(tmp.path()).is_empty());
}

#[test]
fn summary_reader_rejects_a_file_that_is_not_an_episode() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("junk.mcap");
    std::fs::write(
        &path,
        b"not an mcap file at all, just some bytes long enough",
    )
    .unwrap();
    let err = read_summary(&path).unwrap_err();
    assert!(matches!(err, DatasetError::Mcap { .. }), "{err}");
    assert!(err.to_string().contains("junk.mcap"));
}

#[test]
fn python_mcap_package_reads_the_rust_written_file() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let python = root.join(".venv/bin/python");
    assert!(
        python.exists(),
        "the project venv is missing at {}",
        python.display()
    );
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("ep.mcap");
    let episode = drawer_storage_episode(FRAMES, Closure::PanelPush, 8, 6);
    write_episode(&path, &episode).unwrap();
    let output = std::process::Command::new(&python)
        .arg(root.join("python_bridge/tests/test_mcap_read.py"))
        .arg(&path)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "python failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let report: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(report["frames"], FRAMES as u64);
    assert_eq!(report["mode"], episode.mode().id());
    assert_eq!(
        report["subtasks"],
        serde_json::json!(["open", "insert", "close"])
    );
    assert_eq!(report["counts"]["/tf"], (FRAMES * 3 + 1) as u64);
}

#[test]
fn scene_camera_becomes_the_calibration() {
    let camera = knowdemo::scene::Camera {
        name: "task_camera".into(),
        width: 320,
        height: 240,
        fx: 300.0,
        fy: 301.0,
        cx: 160.5,
        cy: 119.5,
        world_from_camera: nalgebra::Isometry3::translation(1.0, 0.0, 0.5),
        background: None,
    };
    let calibration = knowdemo::dataset::CameraCalibration::from_scene_camera(&camera);
    assert_eq!(calibration.frame_id, "task_camera");
    assert_eq!(
        (calibration.intrinsics.width, calibration.intrinsics.height),
        (320, 240)
    );
    assert_eq!(
        (calibration.intrinsics.fy, calibration.intrinsics.cx),
        (301.0, 160.5)
    );
    assert_eq!(calibration.world_from_camera, camera.world_from_camera);
}

#[test]
fn actions_compose_to_the_next_pose() {
    let episode = drawer_storage_episode(12, Closure::HandleGrasp, 0, 0);
    let poses: Vec<_> = episode.frames.iter().map(|f| f.world_from_tcp).collect();
    let gripper: Vec<bool> = (0..poses.len()).map(|k| k % 3 == 0).collect();
    let actions = knowdemo::dataset::actions_from_poses(&poses, &gripper);
    assert_eq!(actions.len(), poses.len());
    for (k, pair) in poses.windows(2).enumerate() {
        let (a, b) = (&pair[0], &pair[1]);
        let action = &actions[k];
        let moved = a.translation.vector + action.translation_m;
        assert!((moved - b.translation.vector).norm() < 1e-12);
        let turned =
            nalgebra::UnitQuaternion::from_scaled_axis(action.rotation_vector_rad) * a.rotation;
        assert!(turned.angle_to(&b.rotation) < 1e-9, "frame {k}");
        assert!(
            action.rotation_vector_rad.norm() > 0.0,
            "the sample rotates every frame"
        );
        assert_eq!(action.gripper_close, gripper[k]);
    }
    let last = actions.last().unwrap();
    assert_eq!(last.translation_m.norm(), 0.0);
    assert_eq!(last.rotation_vector_rad.norm(), 0.0);
    // Without images the episode still writes; no image or calibration messages.
    let tmp = tempfile::tempdir().unwrap();
    let summary = write_episode(&tmp.path().join("e.mcap"), &episode).unwrap();
    assert_eq!(summary.message_counts["/camera/image"], 0);
    assert_eq!(summary.message_counts["/camera/calibration"], 0);
    assert_eq!(summary.message_counts["/actions"], 12);
}

/// Foxglove's field sets (from its published JSON schemas); every message's keys must equal its schema's
/// properties, and the Foxglove ones must equal these.
#[test]
fn messages_carry_exactly_their_schema_fields() {
    let foxglove: BTreeMap<&str, Vec<&str>> = [
        (
            "foxglove.FrameTransform",
            vec![
                "child_frame_id",
                "parent_frame_id",
                "rotation",
                "timestamp",
                "translation",
            ],
        ),
        (
            "foxglove.PoseInFrame",
            vec!["frame_id", "pose", "timestamp"],
        ),
        (
            "foxglove.CompressedImage",
            vec!["data", "format", "frame_id", "timestamp"],
        ),
        (
            "foxglove.CameraCalibration",
            vec![
                "D",
                "K",
                "P",
                "R",
                "distortion_model",
                "frame_id",
                "height",
                "timestamp",
                "width",
            ],
        ),
    ]
    .into_iter()
    .collect();
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("ep.mcap");
    write_episode(&path, &drawer_storage_episode(3, Closure::PanelPush, 4, 3)).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let keys = |v: &serde_json::Value| -> Vec<String> {
        let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
        k.sort();
        k
    };
    let mut seen = std::collections::BTreeSet::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let s = message.channel.schema.as_ref().unwrap();
        let text: serde_json::Value = serde_json::from_slice(&s.data).unwrap();
        assert_eq!(text["title"], s.name.as_str());
        let properties = keys(&text["properties"]);
        let body: serde_json::Value = serde_json::from_slice(&message.data).unwrap();
        assert_eq!(keys(&body), properties, "{}", s.name);
        if let Some(expected) = foxglove.get(s.name.as_str()) {
            assert_eq!(&properties, expected, "{}", s.name);
        }
        seen.insert(s.name.clone());
    }
    assert_eq!(seen.len(), 6);
}

#[test]
fn stored_images_are_the_encoded_frames_of_read_episode() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("ep.mcap");
    let episode = drawer_storage_episode(FRAMES, Closure::PanelPush, 4, 3);
    write_episode_as(&path, &episode, ImageFormat::Png).unwrap();
    let full = read_episode(&path).unwrap();
    let (streams, images) = read_episode_stored_images(&path).unwrap();
    assert_eq!(images.len(), FRAMES);
    assert!(streams.frames.iter().all(|f| f.image.is_none()));
    for (k, image) in images.iter().enumerate() {
        assert_eq!((image.frame, image.format.as_str()), (k, "png"));
        let decoded =
            knowdemo::dataset::mcap_file::image_codec::decode(&image.data, "png").unwrap();
        assert_eq!(Some(&decoded), full.frames[k].image.as_ref());
    }
    let mut without = full.clone();
    without.frames.iter_mut().for_each(|f| f.image = None);
    assert_eq!(
        streams, without,
        "everything else reads as read_episode reads it"
    );
}

/// The `episode` metadata record of an episode file.
fn episode_metadata(path: &Path) -> BTreeMap<String, String> {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    summary
        .metadata_indexes
        .iter()
        .map(|index| mcap::read::metadata(&bytes, index).unwrap())
        .find(|m| m.name == "episode")
        .unwrap()
        .metadata
}

#[test]
fn an_episode_of_the_fixed_camera_keeps_the_first_format() {
    // Without a wrist camera the file is the first format's, topic for topic (the bytes of a
    // `generate --cameras front` episode are those of the writer before the wrist camera): readers of
    // one-camera datasets read it, and this reader reads one-camera datasets.
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("ep.mcap");
    let episode = drawer_storage_episode(FRAMES, Closure::HandleGrasp, 8, 6);
    assert!(episode.wrist_camera.is_none());
    write_episode(&path, &episode).unwrap();
    let metadata = episode_metadata(&path);
    assert_eq!(metadata["format"], "knowdemo.episode/1");
    assert!(!metadata.contains_key("wrist_camera"));
    let summary = read_summary(&path).unwrap();
    assert!(summary
        .message_counts
        .keys()
        .all(|t| !t.starts_with("/wrist")));
    let back = read_episode(&path).unwrap();
    assert!(back.wrist_camera.is_none());
    assert!(back.frames.iter().all(|f| f.wrist_image.is_none()));
    assert_eq!(
        knowdemo::dataset::cameras::recorded(&summary),
        vec!["front"]
    );
    // A dataset record (JSON) of before the wrist camera, without its fields, still deserialises.
    let mut value = serde_json::to_value(&back).unwrap();
    assert!(value.get("wrist_camera").is_none());
    assert!(value["frames"][0].get("wrist_image").is_none());
    value.as_object_mut().unwrap().remove("wrist_camera");
    let again: knowdemo::dataset::Episode = serde_json::from_value(value).unwrap();
    assert_eq!(again, back);
}

#[test]
fn the_wrist_camera_round_trips_with_its_own_topics() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("ep.mcap");
    let episode = knowdemo::dataset::sample::with_wrist_camera(drawer_storage_episode(
        FRAMES,
        Closure::HandleGrasp,
        8,
        6,
    ));
    let wrist = episode.wrist_camera.clone().unwrap();
    assert_eq!((wrist.intrinsics.width, wrist.intrinsics.height), (8, 8));
    write_episode_as(&path, &episode, ImageFormat::Png).unwrap();
    let metadata = episode_metadata(&path);
    assert_eq!(metadata["format"], "knowdemo.episode/2");
    let stored: knowdemo::dataset::WristCamera =
        serde_json::from_str(&metadata["wrist_camera"]).unwrap();
    assert_eq!(stored, wrist);
    let summary = read_summary(&path).unwrap();
    let n = FRAMES as u64;
    for topic in [
        schema::TOPIC_IMAGE,
        schema::TOPIC_WRIST_IMAGE,
        schema::TOPIC_WRIST_CALIBRATION,
    ] {
        assert_eq!(summary.message_counts.get(topic), Some(&n), "{topic}");
    }
    assert_eq!(
        summary
            .schemas
            .get(schema::TOPIC_WRIST_IMAGE)
            .map(String::as_str),
        Some(schema::COMPRESSED_IMAGE)
    );
    // /tf: the TCP, the wrist camera and two objects per frame, the fixed camera once.
    assert_eq!(
        summary.message_counts.get(schema::TOPIC_TF),
        Some(&(4 * n + 1))
    );
    assert_eq!(
        knowdemo::dataset::cameras::recorded(&summary),
        vec!["front", "wrist"]
    );
    let back = read_episode(&path).unwrap();
    assert_eq!(back.wrist_camera, episode.wrist_camera);
    for (a, b) in back.frames.iter().zip(&episode.frames) {
        assert_eq!(a.wrist_image, b.wrist_image);
        assert_eq!(a.image, b.image);
        assert_eq!(
            a.world_from_objects.keys().collect::<Vec<_>>(),
            b.world_from_objects.keys().collect::<Vec<_>>()
        );
    }
    let (_, images) = knowdemo::dataset::read_episode_stored_camera_images(&path).unwrap();
    assert_eq!(images.front.len(), FRAMES);
    assert_eq!(images.wrist.len(), FRAMES);
    assert_ne!(images.front[0].data, images.wrist[0].data);
    // The front-only reader is unchanged: the fixed camera's images.
    let (_, front) = read_episode_stored_images(&path).unwrap();
    assert_eq!(front, images.front);
}

#[test]
fn wrist_camera_mistakes_are_named_and_nothing_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("ep.mcap");
    let base = drawer_storage_episode(FRAMES, Closure::HandleGrasp, 8, 6);
    // a wrist image in an episode without a wrist camera
    let mut stray = knowdemo::dataset::sample::with_wrist_camera(base.clone());
    stray.wrist_camera = None;
    // a wrist camera named like the fixed camera, and an image of the wrong size
    let mut named = knowdemo::dataset::sample::with_wrist_camera(base);
    named.wrist_camera.as_mut().unwrap().frame_id = named.camera.frame_id.clone();
    named.frames[2].wrist_image.as_mut().unwrap().width = 5;
    for (episode, needles) in [
        (
            stray,
            vec!["frames[0].wrist_image: a wrist image in an episode without a wrist camera"],
        ),
        (
            named,
            vec![
                "wrist_camera.frame_id",
                "frames[2].wrist_image: 5x8 does not match the camera's 8x8",
            ],
        ),
    ] {
        let Err(DatasetError::InvalidEpisode { issues, .. }) = write_episode(&path, &episode)
        else {
            panic!("accepted");
        };
        let text: Vec<String> = issues.iter().map(ToString::to_string).collect();
        for needle in needles {
            assert!(
                text.iter().any(|t| t.contains(needle)),
                "{needle}: {text:?}"
            );
        }
        assert!(dir_names(tmp.path()).is_empty());
    }
}
