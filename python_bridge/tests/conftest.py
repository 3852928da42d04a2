import importlib.util
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

# The dataset loader tests need the real lerobot, which only the train venv has (scripts/setup-train);
# scripts/test runs each of them there, with the lerobot release its format needs.
collect_ignore_glob = [] if importlib.util.find_spec("lerobot") else ["test_export_loaders_*.py"]
