"""The accuracy figures tests hold, from one registry beside the tests (tests/figures.toml):
each with its measured value and a two-sided band, measured x (1 -/+ `margin`) widened to at
least `min_halfwidth` either side, so a figure that moves either way fails its test until
the registry says so.

    from tests.figure_bands import check
    check("sim_in_loop.manoeuvre.world_m_rms", value)

Re-measure: `FIGURES_MEASURE=1 python -m pytest TESTS` records every checked value into
tests/figures_measured.json (asserting nothing); copy the ones that moved for a reason into
tests/figures.toml, with that reason in the commit.
"""

from __future__ import annotations

import json
import os
import tomllib
from pathlib import Path

REGISTRY_PATH = Path(__file__).with_name("figures.toml")
MEASURED_PATH = Path(__file__).with_name("figures_measured.json")
REGISTRY: dict[str, dict] = tomllib.loads(REGISTRY_PATH.read_text())["figure"]


def band(name: str) -> tuple[float, float]:
    """(low, high) of a registered figure."""
    e = REGISTRY[name]
    half = max(abs(e["measured"]) * e["margin"], e.get("min_halfwidth", 0.0))
    return e["measured"] - half, e["measured"] + half


def check(name: str, value: float) -> None:
    """Assert `value` lies in the band of figure `name` (or record it when re-measuring)."""
    if name not in REGISTRY:
        raise KeyError(f"figure {name!r} is not in tests/figures.toml; register it there")
    if os.environ.get("FIGURES_MEASURE"):
        seen = json.loads(MEASURED_PATH.read_text()) if MEASURED_PATH.is_file() else {}
        seen[name] = float(value)
        MEASURED_PATH.write_text(json.dumps(seen, indent=1, sort_keys=True) + "\n")
        return
    e, (lo, hi) = REGISTRY[name], band(name)
    assert lo <= value <= hi, (
        f"{name} = {value:.6g} {e['unit']} lies outside its band [{lo:.6g}, {hi:.6g}] "
        f"(measured {e['measured']:g}, margin {e['margin']:g}, {e['profile']} profile): if "
        "the change is meant, re-measure (FIGURES_MEASURE=1) and update tests/figures.toml"
    )
