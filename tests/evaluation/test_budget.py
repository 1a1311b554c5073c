"""The error budget's cases: ideal, each enabled source alone, all (the end-to-end run and
its figures: tests/synth/realism/test_realism_budget.py)."""

from evaluation.budget import cases_of
from synth.realism.profile import load_realism


def test_cases_are_ideal_each_source_alone_and_all():
    profile = load_realism("realistic")
    cases = cases_of(profile)
    enabled = profile.enabled_sources()
    assert list(cases) == ["ideal", *enabled, "all"] and len(enabled) >= 6
    assert cases["ideal"].enabled_sources() == ()
    for s in enabled:
        assert cases[s].enabled_sources() == (s,)
        assert getattr(cases[s], s) == getattr(profile, s)  # its numbers kept
    assert cases["all"] is profile
    assert list(cases_of(profile, ("lens",))) == ["ideal", "lens", "all"]
