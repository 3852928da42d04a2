"""Tests of the LeRobot feature statistics (lerobot's own functions are compared in test_export_loaders_v30)."""

import pathlib
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from knowdemo_bridge.export import stats  # noqa: E402


def test_vector_stats_are_the_moments_and_quantiles_of_the_data():
    data = np.random.default_rng(0).normal(1.5, 0.01, (400, 3)).astype(np.float32)
    s = stats.vector_stats(data, quantiles=True)
    np.testing.assert_allclose(s["mean"], data.astype(np.float64).mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(s["std"], data.astype(np.float64).std(axis=0), rtol=1e-9)
    np.testing.assert_array_equal(s["min"], data.min(axis=0))
    assert s["count"].tolist() == [400]
    # The histogram estimate is within a bin ((max - min) / 5000) of the smallest value with at least a
    # fraction q of the data at or below it.
    for key, q in zip(stats.QUANTILE_KEYS, stats.QUANTILES, strict=True):
        exact = np.quantile(data.astype(np.float64), q, axis=0, method="inverted_cdf")
        width = (data.max(axis=0) - data.min(axis=0)) / stats.QUANTILE_BINS
        assert np.all(np.abs(s[key] - exact) <= 2 * width + 1e-6), key


def test_scalar_columns_keep_their_type_and_shape():
    s = stats.vector_stats(np.array([True, False, True]), quantiles=True)
    assert s["min"].dtype == np.bool_ and s["min"].shape == (1,)
    assert s["mean"].tolist() == [pytest.approx(2 / 3)]
    one = stats.vector_stats(np.array([7], dtype=np.int64), quantiles=True)
    assert one["q50"].tolist() == [7.0] and one["std"].tolist() == [0.0]


def test_image_stats_follow_lerobots_sampling_and_are_exact():
    frames = np.random.default_rng(1).integers(0, 256, (150, 32, 48, 3), dtype=np.uint8)
    picked = frames[stats.sample_indices(150)]
    assert picked.shape[0] == 100
    s = stats.image_stats(frames, quantiles=True)
    values = picked.reshape(-1, 3).astype(np.float64) / 255
    np.testing.assert_allclose(s["mean"].ravel(), values.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(s["std"].ravel(), values.std(axis=0), rtol=1e-9)
    np.testing.assert_allclose(s["q50"].ravel(), np.quantile(values, 0.5, axis=0, method="inverted_cdf"), atol=1 / 255)
    assert s["max"].shape == (3, 1, 1) and s["count"].tolist() == [100]


def test_large_images_are_subsampled_like_lerobot():
    frames = np.zeros((3, 600, 300, 3), dtype=np.uint8)
    assert stats.sampled_images(frames).shape == (3, 150, 75, 3)


def test_aggregate_equals_the_stats_of_all_frames():
    rng = np.random.default_rng(2)
    parts = [rng.normal(i, 1 + i, (n, 4)) for i, n in enumerate((30, 50, 7))]
    merged = stats.aggregate([{"x": stats.vector_stats(p, quantiles=True)} for p in parts])["x"]
    whole = np.concatenate(parts)
    np.testing.assert_allclose(merged["mean"], whole.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(merged["std"], whole.std(axis=0), rtol=1e-12)
    np.testing.assert_array_equal(merged["max"], whole.max(axis=0))
    assert merged["count"].tolist() == [87]
    weighted = sum(stats.vector_stats(p, True)["q90"] * len(p) for p in parts) / 87
    np.testing.assert_allclose(merged["q90"], weighted)
