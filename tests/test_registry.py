"""The one registry style of tests and engines."""
from __future__ import annotations

import pytest

from barleydem.engines import engine_names, get_engine, register_engine
from barleydem.registry import Registry
from barleydem.virtual import get_test, known_tests, register_test


def test_registry_calls_factories_and_imports_names_lazily():
    r = Registry("widget", {"path": "pathlib:PurePosixPath"})
    r.register("list", list)
    assert r.names() == ["path", "list"] and "list" in r and "nope" not in r
    assert str(r.make("path", "a", "b")) == "a/b"
    assert r.make("list", (1, 2)) == [1, 2]
    with pytest.raises(KeyError, match="unknown widget 'nope'; known widgets: path, list"):
        r.make("nope")


def test_tests_and_engines_register_the_same_way():
    import fake_engine

    fake_engine.install()
    assert {"repose", "bend", "fake"} <= set(known_tests())
    assert {"liggghts", "lammps", "fakedem"} <= set(engine_names())
    assert isinstance(get_test("fake"), fake_engine.FakeTest)
    eng = get_engine("fakedem", "/some/python")
    assert isinstance(eng, fake_engine.FakeEngine) and eng._requested == "/some/python"
    register_engine("fakedem-too", fake_engine.FakeEngine)
    register_test("fake-too", "fake_engine:FakeTest")
    assert isinstance(get_engine("fakedem-too"), fake_engine.FakeEngine)
    assert get_test("fake-too").name == "fake"
    with pytest.raises(KeyError, match="known tests: repose, repose-packing, bend"):
        get_test("no-such-test")
