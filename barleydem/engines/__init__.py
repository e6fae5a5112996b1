"""DEM engines run as subprocesses: LIGGGHTS (repose) and LAMMPS (bend).

Engines are found by name in one registry (:func:`register_engine`, :func:`get_engine`),
the same style as the virtual tests' (:func:`barleydem.virtual.register_test`).
"""
from __future__ import annotations

from typing import Callable

from ..registry import Registry
from .base import (Engine, EngineError, EngineFailed, EngineNotFound, EngineRun, EngineTimeout,
                   LostAtoms)

__all__ = ["Engine", "EngineError", "EngineFailed", "EngineNotFound", "EngineRun", "EngineTimeout",
           "LostAtoms", "get_engine", "register_engine", "engine_names"]

#: engine name -> factory ``f(executable) -> Engine``, or ``"module:Class"`` imported when first used
_REGISTRY = Registry("engine", {
    "liggghts": "barleydem.engines.liggghts:Liggghts",
    "lammps": "barleydem.engines.lammps:Lammps",
})


def register_engine(name: str, factory: Callable[[str], Engine] | str) -> None:
    """Make ``get_engine(name, executable)`` return ``factory(executable)``.

    Parameters
    ----------
    name : str
        Engine name (a virtual test's ``engine`` attribute).
    factory : callable or str
        An Engine subclass or any callable taking the executable, or ``"module:Class"``.
    """
    _REGISTRY.register(name, factory)


def engine_names() -> list[str]:
    """Names of every registered engine."""
    return _REGISTRY.names()


def get_engine(name: str, executable: str = "") -> Engine:
    """The engine called ``name`` (e.g. "liggghts" or "lammps")."""
    return _REGISTRY.make(name, executable)
