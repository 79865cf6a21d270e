"""When a swept run counts as stable: the simulator's bounds plus a bound on max |E_r|.

A run is *stable* when the simulator did not stop it (``status == "ok"``: the state stayed
finite, |q'| <= 100 rad/s, |E_r| <= 5 m and |tau_j| <= 1e6 N m,
:class:`~predictive_control.simulator.DivergenceBounds`) **and** its max |E_r| over the
whole run stays <= 0.5 m. The extra bound catches the paper's bounded but useless
oscillation, and makes the verdict robust to round-off: on the 3DoF arm w_r = 600 1/m
swings with max |E_r| ~ 2 m and |tau| ~ 2e4 N m, and whether the speed bound trips before
10 s depends on the last bits (one run ended "ok" with max |E_r| = 1.93 m, another tripped
|q'| > 100 rad/s at 8.1 s), while w_r = 700 1/m stays at 0.13 m and 62 N m. 0.5 m is ten
times the paper's max error at the Table 3 settings (0.0493 m) and 42 % of the path radius
(1.2 m); the largest max |E_r| of a run that ends "ok" inside the paper's Table 6 ranges is
0.20 m (Delta t_a = 0.16 s).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ...sim.simulator import DivergenceBounds

DEFAULT_MAX_ERROR_M = 0.5
"""Extra stability bound on max |E_r| [m] (module docstring)."""


@dataclass(frozen=True)
class StabilityCriterion:
    """When a run counts as stable (module docstring).

    Attributes:
        max_error_m: Bound on max |E_r| over the run [m]; None keeps only the simulator's
            divergence bounds.
    """

    max_error_m: float | None = DEFAULT_MAX_ERROR_M

    def is_stable(self, row: Mapping[str, Any]) -> bool:
        """True if the run ended "ok" and (when known) its max |E_r| is within the bound."""
        if row.get("status") != "ok":
            return False
        if self.max_error_m is None or "max_error_m" not in row:
            return True
        e = row["max_error_m"]
        return e is not None and e <= self.max_error_m

    def describe(self, bounds: DivergenceBounds | None = None) -> str:
        """The criterion in words, with the simulator's divergence bounds (default ones)."""
        bounds = bounds or DivergenceBounds()
        text = (
            f"unstable = the simulator stopped the run (non-finite state, "
            f"|q'| > {bounds.max_speed:g} rad/s, |E_r| > {bounds.max_tracking_error_m:g} m or "
            f"|tau| > {bounds.max_torque:g} N m)"
        )
        if self.max_error_m is not None:
            text += f" or max |E_r| > {self.max_error_m:g} m over the run"
        return text
