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

from barleydem.campaign.records import StageResult
from barleydem.failures import NonFiniteResponse

if TYPE_CHECKING:  # pandas is imported where it is used: the runner (and the CLI) import this module
    import pandas as pd

log = logging.getLogger(__name__)

__all__ = ["RESULT_KEYS", "RUN_FACTS", "design_frame", "results_rows", "read_results", "merge_results",
           "write_csv_atomic", "write_text_atomic", "write_json_atomic", "record_policy", "demote_nonfinite",
           "read_json_object", "retire_stale", "umask_mode"]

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
    """results.csv as a table; an absent, empty or header-only file is an empty table.

    A damaged file (bytes that are not text, a row cut short, bookkeeping columns that are missing
    or not integers) is an empty table too, with a warning naming it: the table is a view of the
    run folders, and every stage the campaign replays writes its rows again from them.
    """
    import pandas as pd

    if not path.is_file() or path.stat().st_size == 0:
        return pd.DataFrame()
    try:
        df = pd.read_csv(path, dtype={"run_id": str}, encoding="utf-8", on_bad_lines="error")
        if not df.empty:
            missing = [c for c in RESULT_KEYS if c not in df.columns]
            if missing:
                raise ValueError(f"no column {missing[0]!r}")
            for c in ("point", "replicate", "attempt", "seed"):
                col = pd.to_numeric(df[c], errors="raise")
                if not (col == col.round()).all():
                    raise ValueError(f"column {c!r} holds a value that is not an integer")
                df[c] = col.astype("int64")
            if not df["run_id"].astype(str).str.fullmatch(r"[0-9a-f]{16}").all():
                raise ValueError("column 'run_id' holds a value that is not a run id")
            df["stage"] = df["stage"].astype(str)
        return df
    except pd.errors.EmptyDataError:
        return pd.DataFrame()
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        log.warning("%s is damaged (%s: %s); it is rebuilt from the run folders as the stages are replayed",
                    path, type(exc).__name__, exc)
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


def current_umask() -> int:
    """The process's umask (read from /proc where there is one: setting it to read it races with threads)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    old = os.umask(0o022)
    os.umask(old)
    return old


def umask_mode(fd_or_path, directory: bool = False) -> None:
    """Give a file made by ``tempfile`` (mode 0600, or 0700 for a folder) the mode an ordinary
    ``open`` would (0666 / 0777 less the umask), so a group sharing the store can read it."""
    mode = (0o777 if directory else 0o666) & ~current_umask()
    if isinstance(fd_or_path, int):
        os.fchmod(fd_or_path, mode)
    else:
        os.chmod(fd_or_path, mode)


def atomic_write(path: Path, write) -> None:
    """Call ``write(fh)`` on a temporary file beside ``path``, then rename it over ``path`` (never half-written)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        umask_mode(fd)
        # a character UTF-8 cannot hold (a file name's undecodable byte, kept by Python as a
        # surrogate) is written as its escape, so the file stays readable text
        with os.fdopen(fd, "w", encoding="utf-8", errors="backslashreplace") as fh:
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
            history = json.loads(path.read_text()).get("history", [])
            if not isinstance(history, list) or not all(isinstance(h, dict) for h in history):
                raise TypeError("its history is not a list of objects")
        except (OSError, ValueError, AttributeError, TypeError) as exc:
            log.warning("%s is unreadable (%s); the policy history starts again", path, exc)
            history = []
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


def demote_nonfinite(res: Mapping[str, Any], response: str | None, rdir: Path | None = None) -> dict[str, Any] | None:
    """The failure record of a result without a finite target ``response`` (None if it has one).

    The runner refuses such results; a run folder of an older version may hold one: its
    result.json in ``rdir`` (the folder the caller read it from, never a path named inside the
    record) is moved to result.nonfinite.json and a FAILED.json written.
    """
    if response is None:
        return None
    try:
        if math.isfinite(float(res.get(response))):
            return None
    except (TypeError, ValueError):
        pass
    info = {"kind": NonFiniteResponse.kind, "message": f"response {response!r} is {res.get(response)!r}",
            "run_id": res.get("run_id"), "seed": res.get("seed")}
    if rdir is not None and (rdir / "result.json").is_file():
        (rdir / "result.json").replace(rdir / "result.nonfinite.json")
        write_json_atomic(info, rdir / "FAILED.json")
    return {**info, "cached": bool(res.get("cached"))}


def retire_stale(root: Path, stages: Sequence[str]) -> list[Path]:
    """Move the design CSVs of stages not in ``stages``, and their rows of results.csv, to
    ``<root>/superseded/<time>/`` (the rows as ``results.csv`` there); the files written there."""
    root = Path(root)
    keep = set(stages)
    stale = sorted(p for p in (root / "designs").glob("*.csv") if p.stem not in keep)
    results = read_results(root / "results.csv")
    old_rows = results[~results["stage"].isin(keep)] if not results.empty else results
    if not stale and old_rows.empty:
        return []
    dest = root / "superseded" / time.strftime("%Y%m%d-%H%M%S")
    (dest / "designs").mkdir(parents=True, exist_ok=True)
    moved = []
    if not old_rows.empty:
        write_csv_atomic(old_rows, dest / "results.csv")
        write_csv_atomic(results[results["stage"].isin(keep)], root / "results.csv")
        moved.append(dest / "results.csv")
    for p in stale:
        p.replace(dest / "designs" / p.name)
        moved.append(dest / "designs" / p.name)
    return moved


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
