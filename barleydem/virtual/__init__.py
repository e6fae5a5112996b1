"""Virtual tests: each owns its parameters, renders its inputs and reads its responses.

Tests are found by name in one registry (:func:`register_test`, :func:`get_test`), the
same style as the engines' (:func:`barleydem.engines.register_engine`).
"""
from __future__ import annotations

from ..registry import Registry
from .base import VirtualTest

#: test name -> VirtualTest subclass, or ``"module:Class"`` imported when first used
_REGISTRY = Registry("test", {
    "repose": "barleydem.virtual.repose:ReposeTest",
    "repose-packing": "barleydem.virtual.repose:ReposePackingTest",
    "bend": "barleydem.virtual.bend:BendTest",
})


def register_test(name: str, cls: type | str) -> None:
    """Make ``get_test(name)`` return ``cls()`` (a VirtualTest subclass, or ``"module:Class"``)."""
    _REGISTRY.register(name, cls)


def known_tests() -> list[str]:
    """Names of every registered test."""
    return _REGISTRY.names()


def get_test(name: object) -> VirtualTest:
    """The virtual test called ``name``."""
    return _REGISTRY.make(name)


__all__ = ["VirtualTest", "get_test", "register_test", "known_tests"]
