"""Virtual tests: each owns its parameters, renders its inputs and reads its responses.

Tests are found by name in one registry (:func:`register_test`, :func:`get_test`), the
same style as the engines' (:func:`barleydem.engines.register_engine`).
"""
from __future__ import annotations

import importlib

from .base import VirtualTest

#: test name -> VirtualTest subclass, or ``"module:Class"`` imported when first used
_REGISTRY: dict[str, type | str] = {
    "repose": "barleydem.virtual.repose:ReposeTest",
    "bend": "barleydem.virtual.bend:BendTest",
}


def register_test(name: str, cls: type | str) -> None:
    """Make ``get_test(name)`` return ``cls()`` (a VirtualTest subclass, or ``"module:Class"``)."""
    _REGISTRY[name] = cls


def known_tests() -> list[str]:
    """Names of every registered test."""
    return list(_REGISTRY)


def get_test(name: object) -> VirtualTest:
    """The virtual test called ``name``."""
    if name not in _REGISTRY:
        raise KeyError(f"unknown test {name!r}; known tests: {', '.join(_REGISTRY)}")
    cls = _REGISTRY[name]
    if isinstance(cls, str):
        mod, attr = cls.split(":")
        cls = getattr(importlib.import_module(mod), attr)
    return cls()


__all__ = ["VirtualTest", "get_test", "register_test", "known_tests"]
