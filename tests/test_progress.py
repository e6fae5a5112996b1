"""Progress display: a tqdm bar on a terminal, plain lines elsewhere (CI, logs)."""
from __future__ import annotations

import io

from barleydem.progress import RunStatus, StageProgress, is_terminal


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_plain_lines_when_not_a_terminal():
    out = io.StringIO()
    p = StageProgress(out, min_interval=0.0)
    assert p.tty is False and not is_terminal(out)
    for done in range(1, 5):
        p("01_pb", done, 4, None, {"cached": 1, "failed": 0})
    lines = out.getvalue().splitlines()
    assert len(lines) == 4 and "\r" not in out.getvalue() and "\x1b" not in out.getvalue()
    assert lines[1].startswith("[01_pb] 2/4 runs done, 1 cached, elapsed 00:00, ETA ")
    assert "failed" not in lines[1]                   # zero counts are not shown


def test_plain_lines_are_throttled_but_the_last_is_written():
    out = io.StringIO()
    p = StageProgress(out, min_interval=3600.0)
    for done in range(1, 11):
        p("02_path step 1", done, 10, None, {})
    lines = out.getvalue().splitlines()
    assert len(lines) == 2 and lines[-1].startswith("[02_path step 1] 10/10 runs done")


def test_a_bar_on_a_terminal():
    out = Terminal()
    p = StageProgress(out)
    assert p.tty is True
    for done in range(1, 5):
        p("03_bbd", done, 4, None, {"cached": 2})
    text = out.getvalue()
    assert "\r" in text and ("#" in text or "█" in text)   # redrawn in place, with a bar
    assert "4/4 runs" in text and "2 cached" in text
    assert not p._bars                                   # closed when the stage is done


def test_run_status_plain_and_terminal(tmp_path):
    run = tmp_path / "bend-abc"
    run.mkdir()
    log = run / "log.engine"
    log.write_text("BARLEYDEM_PROGRESS disp=0.1 load=1.5 peak=1.5 broken=0\n")
    out = io.StringIO()
    RunStatus(out)(log)
    assert out.getvalue() == "  [bend-abc] progress disp=0.1 load=1.5 peak=1.5 broken=0\n"
    term = Terminal()
    status = RunStatus(term)
    status(log)
    status.close()
    assert "[bend-abc] progress disp=0.1" in term.getvalue() and "\r" in term.getvalue()
    RunStatus(out)(tmp_path / "missing.log")           # never raises


def test_calibrate_prints_plain_progress_lines_in_a_log(counter, tmp_path):
    """Not on a terminal (CliRunner, CI): one plain line per update, the stage's last one included."""
    from click.testing import CliRunner

    import goldens
    from barleydem.cli import main

    sc = goldens.fake_variant(tmp_path, "fake-far", target=500.0)
    r = CliRunner().invoke(main, ["calibrate", "rigid", "--scenario", str(sc), "--campaign", str(tmp_path / "c"),
                                  "--jobs", "2"])
    assert r.exit_code == 3, r.output
    lines = [line for line in r.output.splitlines() if line.startswith("[01_pb]")]
    assert lines and lines[-1].startswith("[01_pb] 24/24 runs done, elapsed ") and "ETA" in lines[-1]
    assert "\r" not in r.output


def test_eta_leaves_out_runs_read_back_from_the_store(monkeypatch):
    """A resumed stage: 20 of 48 runs read back at once, then one run in 300 s.  The remaining 27
    runs take ~27 x 300 s (2:15:00), not 27 x 300 / 21 s as a rate counting the cached runs says."""
    import barleydem.progress as P

    clock = [1000.0]
    monkeypatch.setattr(P.time, "monotonic", lambda: clock[0])
    out = io.StringIO()
    p = StageProgress(out, min_interval=0.0)
    p("01_pb", 20, 48, None, {"cached": 20})
    clock[0] += 300.0
    p("01_pb", 21, 48, None, {"cached": 20})
    p("01_pb", 48, 48, None, {"cached": 48})        # a stage read back whole: nothing remains
    first, second, last = out.getvalue().splitlines()
    assert first.endswith("ETA ?")                  # nothing has run yet: no rate to go by
    assert second.rsplit("ETA ", 1)[1] in ("2:14:59", "2:15:00")
    assert last.endswith("ETA 00:00")


def test_terminal_bar_eta_leaves_out_cached_runs():
    from barleydem.progress import _StageBar

    bar = _StageBar(total=48, file=io.StringIO())
    bar.cached = 20
    bar.update(20)
    assert bar.format_dict["rate"] == 0.0           # tqdm shows "?" for the remaining time
    bar.start_t -= 300.0
    bar.update(1)
    assert abs(bar.format_dict["rate"] - 1 / 300.0) < 1e-4
    bar.close()
