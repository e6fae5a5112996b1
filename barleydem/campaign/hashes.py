"""Content hashes of the results a campaign has read: ``<campaign>/result_hashes.json``.

When a run's result is first read into the campaign (run now, or found finished in ``runs/``),
the hash of its content is recorded.  A later read of the same run must give the same content:
an edited or stale ``result.json`` is refused (the campaign stops naming the file) instead of
changing a verdict unnoticed; a result that had to be run again (its file deleted or damaged,
then moved aside by the runner) and came out different is taken with a warning.

The hash covers what a result says (its responses and identity), not how long it took: the
timings (``wall_s``, ``engine_cpu_s``), ``cached`` and ``run_dir`` (the folder it was read from,
which an unpack on another machine changes) are left out, as are the prerequisites' own timings.
"""
from __future__ import annotations

import hashlib
import json
import logging
import time
from pathlib import Path
from typing import Any, Mapping

from barleydem.campaign.files import write_json_atomic

log = logging.getLogger("barleydem.campaign.campaign")

__all__ = ["ResultChanged", "ResultHashes", "result_digest"]

#: what a result's hash leaves out (timings and where it was read from)
VOLATILE = frozenset({"cached", "run_dir", "wall_s", "engine_cpu_s"})
FILE = "result_hashes.json"


class ResultChanged(Exception):
    """A finished run's result.json no longer holds what the campaign read from it."""


def result_digest(res: Mapping[str, Any]) -> str:
    """sha256 of a result's content without :data:`VOLATILE` keys (canonical JSON)."""
    body = {k: v for k, v in res.items() if k not in VOLATILE}
    if isinstance(body.get("requires"), dict):
        body["requires"] = {k: (v.get("run_id") if isinstance(v, dict) else v) for k, v in body["requires"].items()}
    text = json.dumps(body, sort_keys=True, default=str, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


class ResultHashes:
    """The recorded hashes of one campaign (``run_id -> {"sha256", "first_read"}``).

    Raises
    ------
    ValueError
        The file is damaged (not JSON, not an object of such entries); the message names it.
    """

    def __init__(self, root: Path) -> None:
        self.path = Path(root) / FILE
        self.entries: dict[str, dict[str, str]] = {}
        self.changed = False
        if not self.path.exists():
            return
        try:
            data = json.loads(self.path.read_text())
            if not isinstance(data, dict) or not all(
                    isinstance(v, dict) and isinstance(v.get("sha256"), str) for v in data.values()):
                raise ValueError("not an object of {run id: {sha256, first_read}}")
        except (OSError, ValueError) as exc:
            raise ValueError(
                f"{self.path}: the campaign's record of the results it has read is unreadable ({exc}); "
                f"restore it, or move it away to trust the results in runs/ as they are now") from None
        self.entries = data

    def check(self, run_id: str, res: Mapping[str, Any], where: Path, cached: bool) -> None:
        """Record ``res`` on its first read; compare it with the record afterwards.

        Raises
        ------
        ResultChanged
            ``res`` was read from disk (``cached``) and differs from what was first read.
        """
        digest = result_digest(res)
        old = self.entries.get(run_id)
        if old is not None and old.get("sha256") == digest:
            return
        if old is not None and cached:
            raise ResultChanged(
                f"{where / 'result.json'}: this result differs from the one the campaign read on "
                f"{old.get('first_read')} (content hash {old['sha256'][:12]}, now {digest[:12]}): it was "
                f"edited or replaced. Restore it, or move it away to run it again with its seed; nothing "
                f"was recomputed from it")
        if old is not None:
            log.warning("%s: run again (its result had been removed or was unreadable) and its result differs "
                        "from the one first read (hash %s, now %s); the new result is used",
                        where, old["sha256"][:12], digest[:12])
        self.entries[run_id] = {"sha256": digest, "first_read": time.strftime("%Y-%m-%d %H:%M:%S")}
        self.changed = True

    def verify_store(self, runs_dir: Path, test: str) -> None:
        """Compare every recorded result still in ``runs_dir`` with its hash (before anything runs).

        A result that cannot be parsed is left to the runner (it moves it aside and runs it again).

        Raises
        ------
        ResultChanged
            The first result that differs.
        """
        for run_id, entry in self.entries.items():
            folder = Path(runs_dir) / f"{test}-{run_id}"
            try:
                res = json.loads((folder / "result.json").read_text())
            except (OSError, ValueError):
                continue
            if isinstance(res, dict) and result_digest(res) != entry.get("sha256"):
                self.check(run_id, res, folder, cached=True)

    def save(self) -> None:
        """Write the file when something was recorded since it was read."""
        if self.changed:
            write_json_atomic(self.entries, self.path)
            self.changed = False
