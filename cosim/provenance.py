"""Where a parameter's value comes from: a field of its declaration, not a comment.

Every parameter a budget rests on carries one of three tags:

* ``DS``  -- a manufacturer's datasheet, with the document and its table or figure;
* ``SEC`` -- a secondary source (the thesis, a paper, an application note);
* ``EST`` -- an estimate, with the plausible range ``[low, high]`` (in the parameter's own
  unit) that :mod:`cosim.uncertainty` samples, and why it is estimated.

A block declares it with :func:`cosim.block.param`'s ``source=`` argument, e.g.
``param("leakage_A", 2e-6, "A", "leakage at 5.5 V", source=est(1e-6, 7e-6, "3-7 uA after
72 h in comparable datasheets"))``.  The parameter table of a report shows the tag, the
reference and the range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

KINDS = ("DS", "SEC", "EST")


@dataclass(frozen=True)
class Source:
    """The provenance of one parameter value (see the module docstring)."""

    kind: str
    reference: str
    low: float | None = None
    high: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"source kind {self.kind!r}: expected one of {', '.join(KINDS)}")
        if self.kind == "EST":
            if self.low is None or self.high is None or not _ordered(self.low, self.high):
                raise ValueError(
                    f"an EST source needs a finite range low <= high, got [{self.low}, {self.high}]"
                )
        elif self.low is not None or self.high is not None:
            raise ValueError(f"a {self.kind} source has no range (only EST ones do)")

    @property
    def range(self) -> tuple[float, float] | None:
        """``(low, high)`` in the parameter's unit for an estimate, else None."""
        if self.kind != "EST":
            return None
        assert self.low is not None and self.high is not None  # checked in __post_init__
        return self.low, self.high

    def label(self, unit: str = "") -> str:
        """One line for a parameter table: ``"EST 1e-06-7e-06 A: why"``, ``"DS doc, table 3"``."""
        if self.kind != "EST":
            return f"{self.kind} {self.reference}"
        unit = f" {unit}" if unit and unit != "1" else ""
        return f"EST {self.low:.3g}..{self.high:.3g}{unit}: {self.reference}"


def _ordered(low: float, high: float) -> bool:
    return math.isfinite(low) and math.isfinite(high) and low <= high


def ds(reference: str) -> Source:
    """A datasheet value: ``reference`` names the document and its table or figure."""
    return Source("DS", reference)


def sec(reference: str) -> Source:
    """A value from a secondary source (thesis, paper, application note)."""
    return Source("SEC", reference)


def est(low: float, high: float, reason: str) -> Source:
    """An estimate within ``[low, high]`` (the parameter's unit), and why it is estimated."""
    return Source("EST", reason, float(low), float(high))
