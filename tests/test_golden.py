"""Behaviour is unchanged: fresh fake-engine campaigns and analyze outputs equal the golden copies.

The golden files under tests/golden/ were written by ``python tests/golden/regenerate.py``
(see ``tests/goldens.py`` for what is normalised); a deliberate change of behaviour
regenerates them in the same commit.
"""
from __future__ import annotations

import pytest

import goldens


@pytest.mark.parametrize("name", list(goldens.CAMPAIGNS))
def test_fake_campaign_matches_golden(name, counter, tmp_path):
    fresh = goldens.run_campaign(name, tmp_path)
    for fname, text in fresh.items():
        want = (goldens.GOLDEN / "campaigns" / name / fname).read_text()
        assert text == want, f"{name}/{fname} differs from the golden copy"


@pytest.mark.parametrize("as_json", [False, True], ids=["text", "json"])
@pytest.mark.parametrize("name", list(goldens.ANALYZE))
def test_analyze_matches_golden(name, as_json):
    want = (goldens.GOLDEN / "analyze" / f"{name}.{'json' if as_json else 'txt'}").read_text()
    assert goldens.run_analyze(name, as_json) == want


def test_every_golden_file_exists():
    missing = [f for f in goldens.golden_files() if not (goldens.GOLDEN / f).is_file()]
    assert not missing, f"run python tests/golden/regenerate.py: missing {missing}"
