"""Pure-Python reference timings for the bridge benchmark."""

from __future__ import annotations

import time

import numpy as np


def fk_pure_python(request: dict) -> dict:
    """The same batched FK call the bridge makes (``kinematics.fk``), timed from Python itself."""
    from .kinematics import fk

    q = np.asarray(request["q"], dtype=np.float64)
    frames = request.get("frames", ["panda_hand_tcp"])
    fk(frames, q[:10])
    best = float("inf")
    for _ in range(int(request.get("repeat", 5))):
        start = time.perf_counter()
        fk(frames, q)
        best = min(best, time.perf_counter() - start)
    return {"configs_per_s": q.shape[0] / best}
