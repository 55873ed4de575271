"""A run's own accuracy checks: is its energy ledger closed well enough to trust it?

The energy residual (input - losses - stored - delivered, :mod:`cosim.ledger`)
is what the blocks' integration and the coupling failed to account for.  It is
judged relative to the energy the run drew on (``Balance.sources_J``; when that
is zero or negative, relative to the largest energy term):

* up to :data:`WARN_RELATIVE_RESIDUAL` (0.5 %): ``ok``;
* up to :data:`FAIL_RELATIVE_RESIDUAL` (5 %): ``warn`` -- the run says so loudly;
* above: ``fail`` -- the command line exits 3 without results unless the user
  accepts inaccurate results explicitly (``--accept-inaccurate``).

The step: a run that estimated its figures' error (:mod:`cosim.error_estimate`, step
doubling, checked at half the step when it exceeds the tolerance) warns when the estimate
exceeds its tolerance, once, naming the figure, by how much and the remedy; or, when the
figure does not converge over the three steps, that its estimate is not reliable.  The
blocks' step checks (``Block.step_check``: how many integration steps fit in the
pendulum's fastest period at the run's top wheel speed) are kept as figures in the
summary, no longer a warning: a mode that carries no energy can be
unresolved without changing a figure (issue 25: WLTC's 5.9 steps per period, 0.05 % of
the harvest).

Ratings: a block whose law holds only within a rated range says when the run left it
(``Block.rating_check``: the supercapacitor charged above its rated voltage); that is a
warning too, since the figures past that point are not a real part's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

WARN_RELATIVE_RESIDUAL = 5e-3
FAIL_RELATIVE_RESIDUAL = 5e-2
CHECKS = {
    "residual": "energy ledger residual",
    "step": "step-doubling error estimate",
    "rating": "component rating",
}
"""The checks a run's accuracy comes from, by the key its causes carry, with their names."""


@dataclass
class Accuracy:
    relative_residual: float | None  # residual / energy drawn on; None when nothing moved
    status: str  # "ok" | "warn" | "fail"
    messages: list[str] = field(default_factory=list)
    step_checks: list[dict] = field(
        default_factory=list
    )  # per block: period, step, steps per period
    causes: list[dict] = field(default_factory=list)  # per message: its check and text
    error_estimate: dict | None = None  # the run's estimate (ErrorEstimate.as_dict)

    def add(self, check: str, message: str):
        """A problem found by ``check`` (one of :data:`CHECKS`): at least a warning."""
        self.messages.append(message)
        self.causes.append({"check": check, "message": message})
        self.status = "warn" if self.status == "ok" else self.status

    def as_dict(self) -> dict:
        return {
            "relative_residual": self.relative_residual,
            "status": self.status,
            "residual_status": residual_status(self.relative_residual),
            "messages": self.messages,
            "causes": self.causes,
            "warn_above": WARN_RELATIVE_RESIDUAL,
            "fail_above": FAIL_RELATIVE_RESIDUAL,
            "step_checks": self.step_checks,
            "error_estimate": self.error_estimate,
        }


def assess(balance, step_s: float, step_checks=(), ratings=(), estimate=None) -> Accuracy:
    """The accuracy of a finished run from its energy balance, the messages of the ratings
    it exceeded and its error estimate (:class:`cosim.error_estimate.ErrorEstimate`, or
    None); its blocks' step checks are kept as figures."""
    accuracy = _residual(balance, step_s)
    for message in ratings:
        accuracy.add("rating", message)
    accuracy.step_checks = list(step_checks)
    if estimate is not None:
        accuracy.error_estimate = estimate.as_dict()
        if estimate.exceeds:
            accuracy.add("step", estimate.message())
    return accuracy


def residual_status(relative: float | None) -> str:
    """``ok``, ``warn`` or ``fail``: the energy ledger's own verdict on its relative residual
    (None: nothing moved, ``ok``; not finite: ``fail``), apart from the other checks."""
    if relative is None:
        return "ok"
    if not math.isfinite(relative) or abs(relative) > FAIL_RELATIVE_RESIDUAL:
        return "fail"
    return "warn" if abs(relative) > WARN_RELATIVE_RESIDUAL else "ok"


def _residual(balance, step_s: float) -> Accuracy:
    relative = balance.relative_residual
    if relative is None:
        largest = float(balance.terms["energy_J"].abs().max()) if len(balance.terms) else 0.0
        relative = balance.residual_J / largest if largest > 0 else None
    status = residual_status(relative)
    if relative is None or status == "ok":
        return Accuracy(relative, "ok")
    accuracy = Accuracy(relative, status)
    if not math.isfinite(relative):
        accuracy.add("residual", "the energy balance is not finite")
        return accuracy
    limit = WARN_RELATIVE_RESIDUAL if status == "warn" else FAIL_RELATIVE_RESIDUAL
    accuracy.add(
        "residual",
        f"energy residual {relative:+.2%} of the energy drawn on (above {limit:.1%}): the step "
        f"{step_s:g} s is too coarse or the coupling too weak for this case; "
        f"try --step {step_s / 4:g}"
        + (" or --algorithm gauss-seidel with iterate groups" if status == "fail" else ""),
    )
    return accuracy
