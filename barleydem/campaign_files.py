"""The campaign's tables on disk: ``designs/NN_stage.csv`` and ``results.csv``.

``results.csv`` has one row per replicate with a result, all stages; a stage's rows are
replaced whole when the stage is written again (no superseded attempt stays behind), the
columns come in one fixed order (bookkeeping, factors, responses, run facts), and an empty
table still has its header, so a campaign whose first batch failed reads back.
Every file is written through a unique temporary name and a rename.
"""
from __future__ import annotations

import json
import logging
import math
import os
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence

from .records import StageResult

if TYPE_CHECKING:  # pandas is imported where it is used: the runner (and the CLI) import this module
    import pandas as pd

log = logging.getLogger(__name__)

__all__ = ["RESULT_KEYS", "RUN_FACTS", "design_frame", "results_rows", "read_results", "merge_results",
           "write_csv_atomic", "write_text_atomic", "write_json_atomic", "record_policy", "demote_nonfinite",
           "read_json_object"]

#: the first columns of results.csv and of every design CSV
RESULT_KEYS = ("stage", "point", "replicate", "attempt", "seed", "run_id")
#: what the runner adds to a run's responses; last in results.csv, in this order
RUN_FACTS = ("test", "scenario", "wall_s", "engine_cpu_s", "engine", "engine_version")
_NOT_RESPONSES = {"cached", "seed", "run_id", "run_dir"}


def design_frame(stage: StageResult, response: str) -> pd.DataFrame:
    """The stage's design: one row per (point, replicate), with status and response."""
    import pandas as pd

    rows = []
    for run in stage.records:
        row = {"stage": stage.name, "point": run.point, "replicate": run.replicate, "attempt": run.attempt,
               "seed": run.seed, "run_id": run.run_id, "status": run.status}
        for j, fid in enumerate(stage.factors):
            row[f"{fid}_coded"] = float(stage.coded[run.point, j])
        row.update(run.values)
        row[response] = run.response
        row["failed_attempts"] = len(run.failed_attempts)
        rows.append(row)
    return pd.DataFrame(rows)


def results_rows(stage: StageResult) -> list[dict]:
    """results.csv rows of the stage's replicates with a result."""
    rows = []
    for run in stage.ok():
        row = {"stage": stage.name, "point": run.point, "replicate": run.replicate, "attempt": run.attempt,
               "seed": run.seed, "run_id": run.run_id}
        row.update(run.values)
        row.update({k: v for k, v in run.responses.items() if k not in row and k not in _NOT_RESPONSES})
        rows.append(row)
    return rows


def column_order(columns: Sequence[str], factors: Sequence[str], responses: Sequence[str]) -> list[str]:
    """Bookkeeping, factors, the named responses, other responses (sorted), run facts."""
    head = [*RESULT_KEYS, *factors, *responses]
    cols = list(head)
    seen = set(cols) | set(RUN_FACTS)
    cols += sorted(c for c in columns if c not in seen)
    cols += [c for c in RUN_FACTS if c in columns]
    return list(dict.fromkeys(cols))


def read_results(path: Path) -> pd.DataFrame:
    """results.csv as a table; an absent, empty or header-only file is an empty table."""
    import pandas as pd

    if not path.is_file() or path.stat().st_size == 0:
        return pd.DataFrame()
    try:
        return pd.read_csv(path, dtype={"run_id": str})
    except pd.errors.EmptyDataError:
        return pd.DataFrame()


def merge_results(old: pd.DataFrame, stage: StageResult, factors: Sequence[str],
                  responses: Sequence[str]) -> pd.DataFrame:
    """``old`` with the stage's rows replaced by its current ones, in the fixed column order."""
    import pandas as pd

    new = pd.DataFrame(results_rows(stage))
    if not old.empty and "stage" in old.columns:
        old = old[old["stage"].astype(str) != stage.name]
    parts = [df for df in (old, new) if not df.empty]
    df = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
    cols = column_order(list(df.columns), factors, responses)
    df = df.reindex(columns=cols)
    if not df.empty:
        df = df.sort_values(["stage", "point", "replicate"], kind="stable").reset_index(drop=True)
    return df


def atomic_write(path: Path, write) -> None:
    """Call ``write(fh)`` on a temporary file beside ``path``, then rename it over ``path`` (never half-written)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_csv_atomic(df: pd.DataFrame, path: Path) -> None:
    """Write a table via a unique temporary file and a rename (never half-written)."""
    atomic_write(path, lambda fh: df.to_csv(fh, index=False, float_format="%.10g"))


def write_text_atomic(text: str, path: Path) -> None:
    """Write text via a unique temporary file and a rename."""
    atomic_write(path, lambda fh: fh.write(text))


def write_json_atomic(data: Any, path: Path) -> None:
    """Write JSON via a unique temporary file and a rename."""
    atomic_write(path, lambda fh: fh.write(json.dumps(data, indent=2, sort_keys=True) + "\n"))


def record_policy(root: Path, policy: str, max_retries: int) -> list[dict[str, Any]]:
    """Append this invocation's failure policy to ``<root>/policy.json`` when it changed; the history."""
    path = Path(root) / "policy.json"
    history: list = []
    if path.is_file():
        try:
            history = list(json.loads(path.read_text()).get("history", []))
        except (OSError, ValueError, AttributeError, TypeError):
            log.warning("%s is unreadable; the policy history starts again", path)
    now = {"policy": policy, "max_retries": max_retries}
    if history and {k: history[-1].get(k) for k in now} == now:
        return history
    if history:
        log.warning("campaign %s: failure policy changed from %s (max_retries %s) to %s (max_retries %s); "
                    "recorded in policy.json and calibration.json", root, history[-1].get("policy"),
                    history[-1].get("max_retries"), policy, max_retries)
    history.append({**now, "since": time.strftime("%Y-%m-%d %H:%M:%S"),
                    "stages_before": sorted(p.stem for p in (Path(root) / "designs").glob("*.csv"))})
    write_json_atomic({"history": history}, path)
    return history


def demote_nonfinite(res: Mapping[str, Any], response: str | None) -> dict[str, Any] | None:
    """The failure record of a result without a finite target ``response`` (None if it has one).

    The runner refuses such results; a run folder of an older version may hold one: its
    result.json is moved to result.nonfinite.json and a FAILED.json written.
    """
    if response is None:
        return None
    try:
        if math.isfinite(float(res.get(response))):
            return None
    except (TypeError, ValueError):
        pass
    info = {"kind": "nonfinite_response", "message": f"response {response!r} is {res.get(response)!r}",
            "run_id": res.get("run_id"), "seed": res.get("seed")}
    rdir = Path(str(res.get("run_dir", "")))
    if res.get("run_dir") and (rdir / "result.json").is_file():
        (rdir / "result.json").replace(rdir / "result.nonfinite.json")
        write_json_atomic(info, rdir / "FAILED.json")
    return {**info, "cached": bool(res.get("cached"))}


def read_json_object(path: Path, what: str) -> dict:
    """A campaign JSON file that must hold an object; ValueError naming it and what to do otherwise."""
    try:
        data = json.loads(path.read_text())
    except (UnicodeDecodeError, ValueError) as exc:
        raise ValueError(f"{path}: the campaign's {what} is unreadable ({exc}); it is not a file barleydem "
                            f"wrote, or it was damaged: restore it, or move it away to start this folder "
                            f"afresh (finished runs in runs/ are kept and reused)") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: the campaign's {what} is not a JSON object; restore it or move it away")
    return data
