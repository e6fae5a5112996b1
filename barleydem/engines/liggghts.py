"""LIGGGHTS-PUBLIC (Debian package ``liggghts``) as a subprocess engine."""
from __future__ import annotations

import re

from .base import Engine

_STOPPED = re.compile(r"^SIGINT/SIGTERM caught[^\n]*", re.MULTILINE)


class Liggghts(Engine):
    """The ``liggghts`` executable; ``BARLEYDEM_LIGGGHTS`` overrides its path.

    Public multisphere is serial, so one run uses one core and the speed-up comes
    from running independent runs side by side.
    """

    name = "liggghts"
    env_var = "BARLEYDEM_LIGGGHTS"
    default_executable = "liggghts"

    def argv(self, input_name: str, log_name: str) -> list[str]:
        # -echo none: the template prints what it needs; the log keeps the rest
        return ["liggghts", "-in", input_name, "-log", log_name, "-echo", "log"]

    def scan_log(self, text: str) -> tuple[str | None, str | None]:
        # LIGGGHTS catches SIGINT/SIGTERM, writes restart_forced_*.data and exits with status 0:
        # without this, a stopped run would look finished to the engine check
        err, lost = super().scan_log(text)
        if err is None:
            m = _STOPPED.search(text)
            if m:
                err = f"{self.name} was stopped by a signal before its end: {m.group(0).strip()}"
        return err, lost

    def _probe_version(self) -> str:
        text = self._run_probe([self.executable(), "-log", "none"], stdin="\n")
        m = re.search(r"LIGGGHTS \(Version ([^,)]+)", text)
        return m.group(1).strip() if m else "unknown"
