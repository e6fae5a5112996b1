"""Golden outputs of whole-behaviour runs: fake-engine calibrations and ``barleydem analyze``.

Used by ``tests/golden/regenerate.py`` (writes the golden copies, run deliberately) and by
``tests/test_golden.py`` (compares fresh output with them).  Both call the same functions,
so a golden file is exactly what these functions return on the code it was made from.

Normalisation (what differs from one run to the next, or from machine to machine, and
carries no behaviour):

``calibration.json``
    dropped: ``wall_s``, ``engine_wall_s_total``, ``engine_cpu_s_total``, ``active_wall_s`` and each
    ``stage_summaries.*.wall_s`` (timings); ``scenario.source`` is replaced by the
    scenario file's name (the file lives in a temporary folder); the plan's cost of a run
    measured by the pilot (``plan.run_cost_s``, ``plan.cpu_h``) and every "N CPU-s" /
    "N CPU-h" in the messages and the final message become ``<cpu>`` (timings).
``results.csv``
    dropped columns ``wall_s`` and ``engine_cpu_s`` (timings).
``report.md``
    the source path, the per-stage wall-time column and the timing numbers of the
    totals line are replaced by ``<source>`` / ``<s>``; CPU costs as in ``calibration.json``.
``analyze`` output
    the absolute path of the table is replaced by ``tests/data/doe/NAME``.

Everything else (run ids, seeds, every response, every ANOVA number, every message) is
compared exactly.
"""
from __future__ import annotations

import io
import json
import re
from pathlib import Path

import pandas as pd
from click.testing import CliRunner

TESTS = Path(__file__).resolve().parent
GOLDEN = TESTS / "golden"
FAKE = TESTS / "data" / "scenarios" / "fake-plane.toml"
DOE = TESTS / "data" / "doe"

#: campaign name -> ([params] lines replacing the file's own, target or None, [calibration] lines)
CAMPAIGNS: dict[str, tuple[str, float | None, str]] = {
    "fake-plane": ("", None, ""),                                   # calibrated, 3 factors (Box-Behnken)
    "fake-plane-2f": ("cc = 0.0\n", None, ""),                      # calibrated, 2 factors (face-centred 3^2)
    "fake-flat": ("ca = 0.0\ncb = 0.0\ncc = 0.0\ncaa = 0.0\nnoise_sd = 1.0\n", None, ""),  # no effect
    "fake-far": ("", 500.0, ""),                                    # outside_box after screening
    "fake-saturating": ("caa = -6.0\nca = 12.0\ncb = 0.0\ncc = 0.0\n", 16.5, "path_max_steps = 8\n"),
}

#: golden name -> analyze arguments (the table first)
ANALYZE: dict[str, list[str]] = {
    "bbd3": ["bbd3_5centres.csv", "-r", "angle"],
    "bbd3_reduced": ["bbd3_5centres.csv", "-r", "angle", "--reduced"],
    "pb12_6": ["pb12_6factors.csv", "-r", "angle"],
    "pb12_5_seeds": ["pb12_5factors_3seeds.csv", "-r", "max_load"],
    "pb12_5_seeds_reduced": ["pb12_5factors_3seeds.csv", "-r", "max_load", "--reduced", "--alpha", "0.1"],
    "montgomery_interaction": ["montgomery_2x2_5centres.csv", "-r", "yield", "--model", "interaction",
                               "--levels", "time=30:40,temp=150:160"],
}


#: numbers in a golden text agree when within this relative (or, near zero, absolute) tolerance,
#: or within one unit of the last digit printed: the same code on another CPU or BLAS build
#: differs in the last digits of least-squares sums (1e-14 relative), an optimiser's stopping
#: point carries that to ~1e-9, and a number printed to 6 digits can round the other way
REL_TOL, ABS_TOL = 1e-6, 1e-9
_NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")
#: run ids and other 16-hex-digit hashes of a run's exact parameters (they follow the last digits)
_HASH = re.compile(r"(?<![\w.])(?=[0-9]*[a-f])[0-9a-f]{16}(?![\w.])")


def _tokens(text: str) -> tuple[list[str], list[str]]:
    masked = _HASH.sub("<hash>", text)
    return _NUMBER.split(masked), _NUMBER.findall(masked)


def _last_digit(tok: str) -> float:
    """One unit of the last digit of a printed decimal (``0.619385`` -> 1e-6, ``2.5e-05`` -> 1e-6; 0 for an integer)."""
    mant, _, exp = tok.lower().partition("e")
    if "." not in mant and not exp:
        return 0.0  # an integer (a count, a seed) compares exactly
    decimals = len(mant.split(".")[1]) if "." in mant else 0
    return 10.0 ** (-decimals + (int(exp) if exp else 0))


def difference(text: str, want: str) -> str | None:
    """None when ``text`` equals ``want`` but for numbers within the tolerance above and run
    hashes; else where they first differ."""
    if text == want:
        return None
    (ws, wn), (gs, gn) = _tokens(want), _tokens(text)
    if ws != gs or len(wn) != len(gn):
        k = next((i for i, (a, b) in enumerate(zip(ws, gs)) if a != b), min(len(ws), len(gs)))
        return (f"text differs near {ws[k][:80]!r} (golden) / {gs[k][:80]!r} (fresh)"
                if k < min(len(ws), len(gs)) else "a different number of fields")
    for i, (ta, tb) in enumerate(zip(wn, gn)):
        if _last_digit(ta) == 0.0 and _last_digit(tb) == 0.0:
            if ta != tb:
                return f"integer {i} differs: {ta} (golden) / {tb} (fresh), after {ws[i][-60:]!r}"
            continue
        a, b = float(ta), float(tb)
        tol = max(REL_TOL * max(abs(a), abs(b)), ABS_TOL, 1.01 * max(_last_digit(ta), _last_digit(tb)))
        if not abs(a - b) <= tol:
            return f"number {i} differs: {ta} (golden) / {tb} (fresh), after {ws[i][-60:]!r}"
    return None


def fake_variant(folder: Path, name: str, params: str = "", target: float | None = None,
                 calibration: str = "") -> Path:
    """A copy of fake-plane named ``name`` in ``folder``: given ``[params]`` / ``[calibration]`` lines
    replace the file's own, ``target`` the target value."""
    text = FAKE.read_text().replace('name = "fake-plane"', f'name = "{name}"')
    for line in (params + calibration).splitlines():  # a given key replaces the file's own
        text = re.sub(rf"(?m)^{line.split('=')[0].strip()} = .*\n", "", text)
    text = text.replace("[params]\n", "[params]\n" + params)
    if target is not None:
        text = text.replace("value = 20.0", f"value = {target!r}")
    text = text.replace("[calibration]\n", "[calibration]\n" + calibration)
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


def scenario_file(name: str, folder: Path) -> Path:
    """Write the golden campaign ``name``'s scenario into ``folder``."""
    params, target, calibration = CAMPAIGNS[name]
    return fake_variant(folder, name, params, target, calibration)


def run_campaign(name: str, folder: Path) -> dict[str, str]:
    """Run the fake campaign ``name`` in ``folder`` through the CLI; its normalised outputs.

    The fake test and engine must be registered (``fake_engine.install``).
    """
    from barleydem.cli import main

    sc = scenario_file(name, folder)
    camp = folder / "camp"
    r = CliRunner().invoke(main, ["calibrate", "rigid", "--scenario", str(sc), "--campaign", str(camp),
                                  "--jobs", "2"], catch_exceptions=False)
    if r.exit_code not in (0, 3):
        raise RuntimeError(f"campaign {name} exited {r.exit_code}: {r.output}")
    return {"calibration.json": normalise_calibration((camp / "calibration.json").read_text()),
            "results.csv": normalise_results((camp / "results.csv").read_text()),
            "report.md": normalise_report((camp / "report.md").read_text(), str(sc))}


def normalise_calibration(text: str) -> str:
    """``calibration.json`` without timings and with the scenario file's name as its source."""
    cal = json.loads(text)
    for key in ("wall_s", "engine_wall_s_total", "engine_cpu_s_total", "active_wall_s"):
        cal.pop(key, None)
    for summary in cal.get("stage_summaries", {}).values():
        summary.pop("wall_s", None)
    cal["scenario"]["source"] = Path(cal["scenario"]["source"]).name
    plan = cal.get("plan") or {}
    if str(plan.get("cost_from", "")).startswith("the pilot"):
        plan["run_cost_s"] = plan["cpu_h"] = "<cpu>"
    cal["messages"] = [_cpu(m) for m in cal.get("messages", [])]
    if "message" in cal:
        cal["message"] = _cpu(cal["message"])
    return json.dumps(cal, indent=2, sort_keys=True) + "\n"


def _cpu(text: str) -> str:
    """Measured CPU costs replaced by ``<cpu>``."""
    return re.sub(r"[-+0-9.e]+ (CPU-s|CPU-h|engine CPU-hours)", r"<cpu> \1", text)


def normalise_results(text: str) -> str:
    """``results.csv`` without the timing columns."""
    df = pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False)
    return df.drop(columns=[c for c in ("wall_s", "engine_cpu_s") if c in df.columns]).to_csv(index=False)


def normalise_report(text: str, source: str) -> str:
    """``report.md`` without timings and paths."""
    text = text.replace(source, "<source>")
    text = re.sub(r"(?m)^(\| \d\d_\w+ \| .* \| )[0-9.]+ \|$", r"\1<s> |", text)
    text = re.sub(r"engine wall time over all runs \S+ s, engine CPU \S+ s; this invocation \S+ s",
                  "engine wall time over all runs <s> s, engine CPU <s> s; this invocation <s> s", text)
    text = re.sub(r"runs in progress over all invocations \S+ s", "runs in progress over all invocations <s> s", text)
    return _cpu(text)


def run_analyze(name: str, as_json: bool) -> str:
    """``barleydem analyze`` output of the golden case ``name`` (path normalised)."""
    from barleydem.cli import main

    table, *rest = ANALYZE[name]
    args = ["analyze", str(DOE / table), *rest] + (["--json"] if as_json else [])
    r = CliRunner().invoke(main, args, catch_exceptions=False)
    if r.exit_code != 0:
        raise RuntimeError(f"analyze {name} exited {r.exit_code}: {r.output}")
    return r.output.replace(str(DOE), "tests/data/doe")


def golden_files() -> list[str]:
    """Relative names of every golden file of this module (under tests/golden/)."""
    out = [f"campaigns/{c}/{f}" for c in CAMPAIGNS for f in ("calibration.json", "results.csv", "report.md")]
    out += [f"analyze/{a}.{ext}" for a in ANALYZE for ext in ("txt", "json")]
    return out
