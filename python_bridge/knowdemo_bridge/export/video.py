"""MP4 video streams of RGB frames (PyAV), and the stream facts LeRobot keeps in ``info.json``.

A ``VideoWriter`` appends uint8 ``[N, H, W, 3]`` frames to one MP4 file with one video stream at a constant
rate: frame i has presentation time i / fps exactly (time base 1/fps), which is what LeRobot's decoders
(torchcodec, and torchvision's PyAV reader) look frames up by.

The default encoding is H.264 (libx264) in 4:4:4 (``yuv444p``), constant quality ``crf`` 20, a key frame
every 2 frames (LeRobot's ``g=2``: a random frame decodes from at most one frame back), preset
``veryfast``. Why not LeRobot's own default (SVT-AV1, 4:2:0, crf 30): on the benchmark's photo-like
frames it keeps min 36 dB PSNR, too close to the 35 dB a training frame must keep (4:2:0 loses most on
saturated object edges, a red cup on wood); the default keeps min 41 dB at ~1.8 KB and ~3 ms CPU a frame
(``scripts/bench-export`` prints these). LeRobot's own encoder accepts the same choice
(``vcodec="h264", pix_fmt="yuv444p"``), and every FFmpeg H.264 decoder (PyAV's wheels, the system FFmpeg
torchcodec loads) decodes it. ``LEROBOT_DEFAULT`` gives LeRobot's settings, for datasets that must play in
a browser (4:4:4 H.264 does not).
"""

from __future__ import annotations

import dataclasses
import os
from fractions import Fraction
from pathlib import Path

import av
import numpy as np


@dataclasses.dataclass(frozen=True)
class VideoSettings:
    """How image features are encoded."""

    codec: str = "libx264"
    """PyAV encoder name: ``libx264`` or ``libsvtav1``."""
    pix_fmt: str = "yuv444p"
    """Stored pixel format (``yuv444p``: full-resolution colour; ``yuv420p``: halved colour resolution)."""
    crf: int = 20
    """Constant rate factor: lower is better quality and bigger files (libx264 0-51, libsvtav1 0-63)."""
    gop: int = 2
    """Frames between key frames."""
    preset: str = "veryfast"
    """Encoder speed preset (libx264: a preset name; libsvtav1: a number 0-13, higher is faster)."""

    def options(self) -> dict[str, str]:
        return {"g": str(self.gop), "crf": str(self.crf), "preset": self.preset}

    @staticmethod
    def from_json(data: dict | None) -> VideoSettings:
        if not data:
            return VideoSettings()
        fields = {f.name for f in dataclasses.fields(VideoSettings)}
        unknown = sorted(set(data) - fields)
        if unknown:
            raise ValueError(f"unknown video settings {unknown}; known: {sorted(fields)}")
        return VideoSettings(**{k: (str(v) if k in ("codec", "pix_fmt", "preset") else int(v)) for k, v in data.items()})


LEROBOT_DEFAULT = VideoSettings(codec="libsvtav1", pix_fmt="yuv420p", crf=30, gop=2, preset="12")


class VideoWriter:
    """One MP4 file, one constant-rate video stream; frames are appended in presentation order."""

    def __init__(self, path: str | os.PathLike, width: int, height: int, fps: int, settings: VideoSettings) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fps = int(fps)
        self.frames = 0
        self._time_base = Fraction(1, self.fps)
        self._container = av.open(str(self.path), mode="w", options={"movflags": "faststart"})
        try:
            self._stream = self._container.add_stream(settings.codec, rate=self.fps, options=settings.options())
            self._stream.width = int(width)
            self._stream.height = int(height)
            self._stream.pix_fmt = settings.pix_fmt
            self._stream.time_base = self._time_base
            self._stream.codec_context.time_base = self._time_base
        except BaseException:
            self._container.close()
            raise

    def write(self, frames: np.ndarray) -> None:
        """Appends uint8 RGB frames ``[N, H, W, 3]``."""
        for frame in frames:
            video_frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(frame), format="rgb24")
            video_frame.pts = self.frames
            video_frame.time_base = self._time_base
            self._container.mux(self._stream.encode(video_frame))
            self.frames += 1

    def size_bytes(self) -> int:
        """Bytes on disk so far (the file grows while frames are encoded)."""
        return self.path.stat().st_size if self.path.exists() else 0

    def close(self) -> None:
        """Flushes the encoder and finishes the file."""
        try:
            self._container.mux(self._stream.encode(None))
        finally:
            self._container.close()


def video_info(path: str | os.PathLike) -> dict:
    """The stream facts LeRobot stores under a video feature's ``info`` (as its ``get_video_info``)."""
    with av.open(str(path), "r") as container:
        stream = container.streams.video[0]
        pix_fmt = stream.pix_fmt or stream.codec_context.pix_fmt
        info = {
            "video.height": stream.height,
            "video.width": stream.width,
            "video.codec": stream.codec_context.codec.canonical_name,
            "video.pix_fmt": pix_fmt,
            "video.is_depth_map": False,
            "video.fps": int(stream.base_rate),
            "video.channels": 3,
            "has_audio": len(container.streams.audio) > 0,
        }
    return info


def duration_s(frames: int, fps: int) -> float:
    """Duration of ``frames`` frames at ``fps``, in seconds."""
    return frames / fps
