"""Regenerate the golden files (run deliberately, never from a test).

    python tests/golden/regenerate.py            # everything
    python tests/golden/regenerate.py templates  # only the rendered repose template
    python tests/golden/regenerate.py behaviour  # only the fake campaigns and analyze outputs
    python tests/golden/regenerate.py scenarios  # only the resolved values of the listed scenarios

The behaviour goldens (``campaigns/*``, ``analyze/*``) are produced by the functions of
``tests/goldens.py`` (see its docstring for what is normalised); ``tests/test_golden.py``
compares fresh output with them.  Regenerate them only after a deliberate change of
behaviour, and say so in the commit.
"""
from pathlib import Path
import shutil
import sys
import tempfile

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))


def templates() -> None:
    from barleydem import scenario
    from barleydem.virtual import get_test
    from barleydem.virtual.repose import packing_params

    with tempfile.TemporaryDirectory() as d:
        sc = scenario.load("quick-rigid")
        name = get_test("repose").write_inputs(sc.params, 1, Path(d))
        shutil.copy(Path(d) / name, HERE / "repose_quick-rigid_seed1.liggghts")
        name = get_test("repose-packing").write_inputs(packing_params(sc.params), 1, Path(d))
        shutil.copy(Path(d) / name, HERE / "repose-packing_quick-rigid_seed1.liggghts")
        shutil.copy(Path(d) / "stem3.txt", HERE / "repose_quick-rigid_stem3.txt")


def behaviour() -> None:
    import fake_engine
    import goldens

    fake_engine.install()
    for name in goldens.CAMPAIGNS:
        with tempfile.TemporaryDirectory() as d:
            out = goldens.run_campaign(name, Path(d))
        folder = HERE / "campaigns" / name
        folder.mkdir(parents=True, exist_ok=True)
        for fname, text in out.items():
            (folder / fname).write_text(text)
    folder = HERE / "analyze"
    folder.mkdir(exist_ok=True)
    for name in goldens.ANALYZE:
        (folder / f"{name}.txt").write_text(goldens.run_analyze(name, as_json=False))
        (folder / f"{name}.json").write_text(goldens.run_analyze(name, as_json=True))


def scenarios() -> None:
    """Resolved values and hashes of the scenarios listed in scenarios_resolved.json.

    First written from the flat files of commit 412b1c6 (before ``base``); rewrite only when a
    scenario's values change on purpose, so that run ids never change silently.
    """
    import dataclasses
    import json

    from barleydem import scenario
    from barleydem.campaign.identity import scenario_dict, scenario_hash

    path = HERE / "scenarios_resolved.json"
    root = HERE.parents[1]
    out = {}
    for rel in json.loads(path.read_text()):
        sc = scenario.load(str(root / rel))
        out[rel] = {"description": sc.description, "hash": scenario_hash(sc),
                    "machine": dataclasses.asdict(sc.machine), "scenario": scenario_dict(sc)}
    path.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    which = sys.argv[1:] or ["templates", "behaviour", "scenarios"]
    for w in which:
        {"templates": templates, "behaviour": behaviour, "scenarios": scenarios}[w]()
    print("golden files written to", HERE)
