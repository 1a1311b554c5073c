"""Everything that scores against truth: one definition per figure (`evaluation.figures`),
mission scoring, telemetry and reports, the search experiment, the error budget and
dataset validation. It may import hw, synth, perception and control; only cli, benchmarks
and tests import it."""
