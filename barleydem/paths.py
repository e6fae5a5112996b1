"""Where the project's data folders are (templates/, scenarios/).

The package is installed in editable mode from the repository, so the folders sit
beside the package; ``BARLEYDEM_HOME`` points elsewhere when needed.
"""
from __future__ import annotations

import os
from pathlib import Path

HOME = Path(os.environ.get("BARLEYDEM_HOME", Path(__file__).resolve().parents[1]))
TEMPLATE_DIR = HOME / "templates"
SCENARIO_DIR = HOME / "scenarios"
