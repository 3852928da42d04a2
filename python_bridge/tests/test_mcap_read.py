"""Reads a knowdemo episode MCAP written by the Rust writer with the Python `mcap` package.

Two ways in:
- `python test_mcap_read.py FILE [FILE...]`: checks each file, prints one JSON summary line per file and exits
  non-zero on the first failed check (the Rust integration test `tests/dataset_mcap.rs` runs this).
- pytest: `test_rust_written_episode` checks (and validates against Foxglove's schemas: `foxglove_schemas`) the file named by `KNOWDEMO_SAMPLE_MCAP`, or writes one with the
  `write_sample_episode` example: the binary `cargo test` already built (target/release or target/debug), else
  `cargo run --release --example write_sample_episode` (skipped only if neither exists).
"""

import base64
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from mcap.reader import make_reader
from PIL import Image

import foxglove_schemas

EXPECTED_SCHEMAS = {
    "/joint_states": "foxglove.JointStates",
    "/scene/joint_states": "foxglove.JointStates",
    "/tf": "foxglove.FrameTransform",
    "/tcp_pose": "foxglove.PoseInFrame",
    "/actions": "knowdemo.Action",
    "/camera/image": "foxglove.CompressedImage",
    "/camera/calibration": "foxglove.CameraCalibration",
}
METADATA_KEYS = {
    "task": {"instruction"},
    "labels": {"json", "mode"},
    "knowledge": {"json"},
    "bindings": {"json"},
    "episode": {"format", "rate_hz", "camera", "frames", "duration_s", "mode"},
}


def check_episode(path):
    """Checks schemas, encodings, message counts and metadata of one episode file; returns a summary dict."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None, "no summary section"
        topics = {}
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert channel.message_encoding == "json", channel
            assert schema.encoding == "jsonschema", schema.name
            json.loads(schema.data)  # the schema text is JSON
            topics[channel.topic] = schema.name
        assert topics == EXPECTED_SCHEMAS, topics

        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        for name, keys in METADATA_KEYS.items():
            assert name in metadata, f"metadata record {name} missing"
            assert keys <= set(metadata[name]), (name, sorted(metadata[name]))
        labels = json.loads(metadata["labels"]["json"])
        json.loads(metadata["knowledge"]["json"])
        json.loads(metadata["bindings"]["json"])
        frames = int(metadata["episode"]["frames"])
        camera = json.loads(metadata["episode"]["camera"])
        assert metadata["episode"]["format"] == "knowdemo.episode/1"

        counts = {topic: 0 for topic in topics}
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] += 1
            body = json.loads(message.data)
            assert set(body["timestamp"]) == {"sec", "nsec"}
            assert body["timestamp"]["sec"] * 10**9 + body["timestamp"]["nsec"] == message.log_time
            if channel.topic == "/joint_states":
                assert len(body["joints"]) == 8
            elif channel.topic == "/scene/joint_states":
                # the scene's articulated joints, <entity>/<joint>, positions only
                assert body["joints"] and all("/" in j["name"] and set(j) == {"name", "position"}
                                              for j in body["joints"]), body["joints"]
            elif channel.topic == "/camera/image":
                assert body["format"] in ("jpeg", "png"), body["format"]
                image = Image.open(io.BytesIO(base64.b64decode(body["data"], validate=True)))
                assert image.format.lower() == body["format"] and image.mode == "RGB"
                assert image.size == (camera["intrinsics"]["width"], camera["intrinsics"]["height"])
            elif channel.topic == "/actions":
                assert body["gripper"] in (0, 1)
            elif channel.topic == "/tf":
                assert body["parent_frame_id"] == "world"
                assert set(body["rotation"]) == {"x", "y", "z", "w"}
        for topic in ("/joint_states", "/tcp_pose", "/actions"):
            assert counts[topic] == frames, (topic, counts[topic], frames)
        assert counts["/scene/joint_states"] in (0, frames), counts["/scene/joint_states"]
        assert counts["/camera/image"] == counts["/camera/calibration"] <= frames
        stats = summary.statistics
        assert stats is not None and stats.message_count == sum(counts.values())
    return {
        "path": str(path),
        "frames": frames,
        "mode": metadata["labels"]["mode"],
        "subtasks": [s["subtask"] for s in labels["subtasks"]],
        "counts": counts,
    }


def test_rust_written_episode():
    import pytest

    path = os.environ.get("KNOWDEMO_SAMPLE_MCAP")
    with tempfile.TemporaryDirectory() as tmp:
        if not path:
            root = Path(__file__).resolve().parents[2]
            path = str(Path(tmp) / "sample.mcap")
            built = [
                root / "target" / profile / "examples" / "write_sample_episode"
                for profile in ("release", "debug")
            ]
            built = [b for b in built if b.exists()]
            if built:
                newest = max(built, key=lambda b: b.stat().st_mtime)
                command = [str(newest), path]
            elif shutil.which("cargo"):
                command = ["cargo", "run", "--release", "--quiet", "--example", "write_sample_episode", "--", path]
            else:
                pytest.skip("no write_sample_episode binary, no cargo, and KNOWDEMO_SAMPLE_MCAP not set")
            subprocess.run(command, cwd=root, check=True)
        result = check_episode(path)
        validated = foxglove_schemas.check_file(path)
    assert validated["messages"]["/camera/image"] > 0
    assert result["frames"] > 0
    assert result["subtasks"] == ["open", "insert", "close"]


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit("usage: test_mcap_read.py FILE [FILE...]")
    for arg in sys.argv[1:]:
        print(json.dumps(check_episode(arg), sort_keys=True))
