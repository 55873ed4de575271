"""The answer at the top of every report: does the node live on the harvest?

From a run's autonomy metrics (:mod:`cosim.autonomy`) and its parameters:

* the node is *energy-autonomous* when it never browned out and the storage ended
  the run with at least the energy it started with (``energy_surplus_J >= 0``): the
  harvest, net of the storage's own losses, covers what the node drew;
* coverage = mean net power into storage / the power it needs to break even [W/W];
* with a deficit, the time to brown-out at the run's mean rate [s]:
  ``t = E_usable / (-surplus / T)``, with ``E_usable = C (V_end^2 - V_cut^2) / 2`` the
  energy a capacitor storage (``capacitance_F``, at its rated value) holds above the
  first cut-off a falling voltage meets -- the PMIC's load switch (``undervoltage_V``)
  or the node's brown-out (``brownout_voltage_V``), the higher.  A storage that is not
  a capacitor (a cell) gets no estimate.  The rate is the run's mean: a different drive
  or parking mix changes it.

Accuracy is stated apart, one line per check that found a problem, named by its
cause (the energy ledger's residual, the step-doubling error estimate, a rating;
:mod:`cosim.accuracy`), never merged into the ledger's sentence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..accuracy import CHECKS, FAIL_RELATIVE_RESIDUAL, WARN_RELATIVE_RESIDUAL, residual_status
from ..display.labels import quantity

SECONDS_PER_HOUR = 3600.0
HARVEST_TRUST = (
    "The harvest is not validated against the device: the thesis' bench brackets its transients "
    "between 0.3x and 2.6x the model's, and the joint losses that decide it are not measured "
    "(docs/calibration.md)."
)


@dataclass
class Verdict:
    """``autonomous``: None when the run has no sensor node; ``lines``: the banner's
    sentences, the headline first."""

    autonomous: bool | None
    lines: list[str] = field(default_factory=list)
    time_to_brownout_s: float | None = None  # at the run's mean deficit; None: none or unknown


def cutoff(parameters) -> tuple[float, str] | None:
    """(voltage [V], what it is) of the first cut-off a falling storage voltage meets, from
    ``parameters`` as (component, parameter, value) triples; None without a node."""
    thresholds = []
    for component, parameter, value, *_ in parameters:
        if parameter == "undervoltage_V":
            thresholds.append((float(value), f"the {component}'s load-switch cut-off"))
        elif parameter == "brownout_voltage_V":
            thresholds.append((float(value), f"the {component}'s brown-out voltage"))
    return max(thresholds) if thresholds else None


def usable_energy_J(parameters, voltage_V: float | None, cutoff_V: float) -> float | None:
    """Energy [J] a capacitor storage at ``voltage_V`` holds above ``cutoff_V`` (0 below it);
    None when no component has a ``capacitance_F`` or the voltage is unknown."""
    capacitance = next((float(v) for _, p, v, *_ in parameters if p == "capacitance_F"), None)
    if capacitance is None or voltage_V is None:
        return None
    return max(0.0, 0.5 * capacitance * (voltage_V**2 - cutoff_V**2))


def node_verdict(metrics: dict, parameters=(), duration_s: float | None = None) -> Verdict:
    """The verdict of a run with a sensor node from its ``metrics`` (a run's or a budget's:
    frames, brown-out, surplus, storage powers and final voltage) and ``parameters``
    ((component, parameter, value) triples); ``duration_s`` [s] when the metrics lack the
    hourly surplus."""
    if "tpms_frames_due" not in metrics or "energy_surplus_J" not in metrics:
        return Verdict(None, ["No sensor node in this run: no energy-autonomy verdict."])
    surplus = float(metrics["energy_surplus_J"])
    brownout = float(metrics.get("tpms_brownout_s") or 0.0)
    per_hour = metrics.get("energy_surplus_per_hour_J")
    if per_hour is None and duration_s:
        per_hour = surplus / duration_s * SECONDS_PER_HOUR
    autonomous = brownout == 0.0 and surplus >= 0.0
    verdict = Verdict(autonomous)
    verdict.lines.append(
        f"Node energy-autonomous: {'YES' if autonomous else 'NO'}. "
        + _power_sentence(metrics, brownout)
    )
    verdict.lines.append(_frames_sentence(metrics, brownout))
    verdict.lines.append(
        _surplus_sentence(surplus, per_hour, metrics.get("energy_surplus_per_km_J"))
    )
    verdict.time_to_brownout_s, sentence = _brownout_sentence(
        metrics, parameters, surplus, per_hour, brownout
    )
    verdict.lines.append(sentence)
    verdict.lines.append(HARVEST_TRUST)
    return verdict


def _power_sentence(metrics, brownout: float) -> str:
    """Net power into storage against the break-even: what the node and the storage's losses
    drew; with a brown-out, less than a node powered throughout would need."""
    net = metrics.get("mean_storage_input_power_W")
    need = metrics.get("break_even_storage_input_power_W")
    if net is None or need is None:
        return ""
    against = (
        f"against the {quantity(need, 'W')} the node and the storage's losses drew (less than "
        "the node needs: it was unpowered part of the time)"
        if brownout
        else f"against {quantity(need, 'W')} needed"
    )
    if net <= 0:
        return (
            f"The harvest puts no net power into storage ({quantity(net, 'W')}: the storage "
            f"drains) {against}."
        )
    share = f" ({net / need:.0%})" if need > 0 else ""
    return f"The harvest puts {quantity(net, 'W')} into storage {against}{share}."


def _frames_sentence(metrics, brownout: float) -> str:
    due, sent = int(metrics["tpms_frames_due"]), int(metrics.get("tpms_frames_sent") or 0)
    if not due:
        return "Frames: none fell due during the run."
    share = f" ({sent / due:.0%})" if due else ""
    unpowered = f"; the node was unpowered for {duration_text(brownout)}" if brownout else ""
    return f"Frames sent: {sent} of {due} due{share}{unpowered}."


def _surplus_sentence(surplus: float, per_hour, per_km) -> str:
    parts = [f"{quantity(per_hour, 'J')} per hour"] if per_hour is not None else []
    if per_km is not None:
        parts.append(f"{quantity(per_km, 'J')} per km")
    word = "a surplus" if surplus >= 0 else "a deficit"
    rates = f": {', '.join(parts)}" if parts else ""
    return f"Change of the stored energy over the run: {quantity(surplus, 'J')} ({word}){rates}."


def _brownout_sentence(metrics, parameters, surplus, per_hour, brownout):
    """(time to brown-out [s] or None, its sentence)."""
    if brownout > 0:
        return 0.0, "Time to brown-out: the node browned out during the run."
    if surplus >= 0:
        return None, "Time to brown-out: none at this rate (the storage does not lose energy)."
    limit = cutoff(parameters)
    if limit is None or not per_hour:
        return None, "Time to brown-out: unknown (no cut-off voltage among the parameters)."
    cutoff_V, what = limit
    usable = usable_energy_J(parameters, metrics.get("storage_final_voltage_V"), cutoff_V)
    if usable is None:
        return None, (
            "Time to brown-out: not estimated (the storage is not a capacitor, or its final "
            "voltage was not recorded)."
        )
    seconds = usable / (-per_hour / SECONDS_PER_HOUR)
    simulated = surplus / per_hour * SECONDS_PER_HOUR
    return seconds, (
        f"Time to brown-out at this rate: about {duration_text(seconds)}, when the storage "
        f"({quantity(usable, 'J')} above it at the end) reaches {what}, "
        f"{quantity(cutoff_V, 'V')}; extrapolated from the mean of the "
        f"{duration_text(simulated)} simulated (another drive or parking mix changes it)."
    )


def duration_text(seconds: float) -> str:
    """A duration in the unit a reader thinks in: s, min, h or days."""
    for unit, size in (("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= 2 * size:
            return f"{seconds / size:.3g} {unit}"
    return f"{seconds:.3g} s"


def accuracy_lines(accuracy: dict) -> list[tuple[bool, str]]:
    """(is a problem, sentence) for a run's accuracy (its ``summary.json`` entry): the
    overall status naming the checks that found a problem, the energy ledger's own line
    (from its residual only), then each other check's message on its own line."""
    relative = accuracy.get("relative_residual")
    ledger = accuracy.get("residual_status") or residual_status(relative)
    causes = accuracy.get("causes")
    if causes is None:  # a summary written before the causes were kept
        causes = [{"check": "", "message": m} for m in accuracy.get("messages", ())]
    status = accuracy.get("status", "ok")
    names = sorted({CHECKS.get(c["check"], "a check") for c in causes})
    headline = {
        "ok": "Accuracy: the run's own checks pass.",
        "warn": f"Accuracy: WARNING from the {' and the '.join(names)}.",
        "fail": f"Accuracy: INACCURATE (accepted with --accept-inaccurate), from the "
        f"{' and the '.join(names)}.",
    }[status]
    figure = "n/a (no energy moved)" if relative is None else f"{relative:+.2e}"
    what = accuracy.get("residual_what", "relative residual")
    sentence = {
        "ok": "closes",
        "warn": "WARNING: does not close well",
        "fail": "INACCURATE: does not close",
    }[ledger]
    warn_above = accuracy.get("warn_above", WARN_RELATIVE_RESIDUAL)
    fail_above = accuracy.get("fail_above", FAIL_RELATIVE_RESIDUAL)
    lines = [
        (status != "ok", headline),
        (
            ledger != "ok",
            f"Energy ledger: {sentence}: {what} {figure} (warn above "
            f"{warn_above:.1%}, fail above {fail_above:.0%}).",
        ),
    ]
    for cause in causes:
        name = CHECKS.get(cause["check"], "check")
        lines.append((True, f"{name[0].upper()}{name[1:]}: {cause['message']}"))
    return lines


def accuracy_flag(accuracy: dict) -> str:
    """A run's accuracy in a few words for a table cell: ``ok``, or ``WARNING`` /
    ``INACCURATE`` with the checks that found the problem."""
    status = accuracy.get("status", "ok")
    if status == "ok":
        return "ok"
    causes = accuracy.get("causes")
    names = sorted({CHECKS.get(c["check"], "a check") for c in causes}) if causes else []
    word = "WARNING" if status == "warn" else "INACCURATE"
    return f"{word}: {', '.join(names)}" if names else word


def text_banner(verdict: Verdict, accuracy: dict | None = None, outcomes=None) -> str:
    """The verdict, the share of an uncertainty study's points (``outcomes``) that survive
    and the accuracy lines, as console text."""
    lines = list(verdict.lines)
    if outcomes is not None:
        lines.append(survival_sentence(outcomes) or "")
    if accuracy is not None:
        lines += [text for _, text in accuracy_lines(accuracy)]
    return "\n".join(line for line in lines if line)


def run_banner(result, study=None) -> str:
    """The console banner of a run (:class:`cosim.run.RunResult`), with its study if any."""
    verdict = node_verdict(result.metrics, result.parameters)
    outcomes = study.outcomes if study is not None else None
    return text_banner(verdict, result.accuracy.as_dict(), outcomes)


def budget_banner(table, study=None) -> str:
    """The console banner of a budget from its phase table (:func:`budget_metrics`)."""
    verdict = node_verdict(budget_metrics(table), table.attrs.get("parameters", []))
    outcomes = study.outcomes if study is not None else None
    return text_banner(verdict, budget_accuracy(table), outcomes)


def survival_sentence(outcomes) -> str | None:
    """With an uncertainty study (``outcomes``: one row per point): the share of points at
    which the node is energy-autonomous (no brown-out and no deficit; the surplus's sign
    is read from whichever surplus figure the study kept), or, without a surplus, at which
    it never browned out."""
    if "tpms_brownout_s" not in outcomes or not len(outcomes):
        return None
    alive = outcomes["tpms_brownout_s"] == 0
    surplus = next((c for c in SURPLUS_OUTCOMES if c in outcomes), None)
    n = len(outcomes)
    if surplus is None:
        return f"Uncertainty: the node never browns out at {alive.mean():.0%} of the {n} points."
    share = (alive & (outcomes[surplus] >= 0)).mean()
    return f"Uncertainty: the node is energy-autonomous at {share:.0%} of the {n} points."


SURPLUS_OUTCOMES = ("energy_surplus_J", "energy_surplus_per_km_J", "energy_surplus_per_hour_J")


STATUS_ORDER = ("ok", "warn", "fail")


def budget_metrics(table) -> dict:
    """A budget's autonomy metrics over all its phases, from its phase table (one row per
    phase, :func:`cosim.budget.chain.run_budget`); empty without a node.  The node's
    counters are cumulative (its state runs on from phase to phase): the last phase's.
    Energies, durations and distances add; the mean powers into storage are weighted by
    each phase's duration."""
    if "tpms_frames_due" not in table or "energy_surplus_J" not in table:
        return {}
    last = table.iloc[-1]
    duration = float(table.duration_s.sum())
    surplus = float(table.energy_surplus_J.sum())
    km = float(table["distance_km"].fillna(0.0).sum()) if "distance_km" in table else 0.0
    out = {
        "tpms_frames_due": int(last["tpms_frames_due"]),
        "tpms_frames_sent": int(last["tpms_frames_sent"]),
        "tpms_brownout_s": float(last["tpms_brownout_s"]),
        "energy_surplus_J": surplus,
        "energy_surplus_per_hour_J": surplus / duration * SECONDS_PER_HOUR,
        "energy_surplus_per_km_J": surplus / km if km else None,
    }
    for power in ("break_even_storage_input_power_W", "mean_storage_input_power_W"):
        if power in table:
            out[power] = float((table[power] * table.duration_s).sum()) / duration
    if "storage_final_voltage_V" in table:
        out["storage_final_voltage_V"] = float(last["storage_final_voltage_V"])
    return out


def budget_accuracy(table) -> dict:
    """A budget's accuracy, as :func:`accuracy_lines` reads it, from its phase table: the
    worst phase's status, the ledger's worst status and its largest relative residual, and
    each check's distinct messages once, with the phases that gave them (the error
    estimate's, which differ phase by phase, once: the largest estimate's)."""
    residuals = table.relative_residual.dropna().astype(float)
    relative = float(residuals.loc[residuals.abs().idxmax()]) if len(residuals) else None
    causes: dict[tuple[str, str], list[str]] = {}
    for row in _worst_estimate_first(table).itertuples(index=False):
        for check in CHECKS:
            if message := getattr(row, f"accuracy_{check}", ""):
                key = next((k for k in causes if k[0] == check), None) if check == "step" else None
                causes.setdefault(key or (check, message), []).append(str(row.phase))
    return {
        "status": max(table.accuracy, key=STATUS_ORDER.index),
        "residual_status": max(table.residual_status, key=STATUS_ORDER.index),
        "relative_residual": relative,
        "residual_what": "largest relative residual of a phase",
        "causes": [
            {"check": check, "message": _phases_text(table, phases, check) + message}
            for (check, message), phases in causes.items()
        ],
    }


def _worst_estimate_first(table):
    """The phase table, the phase with the largest error estimate first (if any; an
    estimate that is not reliable, nan, counts as the largest, as in ``ErrorEstimate.worst``;
    a phase without an estimate last)."""
    if "error_estimate" not in table:
        return table
    size = table.error_estimate.astype(float).abs()
    if "error_estimate_figure" in table:
        size = size.mask(size.isna() & table.error_estimate_figure.notna(), math.inf)
    order = size.fillna(-1.0).to_numpy().argsort(kind="stable")
    return table.iloc[order[::-1]]


def _phases_text(table, phases: list[str], check: str) -> str:
    """``phase 0 (us06): `` for one phase, ``phases 0, 2, 4: `` for several (the error
    estimate's: ``..., the largest in phase 2: ``), in phase order."""
    ordered = sorted(phases, key=int)
    if len(ordered) == 1:
        profile = table.set_index(table.phase.astype(str)).get("profile")
        return (
            f"phase {ordered[0]}"
            + (f" ({profile[ordered[0]]})" if profile is not None else "")
            + ": "
        )
    largest = f", the largest in phase {phases[0]}" if check == "step" else ""
    return f"phases {', '.join(ordered)}{largest}: "


def sweep_verdict(table, keys) -> Verdict:
    """The verdict of a sweep (one row per point, varied ``keys``): at how many of its
    accurate points the node is energy-autonomous (no brown-out, no deficit), the point with
    the largest surplus, and how many points were inaccurate or failed (never counted).
    ``autonomous``: True at every point, False at none, None when mixed or without a node."""
    ok = table[table["status"] == "ok"]
    lines = []
    autonomous = None
    if {"tpms_brownout_s", "energy_surplus_J"} <= set(table.columns) and len(ok):
        alive = (ok["tpms_brownout_s"] == 0) & (ok["energy_surplus_J"] >= 0)
        autonomous = bool(alive.all()) if alive.all() or not alive.any() else None
        lines.append(
            f"Node energy-autonomous at {int(alive.sum())} of the {len(ok)} accurate points "
            f"({alive.mean():.0%})."
        )
        best = ok.loc[ok["energy_surplus_J"].idxmax()]
        at = ", ".join(f"{k} = {best[k]:g}" for k in keys)
        lines.append(
            f"Largest change of the stored energy: {quantity(best['energy_surplus_J'], 'J')}"
            + (f", at {at}." if at else ".")
        )
    else:
        lines.append("No sensor node in this sweep: no energy-autonomy verdict.")
    left_out = {s: int((table["status"] == s).sum()) for s in ("inaccurate", "failed")}
    if any(left_out.values()):
        lines.append(
            "Left out: "
            + ", ".join(
                f"{n} point(s) {s.upper() if s == 'inaccurate' else s}"
                for s, n in left_out.items()
                if n
            )
            + " (see the table's status and error)."
        )
    if "accuracy" in table:
        warned = int((ok["accuracy"] == "warn").sum())
        if warned:
            lines.append(
                f"Accuracy: WARNING at {warned} of the accurate points (their own checks)."
            )
    return Verdict(autonomous, lines)
