"""The two names of each model on the command line: ``bend`` is ``flexible``, ``repose`` is ``rigid``.

``run`` and ``params --test`` name the virtual test (bend, repose); ``calibrate``, ``synth`` and
``diagnose`` name the model (flexible, rigid).  Every one of them takes either name:
:class:`AliasChoice` accepts the other name and hands the command its own.

The options that name a scenario and override its values are declared here once
(:func:`scenario_option`, :func:`set_option`), for every command that takes them.
"""
from __future__ import annotations

from typing import Mapping

import click

from barleydem.fields import did_you_mean

#: model (calibrate / synth / diagnose) -> virtual test (run / params)
TEST_OF_MODE = {"flexible": "bend", "rigid": "repose"}
MODE_OF_TEST = {t: m for m, t in TEST_OF_MODE.items()}


class AliasChoice(click.Choice):
    """A choice of ``names`` that also takes ``aliases`` (alias -> name) and returns the name.

    A value that is neither gets the allowed names and the closest one ("did you mean").
    """

    def __init__(self, names, aliases: Mapping[str, str]):
        self.names = list(names)
        self.aliases = {a: n for a, n in aliases.items() if n in self.names}
        super().__init__([*self.names, *self.aliases])

    def convert(self, value, param, ctx):
        if isinstance(value, str) and value in self.aliases:
            return self.aliases[value]
        if value in self.names:
            return value
        shown = ", ".join(f"{n} ({a})" if a else n for n, a in
                          ((n, next((a for a, m in self.aliases.items() if m == n), "")) for n in self.names))
        self.fail(f"{value!r} is not one of {shown}{did_you_mean(value, self.choices)}", param, ctx)


def test_choice(tests) -> AliasChoice:
    """Virtual test names (bend, repose, ...), with the model names as aliases."""
    return AliasChoice(tests, {m: t for m, t in TEST_OF_MODE.items()})


def mode_choice(modes) -> AliasChoice:
    """Model names (flexible, rigid), with the virtual test names as aliases."""
    return AliasChoice(modes, MODE_OF_TEST)


def scenario_option(help: str):
    """The ``--scenario NAME|FILE`` option (parameter ``scenario_name``) with this help."""
    return click.option("--scenario", "scenario_name", metavar="NAME|FILE", help=help)


def set_option(help: str):
    """The repeatable ``--set NAME=VALUE`` option (parameter ``overrides``) with this help."""
    return click.option("--set", "overrides", multiple=True, metavar="NAME=VALUE", help=help)
