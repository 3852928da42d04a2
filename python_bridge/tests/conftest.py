import importlib.util
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

# The dataset loader tests need the real lerobot, which only the train venv has (scripts/setup-train);
# scripts/test runs each of them there, with the lerobot release its format needs.
collect_ignore_glob = [] if importlib.util.find_spec("lerobot") else ["test_export_loaders_*.py"]


@pytest.fixture(scope="module")
def loader_episodes():
    """The loader tests' synthetic episodes (export_fixtures), two cameras."""
    import export_fixtures

    return export_fixtures.lerobot_episodes(cameras=export_fixtures.LOADER_CAMERAS)


@pytest.fixture(scope="module")
def loader_export(request, tmp_path_factory, loader_episodes):
    """The loader test module's ``FORMAT`` export of ``loader_episodes``, written by the main venv's CLI."""
    import export_fixtures

    return export_fixtures.exported(tmp_path_factory.mktemp("export"), loader_episodes, request.module.FORMAT)
