"""Strict template rendering: no engine command can be injected, nothing missing or unused."""
from __future__ import annotations

from pathlib import Path

import pytest

from barleydem import scenario
from barleydem.virtual import templates
from barleydem.virtual import get_test
from barleydem.virtual.templates import TemplateError

GOLDEN = Path(__file__).parent / "golden"


def _tpl(tmp_path, text):
    (tmp_path / "t.in").write_text(text)
    return tmp_path


@pytest.mark.parametrize("bad", ["0.5\nshell rm -rf /", "1 & shell ls", "${x}", "a b", "#", float("nan"),
                                 float("inf"), None, [1, 2]])
def test_unsafe_values_are_refused(tmp_path, bad):
    d = _tpl(tmp_path, "variable a equal << a >>\n")
    with pytest.raises(TemplateError):
        templates.render("t.in", {"a": bad}, d)


def test_numbers_and_tokens_pass(tmp_path):
    d = _tpl(tmp_path, "x << a >> << b >> << c >> << d >>\n")
    assert templates.render("t.in", {"a": 0.1, "b": 7, "c": "epsd2", "d": True}, d) == "x 0.1 7 epsd2 yes\n"


def test_missing_and_unused_values_are_errors(tmp_path):
    d = _tpl(tmp_path, "x << a >>\n")
    with pytest.raises(TemplateError, match="missing values for a"):
        templates.render("t.in", {}, d)
    with pytest.raises(TemplateError, match="not used: b"):
        templates.render("t.in", {"a": 1, "b": 2}, d)


def test_engine_dollar_syntax_is_left_alone(tmp_path):
    d = _tpl(tmp_path, 'print "${p_x} $(v_a*2) {not jinja}"\n')
    assert templates.render("t.in", {}, d) == 'print "${p_x} $(v_a*2) {not jinja}"\n'


def test_rendered_repose_input_matches_golden_file(tmp_path):
    """Regenerate with ``python tests/golden/regenerate.py`` after a deliberate template change."""
    from barleydem.virtual.repose import packing_params

    sc = scenario.load("quick-rigid")
    name = get_test("repose").write_inputs(sc.params, 1, tmp_path)
    assert (tmp_path / name).read_text() == (GOLDEN / "repose_quick-rigid_seed1.liggghts").read_text()
    name = get_test("repose-packing").write_inputs(packing_params(sc.params), 1, tmp_path)
    assert (tmp_path / name).read_text() == (GOLDEN / "repose-packing_quick-rigid_seed1.liggghts").read_text()
    assert (tmp_path / "stem3.txt").read_text() == (GOLDEN / "repose_quick-rigid_stem3.txt").read_text()


@pytest.mark.parametrize("test_name", ["repose", "repose-packing"])
def test_every_parameter_is_echoed(tmp_path, test_name):
    sc = scenario.load("paper-rigid")
    test = get_test(test_name)
    text = (tmp_path / test.write_inputs(sc.params, 5, tmp_path)).read_text()
    for key in test.derived(sc.params):
        assert f'print "BARLEYDEM_PARAM {key} ${{p_{key}}}"' in text, key
