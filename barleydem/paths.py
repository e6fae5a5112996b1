"""Where the project's data folders are (templates/, scenarios/).

In the repository (a checkout, an editable install) they sit beside the package; an installed
wheel carries them inside it as ``barleydem/data/templates`` and ``barleydem/data/scenarios``
(setup.py).  ``BARLEYDEM_HOME`` points at a folder holding both when needed.
"""
from __future__ import annotations

import os
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
#: the repository root when the package runs from the source tree
HOME = Path(os.environ.get("BARLEYDEM_HOME", PACKAGE.parent))


def data_dir(name: str, package: Path = PACKAGE, home: Path | None = None) -> Path:
    """``home/name`` (``home``: ``$BARLEYDEM_HOME``) when given, else the wheel's ``package/data/name``
    when it is there, else the repository's ``name`` beside the package."""
    home = home or (Path(os.environ["BARLEYDEM_HOME"]) if "BARLEYDEM_HOME" in os.environ else None)
    if home is not None:
        return Path(home) / name
    installed = Path(package) / "data" / name
    return installed if installed.is_dir() else Path(package).parent / name


TEMPLATE_DIR = data_dir("templates")
SCENARIO_DIR = data_dir("scenarios")
