"""Progress display through tqdm: a bar on a terminal, plain lines when not (CI, logs).

:class:`StageProgress` is the campaign's progress callback (runs done per stage, cached
and failed counts, elapsed time and the remaining time from the rate of the runs that ran: runs
read back from the store take no time and do not count in that rate);
:class:`RunStatus` shows the last marker an engine run printed into its log (``barleydem
run``).  On a terminal each is a tqdm bar redrawn in place; elsewhere each update is one
line with the same text, at most one per ``min_interval`` seconds (and always the last).
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Mapping, TextIO

import click
from tqdm import tqdm

__all__ = ["StageProgress", "RunStatus", "is_terminal"]

#: the plain-line form of a stage's progress (tqdm's own fields)
STAGE_FORMAT = "{desc} {n_fmt}/{total_fmt} runs done{postfix}, elapsed {elapsed}, ETA {remaining}"
#: the bar form on a terminal
STAGE_BAR = "{desc} {bar} {n_fmt}/{total_fmt} runs{postfix} [{elapsed}<{remaining}]"


def fresh_rate(done: int, cached: int, elapsed: float, total: int | None = None) -> float | None:
    """Runs per second of the runs that ran (``done - cached``); 0 (tqdm prints ``?``) before one
    has; None (tqdm's own average: nothing remains) once the stage is done."""
    if total is not None and done >= total:
        return None
    fresh = done - cached
    return fresh / elapsed if fresh > 0 and elapsed > 0 else 0.0


class _StageBar(tqdm):
    """A tqdm bar whose rate (and so its remaining time) leaves out the runs read back from the store."""

    cached = 0

    @property
    def format_dict(self):
        d = super().format_dict
        d["rate"] = fresh_rate(self.n, self.cached, d["elapsed"], self.total)
        return d


def is_terminal(stream: TextIO) -> bool:
    """Whether ``stream`` is an interactive terminal."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class StageProgress:
    """Campaign progress callback: ``progress(stage, done, total, eta_s, counts)``.

    Parameters
    ----------
    stream : text stream, optional
        Where to write (default ``sys.stderr``).
    tty : bool, optional
        Force the bar (True) or the plain lines (False); default: ask the stream.
    min_interval : float
        Seconds between plain lines of one stage (the last line is always written).
    """

    def __init__(self, stream: TextIO | None = None, tty: bool | None = None, min_interval: float = 1.0) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = is_terminal(self.stream) if tty is None else tty
        self.min_interval = min_interval
        self._bars: dict[str, tqdm] = {}
        self._start: dict[str, float] = {}
        self._last = -math.inf

    def __call__(self, stage: str, done: int, total: int, eta_s: float | None = None,
                 counts: Mapping[str, int] | None = None) -> None:
        extra = ", ".join(f"{v} {k}" for k, v in (counts or {}).items() if v)
        if self.tty:
            self._bar(stage, done, total, extra, (counts or {}).get("cached", 0))
            return
        now = time.monotonic()
        start = self._start.setdefault(stage, now)
        if done < total and now - self._last < self.min_interval:
            return
        self._last = now
        cached = (counts or {}).get("cached", 0)
        line = tqdm.format_meter(done, total, now - start, prefix=f"[{stage}]", postfix=extra or None,
                                 bar_format=STAGE_FORMAT, rate=fresh_rate(done, cached, now - start, total))
        click.echo(line, file=self.stream)

    def _bar(self, stage: str, done: int, total: int, extra: str, cached: int) -> None:
        bar = self._bars.get(stage)
        if bar is None:
            bar = self._bars[stage] = _StageBar(total=total, desc=f"[{stage}]", file=self.stream, unit="run",
                                                bar_format=STAGE_BAR, dynamic_ncols=True, leave=True)
        bar.total, bar.cached = total, cached
        bar.set_postfix_str(extra, refresh=False)
        bar.update(done - bar.n)
        if done >= total:
            bar.close()
            del self._bars[stage]


class RunStatus:
    """``progress(log_path)`` of one engine run: the last ``BARLEYDEM_*`` marker of its log.

    Parameters
    ----------
    stream, tty
        As :class:`StageProgress`.
    """

    def __init__(self, stream: TextIO | None = None, tty: bool | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = is_terminal(self.stream) if tty is None else tty
        self._bar: tqdm | None = None

    def __call__(self, log_path: Path) -> None:
        from barleydem.engines.dumps import read_markers

        try:
            events = read_markers(log_path)["progress"]
        except Exception:  # noqa: BLE001 - a progress display must never kill a run
            return
        if not events:
            return
        name, kv = events[-1]
        text = f"[{Path(log_path).parent.name}] {name.lower()} " + " ".join(f"{k}={v}" for k, v in kv.items())
        if not self.tty:
            click.echo(f"  {text}", file=self.stream)
            return
        if self._bar is None:
            self._bar = tqdm(total=None, file=self.stream, bar_format="{desc} [{elapsed}]", leave=False)
        self._bar.set_description_str(text)

    def close(self) -> None:
        """End the terminal status line (no-op for plain lines)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
