"""Feature statistics as LeRobot stores them: per episode, and aggregated over a dataset.

Both formats keep, per feature, ``min``, ``max``, ``mean``, ``std`` and ``count``; v3.0 adds the quantiles
``q01 q10 q50 q90 q99``, estimated the way lerobot 0.4's ``RunningQuantileStats`` does (a 5000-bin
histogram between the minimum and the maximum, linear inside a bin). Vectors ``[T, D]`` give arrays of
shape ``[D]``, scalars ``[T]`` arrays of shape ``[1]``; ``count`` is ``[T]``. Images are sampled as lerobot
samples them (about 100 frames of an episode, evenly spaced, every k-th pixel above 300 px), reduced per
channel and scaled to [0, 1], with shape ``[3, 1, 1]``; their ``count`` is the number of sampled frames.

Means and standard deviations are computed in float64 over the exact data (for images from the exact
per-channel histogram of the uint8 values), so they are the true moments: lerobot 0.4 squares uint8 pixels
in uint8, which wraps, and its image ``std`` is not the standard deviation.
"""

from __future__ import annotations

import numpy as np

QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_KEYS = tuple(f"q{int(q * 100):02d}" for q in QUANTILES)
# Histogram bins of lerobot's quantile estimate.
QUANTILE_BINS = 5000
# lerobot samples images of an episode down to about this many frames (fewer if the episode is shorter).
IMAGE_SAMPLES_MIN = 100
# Images whose larger side is at least this many pixels are subsampled to about IMAGE_TARGET_PX.
IMAGE_DOWNSAMPLE_THRESHOLD_PX = 300
IMAGE_TARGET_PX = 150

Stats = dict[str, np.ndarray]


def sample_indices(length: int) -> np.ndarray:
    """The frame indices lerobot samples from an episode of ``length`` frames for image statistics."""
    low = min(IMAGE_SAMPLES_MIN, length)
    count = max(low, min(int(length**0.75), 10_000))
    return np.round(np.linspace(0, length - 1, count)).astype(int)


def sampled_images(frames: np.ndarray) -> np.ndarray:
    """The sampled, possibly subsampled frames ``[S, h, w, 3]`` of an episode's ``[T, H, W, 3]`` frames."""
    picked = frames[sample_indices(frames.shape[0])]
    height, width = frames.shape[1], frames.shape[2]
    if max(height, width) >= IMAGE_DOWNSAMPLE_THRESHOLD_PX:
        step = int(width / IMAGE_TARGET_PX) if width > height else int(height / IMAGE_TARGET_PX)
        picked = picked[:, ::step, ::step]
    return picked


def _quantiles_from_histogram(hist: np.ndarray, edges: np.ndarray, count: int) -> list:
    """lerobot's quantile estimate from one dimension's histogram: linear inside the bin that crosses."""
    cumsum = np.cumsum(hist)
    values = []
    for q in QUANTILES:
        target = q * count
        idx = int(np.searchsorted(cumsum, target))
        if idx == 0:
            values.append(edges[0])
        elif idx >= len(cumsum):
            values.append(edges[-1])
        else:
            before = cumsum[idx - 1]
            inside = cumsum[idx] - before
            if inside == 0:
                values.append(edges[idx])
            else:
                values.append(edges[idx] + (target - before) / inside * (edges[idx + 1] - edges[idx]))
    return values


def _edges(low, high) -> np.ndarray:
    # The same expression (and so the same dtype promotion) as lerobot's first histogram.
    return np.linspace(low - 1e-10, high + 1e-10, QUANTILE_BINS + 1)


def vector_stats(data: np.ndarray, quantiles: bool) -> Stats:
    """Statistics of a numeric feature ``[T]`` or ``[T, D]`` over its frames."""
    columns = data.reshape(data.shape[0], -1)
    wide = columns.astype(np.float64)
    stats: Stats = {
        "min": columns.min(axis=0),
        "max": columns.max(axis=0),
        "mean": wide.mean(axis=0),
        "std": wide.std(axis=0),
        "count": np.array([data.shape[0]], dtype=np.int64),
    }
    if quantiles:
        if columns.shape[0] < 2:
            for key in QUANTILE_KEYS:
                stats[key] = stats["mean"].copy()
        else:
            # Booleans are binned as 0/1 (lerobot's np.histogram converts them to uint8).
            binned = columns.astype(np.uint8) if columns.dtype == np.bool_ else columns
            per_dim = []
            for dim in range(columns.shape[1]):
                edges = _edges(binned[:, dim].min(), binned[:, dim].max())
                hist, _ = np.histogram(binned[:, dim], bins=edges)
                per_dim.append(_quantiles_from_histogram(hist, edges, columns.shape[0]))
            table = np.asarray(per_dim, dtype=np.float64)
            for i, key in enumerate(QUANTILE_KEYS):
                stats[key] = table[:, i]
    return stats


def _byte_histogram(values: np.ndarray) -> np.ndarray:
    """Counts of each value 0..255 in a contiguous uint8 array (read two bytes at a time: ~3x faster)."""
    even = values.size // 2 * 2
    pairs = np.bincount(values[:even].view(np.uint16), minlength=65536).reshape(256, 256)
    hist = pairs.sum(axis=0) + pairs.sum(axis=1)
    if even < values.size:
        hist[values[-1]] += 1
    return hist


def image_stats(frames: np.ndarray, quantiles: bool) -> Stats:
    """Per-channel statistics of an episode's uint8 frames ``[T, H, W, 3]``, in [0, 1], shape [3, 1, 1]."""
    picked = sampled_images(frames)
    channels = picked.shape[-1]
    values = np.arange(256, dtype=np.float64)
    planes = np.ascontiguousarray(np.moveaxis(picked, -1, 0)).reshape(channels, -1)
    hist = np.stack([_byte_histogram(plane) for plane in planes])
    pixels = hist.sum(axis=1)
    mean = hist @ values / pixels
    var = (hist * (values[None, :] - mean[:, None]) ** 2).sum(axis=1) / pixels
    present = hist > 0
    low = np.array([values[row].min() for row in present])
    high = np.array([values[row].max() for row in present])
    stats: Stats = {"min": low, "max": high, "mean": mean, "std": np.sqrt(var), "count": np.zeros(0)}
    if quantiles:
        per_channel = []
        for c in range(channels):
            edges = _edges(np.uint8(low[c]), np.uint8(high[c]))
            binned, _ = np.histogram(values, bins=edges, weights=hist[c])
            per_channel.append(_quantiles_from_histogram(binned, edges, int(pixels[c])))
        table = np.asarray(per_channel, dtype=np.float64)
        for i, key in enumerate(QUANTILE_KEYS):
            stats[key] = table[:, i]
    out = {key: (value / 255.0).reshape(channels, 1, 1) for key, value in stats.items() if key != "count"}
    out["count"] = np.array([picked.shape[0]], dtype=np.int64)
    # lerobot's key order: min, max, mean, std, count, quantiles.
    return {key: out[key] for key in stats}


def aggregate(per_episode: list[dict[str, Stats]]) -> dict[str, Stats]:
    """Dataset statistics from per-episode ones, as lerobot aggregates them.

    min/max over episodes, count-weighted mean, the pooled standard deviation (exact), and quantiles as the
    count-weighted mean of the episodes' quantiles.
    """
    keys = sorted({key for stats in per_episode for key in stats})
    result: dict[str, Stats] = {}
    for key in keys:
        items = [stats[key] for stats in per_episode if key in stats]
        means = np.stack([np.asarray(s["mean"], dtype=np.float64) for s in items])
        variances = np.stack([np.asarray(s["std"], dtype=np.float64) ** 2 for s in items])
        counts = np.stack([s["count"] for s in items])
        total = counts.sum(axis=0)
        weights = counts.astype(np.float64)
        while weights.ndim < means.ndim:
            weights = np.expand_dims(weights, axis=-1)
        mean = (means * weights).sum(axis=0) / total
        variance = ((variances + (means - mean) ** 2) * weights).sum(axis=0) / total
        merged: Stats = {
            "min": np.min(np.stack([s["min"] for s in items]), axis=0),
            "max": np.max(np.stack([s["max"] for s in items]), axis=0),
            "mean": mean,
            "std": np.sqrt(variance),
            "count": total,
        }
        for q in QUANTILE_KEYS:
            if all(q in s for s in items):
                merged[q] = (np.stack([s[q] for s in items]) * weights).sum(axis=0) / total
        result[key] = merged
    return result


def to_json(stats: dict[str, Stats]) -> dict:
    """Stats as nested JSON lists (numbers only)."""
    return {key: {name: np.asarray(value).tolist() for name, value in s.items()} for key, s in stats.items()}
