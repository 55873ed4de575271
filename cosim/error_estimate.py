"""The error of a run's own figures, estimated by step doubling, and the step that meets a
tolerance.

A run at macro step h reports figures F(h): the harvested electrical energy, every term of
its energy ledger, the frames its node sent.  A coupling of order p leaves
F(h) = F* + C h^p + ..., so the same run at a coarser step r h gives, without knowing F*,

    err(h) = F(h) - F*  ~  (F(r h) - F(h)) / (r^p - 1)

(Richardson).  The run at r = 2 costs half the steps of the run itself.  When the run's
steps are odd in number the coarse run takes ceil(N / 2) steps over the same time (r just
under 2): the figures are compared at the same end time, never one step apart.

Relative errors: the harvest and the frames relative to their own value (an energy below
:data:`NEGLIGIBLE` of the energy drawn on, relative to that); a ledger term relative to the
energy the run drew on (:attr:`cosim.ledger.Balance.sources_J`, the scale
the ledger's residual is judged on too): a term of nanojoules next to a joule drawn on is
not a figure to hold to 0.1 %.  The run's estimate is the largest of them.

The coupling is first order today (issue 25: the harvest's error halves with the step):
:data:`COUPLING_ORDER`; every function takes the order as a parameter for a coupling of
higher order.

The pair (2h, h) is only right when the run at 2h is in the asymptotic range.  On WLTC it
is not: a quarter of the harvest arrives in one whip of the double pendulum (981 s), whose
fastest mode (2.95 ms) the 2 ms exchange samples less than twice a period; the 2 ms run
misses 11 % of that burst where the 1 ms run misses 2 %, and the pair puts the 1 ms run's
error at -2.6 % where it is -0.65 % (docs/accuracy.md).  So an estimate above the tolerance
is checked before it warns (:func:`checked`): a third run at h/2 gives the observed order
from 2h, h, h/2.  Converging at least at the coupling's order, the estimate is taken from
the pair (h, h/2), whose coarse run is then the one in range; converging slower (down to
half the order), from that pair at the observed order; slower still, or not monotonically,
the figure's error is not known from these runs, and the run says so ("not reliable")
instead of giving a number.

:func:`refine` chooses the step for a tolerance: the scenario's step if its (checked)
estimate is within it, else the step that each figure's error, at the order it was
estimated at (the observed one, when slower than the coupling's), predicts meets it; that
run is estimated in turn.  A tolerance that would need more than ``max_steps`` steps is
refused beforehand (one line); an estimate that is not reliable stops the refinement, and
the run says the tolerance is not met.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from .errors import ConfigError

if TYPE_CHECKING:
    from .run import RunResult

COUPLING_ORDER = 1
DEFAULT_TOLERANCE = 1e-2
"""The relative error a run is held to when nobody asked for one (``--tolerance``)."""
MAX_STEPS = 10**8
"""The most macro steps :func:`refine` runs for a tolerance (as the CLI's ``MAX_RUN_STEPS``)."""
MAX_REFINEMENTS = 12
"""The most steps :func:`refine` tries after the first (each at most half the one before:
4096x the steps); past them the last run is kept and its estimate warns."""
UNRELIABLE_HALVINGS = 1
"""How many times in a row :func:`refine` halves the step on an estimate that is not reliable
before it stops there, saying the tolerance is not met.  A coarse start can be outside the
asymptotic range (a 6 s drive from 4 ms: its harvest at 8, 4, 2 ms is 9.85, 9.82, 9.93 nJ;
from 2 ms it converges at order 1.9); a figure that does not converge at all costs the
check of the halved run, 4x the first run's steps, before the refinement stops."""
SAFETY = 0.9
"""The fraction of the tolerance :func:`refine` aims each figure's predicted error at, so
that the estimate at the predicted step (from other runs than the prediction) meets it."""
FIGURES = ("harvested_electrical_J", "tpms_frames_sent")
"""The metrics held to the tolerance relative to their own value (besides the ledger)."""
NOT_RELIABLE = "not reliable"
"""The basis of a figure whose error the runs at 2h, h, h/2 do not tell (its relative error nan)."""
AT_OBSERVED_ORDER = "runs at h and h/2, at the observed order"
"""The basis of a figure converging slower than the coupling's order, extrapolated at its own."""
MIN_ORDER = 0.5
"""The slowest convergence, as a fraction of the coupling's order, that a figure's estimate
is extrapolated at (its error then at most 3.4x F(h) - F(h/2) at order 1); slower is "not
reliable": at an observed order near 0 Richardson's factor 1 / (1 - 2^-q) has no bound (the
default chain at 400 km/h: its shaft energy's order 0.03 made a +37 % of a 2 % error)."""
NEGLIGIBLE = 1e-6
"""An energy figure smaller than this fraction of the energy the run drew on is judged on
that fraction instead of its own value: a bridge below its threshold "harvests" 1e-40 J of
round-off, whose relative error is noise, not a warning."""


@dataclass
class ErrorEstimate:
    """The estimated error of a run at ``step_s`` from a run at ``coarse_step_s``."""

    step_s: float
    coarse_step_s: float
    order: int
    tolerance: float
    figures: dict[str, dict[str, Any]]  # name -> value, coarse, error, relative, relative_to
    chosen: bool = False  # the step was chosen for the tolerance (else: the scenario's)
    tried_steps_s: list[float] = field(default_factory=list)  # every step run, coarsest first
    check_step_s: float | None = None  # the run at h/2 that checked the order (or None)
    unchecked_because: str | None = None  # why the run at h/2 could not be made (or None)

    @property
    def worst(self) -> tuple[str, float]:
        """(figure, relative error) of the figure with the largest relative error."""
        if not self.figures:
            return "", 0.0
        name = max(self.figures, key=lambda n: _magnitude(self.figures[n]["relative"]))
        return name, self.figures[name]["relative"]

    @property
    def relative(self) -> float:
        """The run's estimate: the largest relative error of its figures (nan if unknown)."""
        return abs(self.worst[1])

    @property
    def exceeds(self) -> bool:
        return not self.relative <= self.tolerance  # nan exceeds

    def message(self) -> str:
        """The warning when the estimate exceeds the tolerance: by how much, and the remedy;
        or that a figure's error is not known from the runs made (for a step chosen for the
        tolerance: that it was not met, and where the refinement stopped)."""
        found = self._found()
        return f"{self._unmet()}: {found}" if self.chosen else found

    def _unmet(self) -> str:
        why = (
            "its error estimate is not reliable"
            if math.isnan(self.relative)
            else f"its estimate still above it after {MAX_REFINEMENTS} refinements"
        )
        runs = ", ".join(f"{h:g}" for h in self.tried_steps_s)
        return (
            f"the tolerance {self.tolerance:.2g} asked for is NOT met: choosing the step stopped "
            f"at {self.step_s:g} s, {why} (runs at {runs} s)"
        )

    def _found(self) -> str:
        name, rel = self.worst
        figure = self.figures.get(name, {})
        if figure.get("basis") == NOT_RELIABLE:
            return self._unreliable(name, figure)
        to = figure.get("relative_to", "its value")
        of = f" of {to}" if to != "its value" else ""
        return (
            f"estimated error of {name} ({figure.get('value', math.nan):.4g}) {rel:+.2%}{of} "
            f"at the {self.step_s:g} s step ({self.method()}), "
            f"{abs(rel) / self.tolerance:.3g}x the tolerance {self.tolerance:.2g}; "
            f"try --tolerance {self.tolerance:g} (or a step of {self.step_s / 2:g} s)"
        )

    def _unreliable(self, name: str, figure: dict[str, Any]) -> str:
        values = ", ".join(f"{figure[k]:.6g}" for k in ("coarse", "value", "finer"))
        steps = ", ".join(f"{h:g}" for h in (self.coarse_step_s, self.step_s, self.check_step_s))
        how = (  # an oscillating figure has no order to observe
            "oscillating"
            if figure["ratio"] < 0
            else f"observed order {figure['observed_order']:.2g}"
        )
        return (
            f"error estimate NOT RELIABLE: {name} is {values} at the steps {steps} s, not "
            f"converging at order {self.order} ({how}), so its error at the {self.step_s:g} s "
            f"step is not known and may exceed the tolerance {self.tolerance:.2g}; "
            f"try a step of {self.step_s / 4:g} s or smaller"
        )

    def method(self) -> str:
        """How the estimate was made, in words."""
        if self.check_step_s is None:
            doubling = f"step doubling against {self.coarse_step_s:g} s, order {self.order}"
            if self.unchecked_because:
                return f"{doubling}, not checked at half the step: {self.unchecked_because}"
            return doubling
        return (
            f"from the runs at {self.step_s:g} and {self.check_step_s:g} s, order "
            f"{self.order}, checked against {self.coarse_step_s:g} s"
        )

    def line(self) -> str:
        """One line for the console: the step, how it was chosen, the estimate."""
        name, rel = self.worst
        if self.chosen:
            runs = ", ".join(f"{h:g}" for h in self.tried_steps_s)
            head = (
                f"Step: {self.step_s:g} s chosen for the tolerance {self.tolerance:.2g} "
                f"{'(NOT met; ' if self.exceeds else '('}runs at {runs} s)"
            )
        else:
            head = f"Step: {self.step_s:g} s (tolerance {self.tolerance:.2g})"
        if math.isnan(rel):
            return f"{head}; error estimate of {name} NOT RELIABLE ({self.method()})."
        return (
            f"{head}; estimated error {rel:+.2e} of {name}, the largest of the figures "
            f"({self.method()})."
        )

    def as_dict(self) -> dict[str, Any]:
        name, rel = self.worst
        return {
            "step_s": self.step_s,
            "coarse_step_s": self.coarse_step_s,
            "order": self.order,
            "tolerance": self.tolerance,
            "step_chosen_for_tolerance": self.chosen,
            "tried_steps_s": self.tried_steps_s,
            "check_step_s": self.check_step_s,
            "unchecked_because": self.unchecked_because,
            "method": self.method(),
            "worst_figure": name,
            "relative_error": rel,
            "figures": self.figures,
        }


def _relative(error: float, size: float) -> float:
    """``error`` relative to ``size`` (a zero size: 0 for no error, else nan)."""
    return error / size if size > 0 else (0.0 if error == 0 else math.nan)


def _magnitude(x: float) -> float:
    return math.inf if math.isnan(x) else abs(x)


def figures(result: RunResult) -> dict[str, tuple[float, float | None]]:
    """The figures a run reports, each with the scale its error is relative to: a ledger
    term the energy drawn on, the harvest and the frames (None) their own value."""
    out: dict[str, tuple[float, float | None]] = {
        k: (float(result.metrics[k]), None) for k in FIGURES if k in result.metrics
    }
    scale = result.balance.sources_J
    for c, kind, mechanism, energy in result.balance.terms.itertuples(index=False):
        out[f"{c}.E_{kind}_{mechanism}_J"] = (float(energy), scale)
    return out


def coarse_steps(n_steps: int) -> int:
    """The steps of the coarse run over the same time: half, rounded up (0: no estimate)."""
    return (n_steps + 1) // 2 if n_steps > 1 else 0


def estimate(
    fine: RunResult,
    coarse: RunResult,
    tolerance: float = DEFAULT_TOLERANCE,
    order: int = COUPLING_ORDER,
) -> ErrorEstimate:
    """The error of ``fine``'s figures from the same run at a coarser step (``coarse``)."""
    ratio = coarse.macro_step_s / fine.macro_step_s
    divisor = ratio**order - 1.0
    fine_figures, coarse_figures = figures(fine), figures(coarse)
    floor = NEGLIGIBLE * max(fine.balance.sources_J, 0.0)
    table = {}
    for name, (value, scale) in fine_figures.items():
        other = coarse_figures.get(name, (math.nan, None))[0]
        error = (other - value) / divisor  # F(h) - F*, from F(r h) - F(h) = C h^p (r^p - 1)
        size, relative_to = (
            (scale, "the energy drawn on")
            if scale is not None
            else (
                abs(value) or abs(other),
                "its value",
            )
        )
        if scale is None and name.endswith("_J") and size < floor:
            size, relative_to = floor, f"{NEGLIGIBLE:g} of the energy drawn on"
        table[name] = {
            "value": value,
            "coarse": other,
            "error": error,
            "relative": _relative(error, size),
            "relative_to": relative_to,
            "size": size,
        }
    return ErrorEstimate(
        fine.macro_step_s,
        coarse.macro_step_s,
        order,
        tolerance,
        table,
        tried_steps_s=[coarse.macro_step_s, fine.macro_step_s],
    )


def check_tolerance(value: float, what: str = "--tolerance") -> float:
    """A relative tolerance in (0, 1], else a one-line ConfigError naming the value."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0 < value <= 1:
        raise ConfigError(
            f"{what} must be a relative error in (0, 1] (e.g. 0.001 for 0.1 %), got {value!r}"
        )
    return float(value)


def with_estimate(
    fine: RunResult,
    run_at: Callable[[float], RunResult],
    tolerance: float = DEFAULT_TOLERANCE,
    order: int = COUPLING_ORDER,
    finer_at: Callable[[float], RunResult] | None = None,
) -> ErrorEstimate | None:
    """The estimate of ``fine`` from the same run at about twice its step (``run_at(step)``,
    over the same time); when that exceeds ``tolerance``, checked (:func:`checked`) with the
    run at half its step (``finer_at(step)``, default ``run_at``).  A system that refuses
    half the step (a block's own step grid, ConfigError before anything runs) keeps the
    unchecked estimate, saying why.  None for a run of a single step."""
    duration = fine.scenario.duration_s
    n_coarse = coarse_steps(round(duration / fine.macro_step_s))
    if not n_coarse:
        return None
    finer = finer_at or run_at
    return batch_estimates(
        [fine], [run_at(duration / n_coarse)], lambda h, _: [finer(h)], tolerance, order
    )[0]


def batch_estimates(
    fines: Sequence[RunResult],
    coarse: Sequence[RunResult],
    finer_at: Callable[[float, list[int]], Sequence[RunResult]],
    tolerance: float = DEFAULT_TOLERANCE,
    order: int = COUPLING_ORDER,
) -> list[ErrorEstimate]:
    """The estimates of the runs ``fines`` (a batch's variants, all at one step) from the
    same at about twice the step (``coarse``, in the same order); those that exceed
    ``tolerance`` checked as :func:`with_estimate` checks one run, with the runs
    ``finer_at(step, indices)`` makes at half the step of just those variants (one batch).
    A refused half step (ConfigError) keeps their unchecked estimates, saying why."""
    found = [estimate(f, c, tolerance, order) for f, c in zip(fines, coarse)]
    over = [k for k, e in enumerate(found) if e.exceeds]
    if not over:
        return found
    duration = fines[0].scenario.duration_s
    try:
        finer = finer_at(duration / (2 * round(duration / fines[0].macro_step_s)), over)
    except ConfigError as refused:
        for k in over:
            found[k] = dataclasses.replace(found[k], unchecked_because=str(refused))
        return found
    for k, result in zip(over, finer):
        found[k] = checked(found[k], fines[k], result)
    return found


def checked(found: ErrorEstimate, fine: RunResult, finer: RunResult) -> ErrorEstimate:
    """``found`` (the estimate of ``fine`` from a run at r h, r about 2) checked with the run
    at h/2 (``finer``).  Per figure, with d1 = F(r h) - F(h) and d2 = F(h) - F(h/2), order p
    predicts d1 / d2 = (r^p - 1) / (1 - 2^-p) (2 at r = 2); the observed order q is p plus the
    log2 of the observed |d1 / d2| over the predicted ratio (exact at r = 2).

    - Observed order q >= p: the error is d2 / (1 - 2^-p), from the pair (h, h/2).
      Converging faster than order p from r h (the coarse run outside the asymptotic range)
      is the case the check is for: the pair (r h, h) overstates it.
    - p / 2 <= q < p (monotone, slower than the coupling's order; :data:`MIN_ORDER`):
      d2 / (1 - 2^-q), Richardson at the observed order (larger: the error left is larger
      than order p would leave).
    - Not monotone (d1 / d2 < 0): from the pair (h, h/2) if the change shrinks at least at
      order p + 1 (by 4x at p = 1: F(h) and F(h/2) agree, to round-off in a parked phase).
    - Otherwise (oscillating, or the differences shrinking slower) the error is not known ("not
      reliable", relative nan) unless both pairs put it within the tolerance (then the
      larger of the two: a small figure's noise is no warning)."""
    p, r = found.order, found.coarse_step_s / found.step_s
    predicted = (r**p - 1.0) / (1.0 - 2.0**-p)
    finer_figures = figures(finer)
    table = {}
    for name, figure in found.figures.items():
        d1 = figure["coarse"] - figure["value"]
        d2 = figure["value"] - finer_figures.get(name, (math.nan, None))[0]
        table[name] = figure | _checked_error(d1, d2, p, predicted, figure["size"], found.tolerance)
        table[name]["finer"] = figure["value"] - d2
    return dataclasses.replace(found, figures=table, check_step_s=finer.macro_step_s)


def _checked_error(
    d1: float, d2: float, p: int, predicted: float, size: float, tolerance: float
) -> dict[str, Any]:
    """A figure's error from its differences d1 = F(r h) - F(h), d2 = F(h) - F(h/2) (its
    relative error on ``size``), with its observed order and the basis of the estimate."""
    if d2 == 0.0:
        ratio = predicted if d1 == 0.0 else math.copysign(math.inf, d1)
    else:
        ratio = d1 / d2
    observed = p + math.log2(abs(ratio) / predicted) if ratio else -math.inf
    doubled, halved = d1 / (predicted * (1.0 - 2.0**-p)), d2 / (1.0 - 2.0**-p)
    if observed >= (p if ratio > 0 else p + 1):
        error, basis = halved, "runs at h and h/2"
    elif ratio > 0 and observed >= MIN_ORDER * p:
        error, basis = d2 / (1.0 - 2.0**-observed), AT_OBSERVED_ORDER
    elif max(abs(doubled), abs(halved)) <= tolerance * size:
        error, basis = max(doubled, halved, key=abs), "both pairs within the tolerance"
    else:
        error, basis = math.nan, NOT_RELIABLE
    return {
        "error": error,
        "relative": _relative(error, size),
        "ratio": ratio,
        "observed_order": observed,
        "basis": basis,
    }


def refine(
    run_at: Callable[[float], RunResult],
    coarse_at: Callable[[float], RunResult],
    step_s: float,
    duration_s: float,
    tolerance: float,
    order: int = COUPLING_ORDER,
    max_steps: float = MAX_STEPS,
) -> tuple[RunResult, ErrorEstimate]:
    """The run (``run_at(step)``) at ``step_s``, or at the step its observed convergence
    predicts meets ``tolerance``, with its estimate (:func:`with_estimate`: from the run at
    about twice its step, ``coarse_at``, checked at half its step when that exceeds the
    tolerance).  While the estimate exceeds it, the next step is ``h / m``, the largest
    such (m >= 2 an integer: the step still divides the duration and the record interval)
    within :data:`SAFETY` of the tolerance on each figure's error at its order
    (:func:`predicted_step`; h / 4 for h / 3), and that run is estimated in turn; a run made
    once is not made again.  An estimate that is not reliable (nan) predicts nothing: the
    step is halved, up to :data:`UNRELIABLE_HALVINGS` times in a row, then the refinement
    stops there and that run is returned, its estimate saying so.  A ConfigError (before
    running it) when the predicted step needs more than ``max_steps`` steps."""
    made: dict[tuple[int, bool], RunResult] = {}
    tried: list[float] = []

    def at(h: float, full: bool) -> RunResult:
        """The run at ``h`` (``full``: as ``run_at`` makes it, else any), made once."""
        n = round(duration_s / h)
        if (n, True) not in made and (full or (n, False) not in made):
            made[(n, full)] = (run_at if full else coarse_at)(h)
            tried.append(h)
        return made[(n, True)] if (n, True) in made else made[(n, False)]

    fine = at(step_s, True)
    found = with_estimate(fine, lambda h: at(h, False), tolerance, order, lambda h: at(h, True))
    if found is None:
        raise ConfigError(
            f"--tolerance {tolerance:g}: a run of a single {step_s:g} s step has no error "
            "estimate; give a smaller --step"
        )
    unreliable = 0  # estimates in a row that were not reliable
    for _ in range(MAX_REFINEMENTS):
        if not found.exceeds:
            break
        h = _next_step(found, tolerance, duration_s, max_steps)
        unreliable = unreliable + 1 if math.isnan(found.relative) else 0
        if unreliable > UNRELIABLE_HALVINGS:
            break
        # not reliable: the start may be outside the asymptotic range, its half (made) not
        fine = at(found.step_s / 2 if unreliable else h, True)
        found = with_estimate(fine, lambda h: at(h, False), tolerance, order, lambda h: at(h, True))
        assert found is not None  # more steps than the run before, which had two or more
    found.chosen, found.tried_steps_s = True, sorted(set(tried), reverse=True)
    return fine, found


def _next_step(found: ErrorEstimate, tolerance: float, duration_s: float, max_steps: float):
    """h / m for the step :func:`predicted_step` predicts, m >= 2 (h / 4 for h / 3: its pair
    at h / 2 is made, so it costs 4 runs' steps of h against 3 + 1.5); a ConfigError when
    that needs more than ``max_steps`` steps (the figures that have an estimate say so)."""
    predicted = predicted_step(found, tolerance)
    m = max(2, math.ceil(found.step_s / predicted)) if predicted > 0 else math.inf
    h = found.step_s / (4 if m == 3 else m)
    steps = duration_s / h if h > 0 else math.inf
    if steps > max_steps:
        raise ConfigError(
            f"--tolerance {tolerance:g}: the estimate at the {found.step_s:g} s step predicts "
            f"a step of {h:.3g} s, {steps:.3g} steps, more than the cap of {max_steps:g}; "
            "loosen the tolerance"
        )
    return h


def predicted_step(found: ErrorEstimate, tolerance: float) -> float:
    """The step at which every figure whose estimate exceeds ``tolerance`` falls to
    :data:`SAFETY` of it, its error ~ h^q at the order its estimate was made at (the observed
    order when that is below the coupling's, down to :data:`MIN_ORDER` of it; else the
    coupling's: a figure converging faster is not assumed to go on doing so), relative to
    its converged value F(h) - error where it is held to its own value (a harvest 35 %
    above F* at h is held to the tolerance on F*, not on F(h))."""
    steps = [found.step_s]
    for figure in found.figures.values():
        if not abs(figure["relative"]) > tolerance:  # within, or not known (nan)
            continue
        q = figure["observed_order"] if figure.get("basis") == AT_OBSERVED_ORDER else found.order
        own = figure["relative_to"] == "its value"
        size = abs(figure["value"] - figure["error"]) if own else figure["size"]
        steps.append(found.step_s * (SAFETY * tolerance * size / abs(figure["error"])) ** (1 / q))
    return min(steps)
