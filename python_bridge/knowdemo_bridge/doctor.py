"""What ``knowdemo doctor`` asks the Python side: versions, paths and the prepared models' state."""

from __future__ import annotations

import importlib
import sys
from importlib import metadata

from . import paths

PACKAGES = {
    # import name -> distribution name
    "pydrake": "drake",
    "pinocchio": "pin",
    "coal": "coal",
    "toppra": "toppra",
    "ruckig": "ruckig",
    "mcap": "mcap",
    "numpy": "numpy",
    "trimesh": "trimesh",
}


def report(_request: dict) -> dict:
    """Versions of Python and each package (``None`` plus an error when one cannot be imported), the
    venv, and whether the prepared Panda is present and up to date."""
    from . import prepare

    items = {}
    for module, dist in PACKAGES.items():
        try:
            importlib.import_module(module)
            items[dist] = {"version": metadata.version(dist), "error": None}
        except Exception as exc:  # noqa: BLE001 - reported, not raised
            items[dist] = {"version": None, "error": f"{type(exc).__name__}: {exc}"}
    try:
        models_ok = prepare.up_to_date()
        models_error = None if models_ok else "missing or out of date"
    except Exception as exc:  # noqa: BLE001
        models_ok, models_error = False, f"{type(exc).__name__}: {exc}"
    return {
        "python": sys.version.split()[0],
        "executable": sys.executable,
        "prefix": sys.prefix,
        "packages": items,
        "models_dir": str(paths.panda_dir()),
        "models_ok": models_ok,
        "models_error": models_error,
    }
