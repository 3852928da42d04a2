"""Video files through PyAV (FFmpeg): frames decoded with the file's own timestamps (pts x time_base), and
RGB frames encoded to MP4 (H.264 through libx264, yuv420p).

Decoding errors (a missing file, a file that is not a video, a stream that stops decoding, a frame without a
timestamp or with one that does not increase) raise :class:`knowdemo_bridge.markers.TrackInputError`.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np

from .markers import TrackInputError

#: Pixel formats whose first plane is the luma (used as the grey image without conversion).
_LUMA_FIRST = {"yuv420p", "yuvj420p", "yuv422p", "yuvj422p", "yuv444p", "yuvj444p", "nv12", "nv21", "gray"}


@dataclass(frozen=True)
class VideoInfo:
    width: int
    height: int
    codec: str
    average_fps: float | None
    frames: int | None  # as the container declares it (0 or None when unknown)


@dataclass(frozen=True)
class Frame:
    index: int  # 0-based, in presentation order
    t_s: float  # pts x time_base
    gray: np.ndarray  # (H, W) uint8


def _fail(path, message: str):
    raise TrackInputError(path, "", message)


def _open(path):
    import av

    path = Path(path)
    if not path.is_file():
        _fail(path, "no such video file")
    try:
        container = av.open(str(path))
    except (av.error.FFmpegError, ValueError, OSError) as e:
        _fail(path, f"cannot decode the video: not a video file FFmpeg can read ({e})")
    if not container.streams.video:
        container.close()
        _fail(path, "cannot decode the video: the file has no video stream")
    return container


def info(path) -> VideoInfo:
    """The size, codec and declared rate and length of a video's first video stream."""
    container = _open(path)
    try:
        s = container.streams.video[0]
        rate = float(s.average_rate) if s.average_rate else None
        return VideoInfo(s.codec_context.width, s.codec_context.height, s.codec_context.name, rate, int(s.frames or 0) or None)
    finally:
        container.close()


def frames(path, threads: int = 0, rgb: bool = False):
    """Yields every frame of the first video stream as a :class:`Frame` (grey image; with ``rgb`` an (H, W, 3)
    RGB image instead), in presentation order. ``threads``: FFmpeg decoding threads (0 = its own choice)."""
    import av

    container = _open(path)
    try:
        stream = container.streams.video[0]
        stream.codec_context.thread_count = int(threads)
        if threads != 1:
            stream.thread_type = "AUTO"
        time_base = stream.time_base
        previous = None
        index = 0
        try:
            for frame in container.decode(stream):
                if frame.pts is None or time_base is None:
                    _fail(path, f"frame {index} has no timestamp (pts); the tracker needs the video's own times")
                t = float(frame.pts * time_base)
                if previous is not None and t <= previous:
                    _fail(path, f"frame {index}: timestamp {t:.6f} s does not increase (previous {previous:.6f} s)")
                previous = t
                if rgb:
                    image = frame.to_ndarray(format="rgb24")
                elif frame.format.name in _LUMA_FIRST:
                    plane = frame.planes[0]
                    image = np.frombuffer(plane, np.uint8).reshape(plane.height, plane.line_size)[:, : plane.width]
                else:
                    image = frame.to_ndarray(format="gray")
                yield Frame(index, t, image)
                index += 1
        except av.error.FFmpegError as e:
            _fail(path, f"cannot decode the video at frame {index}: {e}")
        if index == 0:
            _fail(path, "cannot decode the video: it has no frames")
    finally:
        container.close()


def write_mp4(path, images, fps: float, crf: int = 18, preset: str = "fast", times_s=None) -> int:
    """Encodes (H, W, 3) uint8 RGB images (an iterable) as H.264 MP4 at ``fps`` (frame k at k / fps s, or at
    ``times_s[k]`` rounded to the millisecond: a variable frame rate); ``crf``: x264 quality (0 lossless .. 51;
    18 is visually lossless). Returns the number of frames."""
    import av

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rate = Fraction(fps).limit_denominator(1001)
    time_base = 1 / rate if times_s is None else Fraction(1, 1000)
    n = 0
    with av.open(str(path), mode="w") as container:
        stream = container.add_stream("libx264", rate=rate)
        stream.pix_fmt = "yuv420p"
        stream.options = {"crf": str(crf), "preset": preset}
        stream.codec_context.time_base = time_base
        for image in images:
            if n == 0:
                stream.height, stream.width = image.shape[:2]
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="rgb24")
            frame.pts = n if times_s is None else int(round(float(times_s[n]) * 1000))
            frame.time_base = time_base
            for packet in stream.encode(frame):
                container.mux(packet)
            n += 1
        for packet in stream.encode():
            container.mux(packet)
    return n
