"""A name -> implementation map, the one registry style of tests and engines.

An entry is an object to call (a class or a factory) or ``"module:attr"``, imported when
first used (so registering costs no import).  Imports nothing of barleydem.
"""
from __future__ import annotations

import importlib
from typing import Any, Callable

__all__ = ["Registry"]


class Registry:
    """Named factories of one kind (``"test"``, ``"engine"``).

    Parameters
    ----------
    kind : str
        Named in the error for an unknown name.
    entries : dict, optional
        Initial ``{name: factory or "module:attr"}``.
    """

    def __init__(self, kind: str, entries: dict[str, Callable | str] | None = None) -> None:
        self.kind = kind
        self._entries: dict[str, Callable | str] = dict(entries or {})

    def register(self, name: str, factory: Callable | str) -> None:
        """Make :meth:`make` ``(name, ...)`` call ``factory`` (or import ``"module:attr"`` first)."""
        self._entries[name] = factory

    def names(self) -> list[str]:
        """Every registered name, in registration order."""
        return list(self._entries)

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def make(self, name: Any, *args: Any) -> Any:
        """``factory(*args)`` of ``name``; KeyError naming the known names when unknown."""
        if name not in self._entries:
            raise KeyError(f"unknown {self.kind} {name!r}; known {self.kind}s: {', '.join(self._entries)}")
        factory = self._entries[name]
        if isinstance(factory, str):
            mod, attr = factory.split(":")
            factory = getattr(importlib.import_module(mod), attr)
        return factory(*args)
