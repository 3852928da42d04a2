"""`knowdemo report` in a real headless browser (Debian's chromium through its DevTools protocol): the
report of a small generated dataset loads with no JavaScript error and shows its charts, the 3-D replay
renders a non-blank canvas whose picture follows the time slider, and the reports of a run with no
verified episode and of an interrupted run render and say so.

The datasets are generated here with the real binary (Close Microwave, seed 5: attempts 0 and 1 verify,
attempt 2 is rejected while sampling its contact, so `--attempts 2..3` verifies nothing).
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from cdp_browser import Browser

ROOT = Path(__file__).resolve().parents[2]
TASK = ROOT / "models" / "tasks" / "close_microwave"


def knowdemo_bin() -> Path:
    """The release binary ``cargo test --release`` / ``scripts/setup`` built."""
    return Path(os.environ.get("KNOWDEMO_BIN", str(ROOT / "target" / "release" / "knowdemo")))


def generate(out: Path, *args: str) -> None:
    cmd = [str(knowdemo_bin()), "generate", str(TASK), "--seed", "5", "--jobs", "1", "--out", str(out), *args]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.fixture(scope="module")
def browser():
    b = Browser()
    yield b
    b.close()


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    """Report directories: ``ok`` (2 verified, 1 failed, with images), ``zero`` (none verified) and
    ``interrupted`` (killed after its first finished attempt: a journal line and no summary.json)."""
    base = tmp_path_factory.mktemp("report")
    generate(base / "ok", "--budget", "3", "--image-size", "96", "--report")
    generate(base / "zero", "--attempts", "2..3", "--no-images", "--report")
    cut = base / "interrupted"
    cmd = [str(knowdemo_bin()), "generate", str(TASK), "--seed", "5", "--jobs", "1", "--no-images",
           "--attempts", "2..4", "--out", str(cut)]
    run = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    journal = cut / "journal.jsonl"
    end = time.monotonic() + 300
    while not (journal.is_file() and journal.read_text().count("\n") >= 1):
        assert run.poll() is None and time.monotonic() < end, "the run ended before its first attempt finished"
        time.sleep(0.05)
    run.send_signal(signal.SIGKILL)
    run.wait()
    assert not (cut / "summary.json").exists()
    done = subprocess.run([str(knowdemo_bin()), "report", str(cut)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    return {name: base / name / "report" for name in ("ok", "zero", "interrupted")}


CONTROLS_PX = 60
"""Height of the replay controls at the bottom of the page, pixels (left out of the scene's pictures)."""


def scene(png: bytes) -> np.ndarray:
    """The 3-D view of a replay page's screenshot (above the controls bar)."""
    shot = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    return shot[: shot.shape[0] - CONTROLS_PX]


def changed_fraction(a: np.ndarray, b: np.ndarray) -> float:
    return float((np.abs(a.astype(int) - b.astype(int)).max(axis=2) > 8).mean())


def svg_text(browser: Browser, figure_id: str) -> str:
    return browser.evaluate(f"(document.querySelector('#{figure_id} svg') || {{textContent: ''}}).textContent")


def test_index_loads_without_errors_and_shows_the_funnel_and_failures(browser, reports):
    browser.open(reports["ok"] / "index.html")
    assert browser.errors == []
    funnel = svg_text(browser, "funnel")
    assert "verified" in funnel and "attempts" in funnel
    assert "contact" in svg_text(browser, "failures-stage"), "attempt 2's sampling rejection is charted"
    assert "contact:" in svg_text(browser, "failures-key")
    assert svg_text(browser, "modes") != ""
    assert browser.evaluate("document.querySelectorAll('#episodes ~ table a[href$=\"replay.html\"]').length") == 2
    assert browser.evaluate("document.getElementById('no-verified')") is None


def test_episode_page_shows_images_signals_and_labels(browser, reports):
    browser.open(reports["ok"] / "episodes" / "episode_000000.html")
    assert browser.errors == []
    assert browser.evaluate("document.images.length") > 1
    assert browser.evaluate("Array.from(document.images).every(i => i.complete && i.naturalWidth == 96)")
    assert "panda_joint1" in svg_text(browser, "joint-positions")
    assert svg_text(browser, "gripper") != ""
    assert "door_panel" in browser.evaluate("document.body.textContent")


def test_replay_renders_and_follows_the_slider(browser, reports):
    browser.open(reports["ok"] / "episodes" / "episode_000000" / "replay.html")
    browser.wait_for("typeof viewer !== 'undefined' && viewer.animator.actions.length > 0")
    browser.frames(10)
    # The view looks where the episode's camera looks (the page aims Meshcat's orbit controls at the
    # camera's target, a point in front of the camera; Meshcat's default target is the origin).
    target = browser.evaluate("viewer.controls.target.toArray()")
    assert np.linalg.norm(target) > 0.1, target
    first = scene(browser.screenshot())
    browser.frames(10)
    again = scene(browser.screenshot())
    assert first.std() > 10 and len(np.unique(first.reshape(-1, 3), axis=0)) > 200, "the canvas is not blank"
    still = changed_fraction(first, again)
    rect = browser.evaluate("(() => { const r = document.getElementById('replay-time').getBoundingClientRect();"
                            " return [r.left, r.top, r.width, r.height]; })()")
    browser.click(rect[0] + 0.7 * rect[2], rect[1] + rect[3] / 2)
    browser.frames(10)
    moved = scene(browser.screenshot())
    assert browser.evaluate("document.getElementById('replay-clock').textContent") != "0.00 s"
    print(f"replay: {still:.5f} of the pixels change at rest, {changed_fraction(first, moved):.5f} after the slider")
    assert changed_fraction(first, moved) > max(0.01, 10 * still), (still, changed_fraction(first, moved))
    assert browser.errors == []


def test_zero_verified_report_says_so(browser, reports):
    browser.open(reports["zero"] / "index.html")
    assert browser.errors == []
    assert "No verified episodes" in browser.evaluate("document.getElementById('no-verified').textContent")
    assert "verified" in svg_text(browser, "funnel")
    assert "No episode was recorded" in browser.evaluate("document.body.textContent")


def test_interrupted_report_says_so(browser, reports):
    browser.open(reports["interrupted"] / "index.html")
    assert browser.errors == []
    status = browser.evaluate("document.getElementById('status').textContent")
    assert "Interrupted" in status and "journal.jsonl" in status
    assert "1 finished attempt" in status
