"""Virtual tests: each owns its parameters, renders its inputs and reads its responses."""
from __future__ import annotations

from .base import VirtualTest

_REGISTRY: dict[str, str] = {
    "repose": "barleydem.virtual.repose:ReposeTest",
    "repose-packing": "barleydem.virtual.repose:ReposePackingTest",
    "bend": "barleydem.virtual.bend:BendTest",
}


def get_test(name: object) -> VirtualTest:
    """The virtual test called ``name``."""
    import importlib

    if name not in _REGISTRY:
        raise KeyError(f"unknown test {name!r}; known tests: {', '.join(_REGISTRY)}")
    mod, cls = _REGISTRY[name].split(":")
    return getattr(importlib.import_module(mod), cls)()


__all__ = ["VirtualTest", "get_test"]
