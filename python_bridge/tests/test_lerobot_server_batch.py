"""knowdemo_bridge.lerobot_server.batch: a closed-loop observation as lerobot's batch, every camera's image
under its feature (the export's openpi mapping), a missing one named. Runs where torch is (the train venv,
as scripts/test runs the loader tests); skipped in the main venv."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from knowdemo_bridge import lerobot_server  # noqa: E402


class Feature:
    def __init__(self, *shape):
        self.shape = shape


FEATURES = {
    "observation.state": Feature(8),
    "observation.images.front": Feature(3, 4, 4),
    "observation.images.wrist": Feature(3, 4, 4),
}


def observation(**extra):
    rng = np.random.default_rng(0)
    return {
        "observation/state": np.arange(8, dtype=np.float32),
        "observation/image": rng.integers(0, 256, (4, 4, 3), dtype=np.uint8),
        "prompt": "put the cup in the drawer",
        **extra,
    }


def test_each_camera_fills_its_own_feature():
    wrist = np.full((4, 4, 3), 255, np.uint8)
    obs = observation(**{"observation/wrist_image": wrist})
    out = lerobot_server.batch(obs, FEATURES)
    assert torch.allclose(out["observation.images.wrist"], torch.ones(3, 4, 4))
    front = torch.from_numpy(obs["observation/image"].transpose(2, 0, 1).copy()).float() / 255
    assert torch.allclose(out["observation.images.front"], front)
    assert out["task"] == "put the cup in the drawer"


def test_a_wrist_policy_without_the_wrist_image_is_told_how_to_get_it():
    with pytest.raises(ValueError, match=r"observation.images.wrist.*observation/wrist_image.*--cameras front,wrist"):
        lerobot_server.batch(observation(), FEATURES)
