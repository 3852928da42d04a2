"""A LeRobot policy checkpoint served over openpi's websocket protocol on 127.0.0.1, for
``knowdemo evaluate --policy lerobot:PATH`` (which starts it in the train venv, scripts/setup-train, and
talks to it as to any ``ws://`` policy).

``PATH`` is a ``pretrained_model`` folder as lerobot's training writes it (``config.json``,
``model.safetensors``, ``policy_preprocessor.json`` / ``policy_postprocessor.json`` with their state files);
the policy is loaded with the real ``lerobot`` library (``get_policy_class(config.type).from_pretrained``
and ``make_pre_post_processors``), on CPU.

Each connection is one episode: the policy is reset, the metadata sent (``server``, ``policy_type``,
``input_features``, ``action_dim``), then every observation (the closed loop's keys: ``observation/state``,
``observation/environment_state``, ``observation/image``, ``prompt``) becomes lerobot's batch
(``observation.state``, ``observation.environment_state``, ``observation.images.front`` (and
``observation.images.wrist`` from ``observation/wrist_image``) as float CHW in
[0, 1], ``task``), goes through the pre-processor, ``select_action`` (the policy's own action queue) and the
post-processor, and is answered with ``{"actions": [D]}``. An observation missing a feature the policy
reads, or of another width, is answered with a text frame (openpi's error reply) naming the feature.

The port is written to ``--port-file`` (atomically) once the server listens. Exit status 2 when the
checkpoint cannot be loaded (one line on stderr naming the path), 1 on other faults.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import traceback

import numpy as np

from . import policy_wire

#: the observation key of the closed loop per lerobot feature
OBSERVATION_KEYS = {
    "observation.state": "observation/state",
    "observation.environment_state": "observation/environment_state",
}
#: the closed loop's camera image key, and the lerobot image feature it fills
IMAGE_KEY = "observation/image"
IMAGE_FEATURE = "observation.images.front"
#: per lerobot image feature, the closed loop's image key (the export's openpi mapping)
IMAGE_KEYS = {IMAGE_FEATURE: IMAGE_KEY, "observation.images.wrist": "observation/wrist_image"}


class CheckpointError(Exception):
    """The checkpoint folder cannot be loaded as a LeRobot policy."""


def load(path: str):
    """The policy, pre- and post-processor of the checkpoint folder ``path``, on CPU."""
    for name in ("config.json", "model.safetensors"):
        if not os.path.isfile(os.path.join(path, name)):
            raise CheckpointError(f"{path}: no {name} (expected a LeRobot pretrained_model folder)")
    try:
        from lerobot.configs.policies import PreTrainedConfig
        from lerobot.policies.factory import get_policy_class, make_pre_post_processors

        config = PreTrainedConfig.from_pretrained(path)
        config.device = "cpu"
        policy = get_policy_class(config.type).from_pretrained(path, config=config)
        policy.to("cpu")
        policy.eval()
        pre, post = make_pre_post_processors(
            config, pretrained_path=path, preprocessor_overrides={"device_processor": {"device": "cpu"}}
        )
    except Exception as e:  # a corrupt config, weights of another shape, missing processor files
        raise CheckpointError(f"{path}: {type(e).__name__}: {e}") from e
    return policy, pre, post


def batch(obs: dict, features: dict) -> dict:
    """lerobot's observation batch (no batch dimension: the pre-processor adds it) from a closed-loop
    observation; raises ValueError naming a missing or mis-shaped feature."""
    import torch

    out = {}
    for key, feature in features.items():
        shape = tuple(feature.shape)
        if key in IMAGE_KEYS:
            image_key = IMAGE_KEYS[key]
            if image_key not in obs:
                hint = "evaluate --cameras front,wrist" if key != IMAGE_FEATURE else "evaluate without --no-images"
                raise ValueError(f"the policy reads {key} but the observation has no {image_key} ({hint})")
            image = np.asarray(obs[image_key])
            value = torch.from_numpy(np.ascontiguousarray(image.transpose(2, 0, 1))).float() / 255.0
        elif key in OBSERVATION_KEYS:
            if OBSERVATION_KEYS[key] not in obs:
                raise ValueError(f"the policy reads {key} but the observation has no {OBSERVATION_KEYS[key]}")
            value = torch.from_numpy(np.asarray(obs[OBSERVATION_KEYS[key]], dtype=np.float32).copy())
        else:
            raise ValueError(f"the policy reads {key}, which evaluate does not provide")
        if tuple(value.shape) != shape:
            raise ValueError(f"{key}: the observation gives shape {list(value.shape)}, the policy was trained on {list(shape)}")
        out[key] = value
    out["task"] = str(obs.get("prompt", ""))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--port-file", required=True)
    args = p.parse_args(argv)
    try:
        policy, pre, post = load(args.checkpoint)
    except CheckpointError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    import torch
    from websockets.sync.server import serve

    torch.set_num_threads(1)
    features = dict(policy.config.input_features)
    action_dim = int(policy.config.output_features["action"].shape[0])
    metadata = {
        "server": "knowdemo-lerobot",
        "policy_type": policy.config.type,
        "input_features": {k: list(f.shape) for k, f in features.items()},
        "action_dim": action_dim,
    }
    lock = threading.Lock()  # one policy, one episode at a time

    def handler(ws):
        with lock:
            policy.reset()
            pre.reset()
            post.reset()
            ws.send(policy_wire.packb(metadata))
            for message in ws:
                try:
                    obs = policy_wire.unpackb(message)
                    with torch.inference_mode():
                        action = post(policy.select_action(pre(batch(obs, features))))
                    reply = {"actions": np.asarray(action.reshape(-1, action_dim)[0].cpu().numpy(), dtype=np.float32)}
                except Exception:
                    ws.send(traceback.format_exc())
                    continue
                ws.send(policy_wire.packb(reply))

    with serve(handler, "127.0.0.1", 0, compression=None, max_size=None) as server:
        port = server.socket.getsockname()[1]
        with open(args.port_file + ".tmp", "w") as f:
            f.write(str(port))
        os.replace(args.port_file + ".tmp", args.port_file)
        server.serve_forever()
    return 0


if __name__ == "__main__":
    sys.exit(main())
