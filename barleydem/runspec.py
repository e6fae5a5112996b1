"""A run = (virtual test, parameters, seed, template hash, engine and version).

Its id is the SHA-256 of the canonical JSON (sorted keys, no whitespace), so the same
run always lands in the same folder and a finished one is never run twice.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from typing import Any, Mapping

from . import __version__


@dataclass(frozen=True)
class RunSpec:
    """Everything that determines one engine run."""

    test: str
    params: Mapping[str, Any]
    seed: int
    template_hash: str
    engine: str
    engine_version: str
    barleydem_version: str = __version__
    requires: Mapping[str, str] = field(default_factory=dict)

    @classmethod
    def create(cls, test, params: Any, seed: int, engine_version: str) -> "RunSpec":
        """Build the spec of a run of virtual test ``test`` with a params dataclass.

        The run ids of the test's prerequisites (same seed and engine) are part of it, so
        a run's id changes whenever a run it starts from changes.
        """
        from .virtual import get_test

        requires = {pre.test: cls.create(get_test(pre.test), pre.params, seed, engine_version).run_id
                    for pre in test.prerequisites(params)}
        return cls(test.name, _plain(dataclasses.asdict(params)), int(seed), test.template_hash(),
                   test.engine, engine_version, requires=requires)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (the content of ``spec.json``); ``requires`` only when not empty,
        so the ids of runs without prerequisites are those of earlier versions."""
        d = dataclasses.asdict(self)
        d["params"] = dict(self.params)
        if d["requires"]:
            d["requires"] = dict(self.requires)
        else:
            del d["requires"]
        return d

    def canonical(self) -> str:
        """Canonical JSON text."""
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))

    @property
    def run_id(self) -> str:
        """First 16 hex digits of the SHA-256 of the canonical JSON."""
        return hashlib.sha256(self.canonical().encode()).hexdigest()[:16]


def _plain(d: Mapping[str, Any]) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}
