//! A scene camera's `background` photo and physics-only entities in the scene format, and `--background`:
//! a bad file, a photo of another size than the camera's image or a field of the wrong type is a clear error
//! naming the scene file (or the flag) and the field, exit code 2, with nothing written.

use std::path::{Path, PathBuf};
use std::process::Command;

use knowdemo::scene::SceneIndex;
use serde_json::Value;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// tests/data/scenes/user_asset.json (a 320x240 camera) with its paths made absolute, changed by `edit`,
/// written as DIR/scene.json.
fn scene_with(dir: &Path, edit: impl FnOnce(&mut Value)) -> PathBuf {
    let data = root().join("tests/data/scenes");
    let text = std::fs::read_to_string(data.join("user_asset.json")).unwrap();
    let mut v: Value = serde_json::from_str(&text).unwrap();
    let abs = |p: &Value| {
        Value::from(
            data.join(p.as_str().unwrap())
                .to_string_lossy()
                .into_owned(),
        )
    };
    v["robot"]["urdf"] = abs(&v["robot"]["urdf"]);
    for e in v["entities"].as_array_mut().unwrap() {
        e["asset"] = abs(&e["asset"]);
    }
    edit(&mut v);
    let file = dir.join("scene.json");
    std::fs::write(&file, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    file
}

/// An 8-bit RGB PNG of `width` x `height` at `path`.
fn write_png(path: &Path, width: u32, height: u32) {
    let file = std::fs::File::create(path).unwrap();
    let mut encoder = png::Encoder::new(file, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().unwrap();
    let data: Vec<u8> = (0..width * height * 3).map(|i| (i % 251) as u8).collect();
    writer.write_image_data(&data).unwrap();
}

fn knowdemo(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_knowdemo"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn assert_bad(file: &Path, field: &str, words: &str) {
    let (code, stdout, stderr) = knowdemo(&["scene", file.to_str().unwrap()]);
    assert_eq!(code, 2, "stderr {stderr}");
    assert!(
        stdout.is_empty(),
        "nothing half-written on stdout: {stdout}"
    );
    assert!(
        stderr.contains(&format!("{}:", file.display())),
        "names the file: {stderr}"
    );
    assert!(stderr.contains(field), "names the field {field}: {stderr}");
    assert!(stderr.contains(words), "says {words:?}: {stderr}");
}

#[test]
fn a_background_of_the_camera_size_loads_and_crosses_to_the_bridge() {
    let dir = tempfile::tempdir().unwrap();
    write_png(&dir.path().join("photo.png"), 320, 240);
    let file = scene_with(dir.path(), |v| {
        v["camera"]["background"] = "photo.png".into();
        v["entities"][0]["physics_only"] = true.into();
    });
    let index = SceneIndex::load(&file).unwrap();
    let b = index.camera.background.as_ref().unwrap();
    assert_eq!(
        b.path,
        std::fs::canonicalize(dir.path().join("photo.png")).unwrap()
    );
    assert_eq!((b.width, b.height, b.fx, b.cx), (320, 240, 210.0, 160.0));
    let camera = index.camera.to_json();
    assert_eq!(
        camera["background"]["path"],
        b.path.to_string_lossy().as_ref()
    );
    assert_eq!(camera["background"]["height"], 240);
    let physics_only: Vec<&str> = index
        .entities()
        .iter()
        .filter(|e| e.physics_only)
        .map(|e| e.id.as_str())
        .collect();
    assert_eq!(physics_only, ["table"]);
    let sent = serde_json::to_value(knowdemo::backend::scene::bridge_scene(&index)).unwrap();
    assert_eq!(sent["entities"][0]["physics_only"], true);
    assert!(
        sent["entities"][1].get("physics_only").is_none(),
        "a drawn entity sends what it always sent"
    );
    let (code, stdout, stderr) = knowdemo(&["scene", file.to_str().unwrap()]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains(&format!("  background {}", b.path.display())),
        "{stdout}"
    );
    assert!(
        stdout.contains("table [table] fixed, physics only asset"),
        "{stdout}"
    );
}

#[test]
fn a_camera_without_a_background_sends_no_background_key() {
    let dir = tempfile::tempdir().unwrap();
    let index = SceneIndex::load(&scene_with(dir.path(), |_| {})).unwrap();
    assert!(index.camera.background.is_none());
    assert!(index.camera.to_json().get("background").is_none());
}

#[test]
fn a_missing_background_file_is_exit_2_at_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let file = scene_with(dir.path(), |v| {
        v["camera"]["background"] = "nowhere.png".into()
    });
    assert_bad(&file, "camera.background", "nowhere.png");
    assert_bad(&file, "camera.background", "No such file");
}

#[test]
fn a_background_of_another_size_is_exit_2_naming_both_sizes() {
    let dir = tempfile::tempdir().unwrap();
    write_png(&dir.path().join("small.png"), 32, 24);
    let file = scene_with(dir.path(), |v| {
        v["camera"]["background"] = "small.png".into()
    });
    assert_bad(
        &file,
        "camera.background",
        "small.png is 32x24 pixels; the camera's image is 320x240",
    );
}

#[test]
fn a_jpeg_of_another_size_and_a_huge_declared_png_are_refused_by_their_headers() {
    let dir = tempfile::tempdir().unwrap();
    let rgb = vec![90u8; 40 * 30 * 3];
    jpeg_encoder::Encoder::new_file(dir.path().join("small.jpg"), 90)
        .unwrap()
        .encode(&rgb, 40, 30, jpeg_encoder::ColorType::Rgb)
        .unwrap();
    let file = scene_with(dir.path(), |v| {
        v["camera"]["background"] = "small.jpg".into()
    });
    assert_bad(
        &file,
        "camera.background",
        "small.jpg is 40x30 pixels; the camera's image is 320x240",
    );
    // a PNG whose header declares 100000 x 100000 pixels and holds none: refused before any allocation
    let mut header = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut header, 100_000, 100_000);
        encoder.set_color(png::ColorType::Rgb);
        let mut writer = encoder.write_header().unwrap();
        // one IDAT chunk holding an empty zlib stream, so that the header reads and the pixels are absent
        writer
            .write_chunk(
                png::chunk::IDAT,
                &[0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01],
            )
            .unwrap();
        drop(writer);
    }
    std::fs::write(dir.path().join("huge.png"), &header).unwrap();
    let file = scene_with(dir.path(), |v| {
        v["camera"]["background"] = "huge.png".into()
    });
    assert_bad(&file, "camera.background", "is 100000x100000 pixels");
}

#[test]
fn a_background_that_is_a_device_is_exit_2_and_never_read() {
    let dir = tempfile::tempdir().unwrap();
    let file = scene_with(dir.path(), |v| {
        v["camera"]["background"] = "/dev/zero".into()
    });
    assert_bad(&file, "camera.background", "/dev/zero: not a regular file");
}

#[test]
fn a_background_that_is_no_image_is_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("notes.png"), "not an image").unwrap();
    std::fs::write(dir.path().join("cut.png"), b"\x89PNG\r\n\x1a\n\0\0").unwrap();
    let file = scene_with(dir.path(), |v| {
        v["camera"]["background"] = "notes.png".into()
    });
    assert_bad(&file, "camera.background", "neither a PNG nor a JPEG");
    let file = scene_with(dir.path(), |v| v["camera"]["background"] = "cut.png".into());
    assert_bad(&file, "camera.background", "cut.png: PNG:");
}

#[test]
fn fields_of_the_wrong_type_are_exit_2_at_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let file = scene_with(dir.path(), |v| v["camera"]["background"] = 5.into());
    assert_bad(&file, "camera.background", "invalid type");
    let file = scene_with(dir.path(), |v| {
        v["entities"][1]["physics_only"] = "yes".into()
    });
    assert_bad(&file, "entities[1].physics_only", "invalid type");
}

#[test]
fn a_bad_background_flag_is_exit_2_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    write_png(&dir.path().join("small.png"), 32, 24);
    let small = dir.path().join("small.png");
    let render = dir.path().join("render.png");
    let file = scene_with(dir.path(), |_| {});
    let (code, stdout, stderr) = knowdemo(&[
        "scene",
        file.to_str().unwrap(),
        "--render",
        render.to_str().unwrap(),
        "--background",
        small.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stdout.is_empty() && !render.exists());
    assert!(
        stderr.contains("--background: ") && stderr.contains("is 32x24 pixels"),
        "{stderr}"
    );
    let out = dir.path().join("ds");
    let task = root().join("models/tasks/cup_in_drawer");
    let (code, _, stderr) = knowdemo(&[
        "generate",
        task.to_str().unwrap(),
        "--budget",
        "1",
        "--out",
        out.to_str().unwrap(),
        "--background",
        dir.path().join("absent.jpg").to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("--background: ") && stderr.contains("absent.jpg"),
        "{stderr}"
    );
    assert!(!out.exists(), "nothing written");
}
