"""The per-frame arrays of knowdemo episode MCAPs, read with the Python ``mcap`` package: the reference the
loader tests compare exports against (main venv; the train venv has no ``mcap``).

``python mcap_episode.py DATASET_DIR OUT.npz`` writes, per episode file in name order (``e<i>/...``):
``state`` [T, 8] (7 joint positions + gripper width, from ``/joint_states``), ``images`` [T, H, W, 3] uint8
(from ``/camera/image``, when recorded), ``wrist_images`` [T, H, W, 3] uint8 (from ``/wrist/image``, when
recorded) and ``task`` (the ``task`` metadata's instruction).
"""

import base64
import io
import json
import sys
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from PIL import Image


def decode_image(schema_name: str, body: dict) -> np.ndarray:
    """An RGB frame of a ``foxglove.RawImage`` (rgb8) or ``foxglove.CompressedImage`` (jpeg, png) message."""
    data = base64.b64decode(body["data"])
    if schema_name == "foxglove.RawImage":
        return np.frombuffer(data, np.uint8).reshape(body["height"], body["width"], 3)
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def episode_arrays(path) -> dict:
    with open(path, "rb") as f:
        reader = make_reader(f)
        task = {m.name: dict(m.metadata) for m in reader.iter_metadata()}["task"]["instruction"]
        states, images = [], {"/camera/image": [], "/wrist/image": []}
        for schema, channel, message in reader.iter_messages(topics=["/joint_states", *images]):
            body = json.loads(message.data)
            if channel.topic == "/joint_states":
                states.append([j["position"] for j in body["joints"]])
            else:
                images[channel.topic].append(decode_image(schema.name, body))
    out = {"task": task, "state": np.array(states)}
    for key, topic in (("images", "/camera/image"), ("wrist_images", "/wrist/image")):
        if images[topic]:
            out[key] = np.stack(images[topic])
    return out


def main(dataset: str, out: str) -> None:
    arrays = {}
    for i, path in enumerate(sorted((Path(dataset) / "episodes").glob("*.mcap"))):
        for key, value in episode_arrays(path).items():
            arrays[f"e{i}/{key}"] = np.asarray(value)
    np.savez(out, **arrays)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
