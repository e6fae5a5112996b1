"""``barleydem`` with the fake test and engine registered (for subprocess tests).

Usage: ``python tests/fake_cli.py calibrate rigid --scenario tests/data/scenarios/fake-plane.toml ...``
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import fake_engine  # noqa: E402

fake_engine.install()

from barleydem.cli import main  # noqa: E402

if __name__ == "__main__":
    main()
