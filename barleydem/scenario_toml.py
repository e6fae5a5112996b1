"""A loaded scenario written back as TOML: the frozen copy a campaign keeps.

A scenario file with a ``base`` depends on other files; a campaign must not, so it freezes
such a scenario fully resolved (every table explicit).  Kept apart from
:mod:`barleydem.scenario` (which reads files) because it only writes.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import tomli_w

__all__ = ["to_toml", "frozen_text"]


def to_toml(sc) -> str:
    """The fully resolved scenario as TOML text (every table explicit, no ``base``).

    Loading the text gives a scenario with the same values (and the same campaign hash).

    Parameters
    ----------
    sc : barleydem.scenario.Scenario
        A loaded scenario.

    Returns
    -------
    str
        TOML with the tables scenario, params, factors, target (when set), calibration, machine.
    """
    def plain(v):
        return list(v) if isinstance(v, tuple) else v

    doc: dict[str, Any] = {"scenario": {"name": sc.name, "test": sc.test, "description": sc.description},
                           "params": {k: plain(v) for k, v in dataclasses.asdict(sc.params).items()}}
    factors = {}
    for f in sc.factors:
        factors[f.id] = {"param": f.param, "low": f.low, "high": f.high, "label": f.label}
    if factors:
        doc["factors"] = factors
    if sc.target is not None:
        doc["target"] = {k: plain(v) for k, v in dataclasses.asdict(sc.target).items()}
    doc["calibration"] = {k: plain(v) for k, v in dataclasses.asdict(sc.calibration).items()}
    doc["machine"] = dataclasses.asdict(sc.machine)
    return tomli_w.dumps(doc)


def frozen_text(sc) -> str:
    """What a campaign freezes as its ``scenario.toml``: the file itself, or resolved.

    A file without a base is copied as written (comments kept); a file with a base is
    written fully resolved, so that the copy does not depend on the base files.

    Parameters
    ----------
    sc : barleydem.scenario.Scenario
        A loaded scenario (``sc.bases`` lists its base chain).
    """
    if not sc.bases:
        try:
            return Path(sc.source).read_text()
        except OSError:
            return to_toml(sc)
    chain = " -> ".join((sc.source, *sc.bases))
    return f"# resolved from the base chain {chain}\n" + to_toml(sc)
