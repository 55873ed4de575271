"""A run's own accuracy checks: is its energy ledger closed well enough to trust it?

The energy residual (input - losses - stored - delivered, :mod:`cosim.ledger`)
is what the blocks' integration and the coupling failed to account for.  It is
judged relative to the energy the run drew on (``Balance.sources_J``; when that
is zero or negative, relative to the largest energy term):

* up to :data:`WARN_RELATIVE_RESIDUAL` (0.5 %): ``ok``;
* up to :data:`FAIL_RELATIVE_RESIDUAL` (5 %): ``warn`` -- the run says so loudly;
* above: ``fail`` -- the command line exits 3 without results unless the user
  accepts inaccurate results explicitly (``--accept-inaccurate``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

WARN_RELATIVE_RESIDUAL = 5e-3
FAIL_RELATIVE_RESIDUAL = 5e-2


@dataclass
class Accuracy:
    relative_residual: float | None  # residual / energy drawn on; None when nothing moved
    status: str                      # "ok" | "warn" | "fail"
    messages: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"relative_residual": self.relative_residual, "status": self.status, "messages": self.messages,
                "warn_above": WARN_RELATIVE_RESIDUAL, "fail_above": FAIL_RELATIVE_RESIDUAL}


def assess(balance, step_s: float) -> Accuracy:
    """The accuracy of a finished run from its energy balance."""
    relative = balance.relative_residual
    if relative is None:
        largest = float(balance.terms["energy_J"].abs().max()) if len(balance.terms) else 0.0
        relative = balance.residual_J / largest if largest > 0 else None
    if relative is None:
        return Accuracy(None, "ok")
    if not math.isfinite(relative):
        return Accuracy(relative, "fail", ["the energy balance is not finite"])
    size = abs(relative)
    if size <= WARN_RELATIVE_RESIDUAL:
        return Accuracy(relative, "ok")
    status = "warn" if size <= FAIL_RELATIVE_RESIDUAL else "fail"
    limit = WARN_RELATIVE_RESIDUAL if status == "warn" else FAIL_RELATIVE_RESIDUAL
    return Accuracy(relative, status, [
        f"energy residual {relative:+.2%} of the energy drawn on (above {limit:.1%}): the step "
        f"{step_s:g} s is too coarse or the coupling too weak for this case; try --step {step_s / 4:g}"
        + (" or --algorithm gauss-seidel with iterate groups" if status == "fail" else "")])
