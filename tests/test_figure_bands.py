"""The test figures' registry (tests/figure_bands.py) fails a figure that moves either way."""

import pytest

from tests import figure_bands
from tests.figure_bands import REGISTRY, band, check


def test_every_entry_says_what_it_is():
    for name, e in REGISTRY.items():
        assert {"measured", "margin", "unit", "profile", "test"} <= set(e), name
        assert 0 < e["margin"] < 1, name
        lo, hi = band(name)
        assert lo < e["measured"] < hi


def test_a_figure_outside_its_band_fails_on_either_side(monkeypatch):
    monkeypatch.delenv("FIGURES_MEASURE", raising=False)
    name = "analyze_fov.overlap.outward_share_pct"
    lo, hi = band(name)
    # 64.21 % with a 5 % margin, by hand
    assert (lo, hi) == pytest.approx((64.21 * 0.95, 64.21 * 1.05))
    check(name, 64.0)
    for bad in (lo - 0.01, hi + 0.01):
        with pytest.raises(AssertionError, match="outside its band"):
            check(name, bad)
    with pytest.raises(KeyError, match="register it"):
        check("no.such.figure", 1.0)


def test_measuring_records_instead_of_asserting(monkeypatch, tmp_path):
    monkeypatch.setenv("FIGURES_MEASURE", "1")
    monkeypatch.setattr(figure_bands, "MEASURED_PATH", tmp_path / "m.json")
    check("analyze_fov.overlap.outward_share_pct", 1.0)  # far outside: recorded, not failed
    assert '"analyze_fov.overlap.outward_share_pct": 1.0' in (tmp_path / "m.json").read_text()
