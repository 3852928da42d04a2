"""``python -m knowdemo_bridge.export``: write a dataset from a JSON + ``.npz`` input pair (see ``files``).

    python -m knowdemo_bridge.export lerobot   --input IN.json --arrays IN.npz --out DIR [--format v3.0|v2.1]
    python -m knowdemo_bridge.export robomimic --input IN.json --arrays IN.npz --out FILE.hdf5

On success prints one JSON line ``{"out", "episodes", "frames", "seconds"}``. Exit status 2 with the
reason on stderr when the input breaks the layout or the destination is not empty; 1 on other failures.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from . import LEROBOT_VERSIONS, RobomimicWriter, lerobot_writer
from .atomic import feed
from .errors import ExportError
from .files import read_files


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m knowdemo_bridge.export", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="target", required=True)
    for name, help_text in (("lerobot", "a LeRobotDataset folder"), ("robomimic", "a robomimic HDF5 file")):
        p = sub.add_parser(name, help=help_text)
        p.add_argument("--input", required=True, help="the JSON description")
        p.add_argument("--arrays", required=True, help="the .npz of the episodes' arrays")
        p.add_argument("--out", required=True, help="the destination (must not exist, or be empty)")
        if name == "lerobot":
            p.add_argument("--format", choices=LEROBOT_VERSIONS, default="v3.0")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    try:
        dataset, episodes = read_files(args.input, args.arrays)
        if args.target == "lerobot":
            writer = lerobot_writer(args.out, dataset, args.format)
        else:
            writer = RobomimicWriter(args.out, dataset)
        counted = _Counted(episodes)
        out = feed(writer, counted)
    except ExportError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    summary = {"out": str(out), "episodes": counted.episodes, "frames": counted.frames,
               "seconds": round(time.perf_counter() - start, 3)}
    print(json.dumps(summary))
    return 0


class _Counted:
    """Passes episodes through, counting them and their frames (rows of the first per-frame array)."""

    def __init__(self, episodes) -> None:
        self._episodes = episodes
        self.episodes = 0
        self.frames = 0

    def __iter__(self):
        for episode in self._episodes:
            self.episodes += 1
            rows = episode.get("actions", episode.get("action"))
            self.frames += len(rows) if rows is not None else 0
            yield episode


if __name__ == "__main__":
    sys.exit(main())
