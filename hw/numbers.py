"""What a number read from JSON or TOML must be before arithmetic trusts it."""

from __future__ import annotations

import math
from typing import Any


def is_finite_number(v: Any) -> bool:
    """An int or float (not a bool, which Python counts as an int) that is finite."""
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
