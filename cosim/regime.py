"""Regime of a pendulum on a disk turning at constant speed (thesis ch. 3.5.1).

Computed from the simulated motion over the scenario's analysis window
(``[analysis] start_s``, ``end_s`` [s], after the start-up transient), with
the transducer joint's angle alpha relative to the radial axis [rad] and the
disk angle theta [rad], both continuous (not wrapped):

* ``SV``, swinging about the vertical: the absolute angle theta + alpha
  stays within one turn (peak-to-peak < 2 pi) and moves less than alpha;
* ``SR``, swinging about the radial direction: alpha stays within one turn
  and moves less than theta + alpha;
* ``AP``, aperiodic: neither stays within a turn, the pendulum switches
  between the two.

``pendulum_slip_ratio`` = -(change of alpha)/(change of theta) over the
window: 1 when the pendulum keeps hanging (SV), 0 when it turns with the
disk (SR).  The generator's terminal voltage peak-to-peak and RMS
(``generator_terminal_voltage_pp_V``, ``_rms_V``) are taken over the same
window.  The thesis explains the switch by R W^2 ~ g; nothing here uses it.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from . import metrics

TURN = 2 * math.pi
VOLTAGE_KEYS = ("generator_terminal_voltage_rms_V", "generator_terminal_voltage_pp_V")


def classify(joint_angle_rad: np.ndarray, wheel_angle_rad: np.ndarray) -> dict:
    """``{'pendulum_regime': 'SV'|'AP'|'SR', 'pendulum_slip_ratio': float}`` of a window."""
    alpha, theta = np.asarray(joint_angle_rad, float), np.asarray(wheel_angle_rad, float)
    absolute = theta + alpha
    relative, hanging = np.ptp(alpha), np.ptp(absolute)
    regime = (
        "SR" if relative < min(TURN, hanging) else "SV" if hanging < min(TURN, relative) else "AP"
    )
    slip = -(alpha[-1] - alpha[0]) / (theta[-1] - theta[0]) if theta[-1] != theta[0] else math.nan
    return {"pendulum_regime": regime, "pendulum_slip_ratio": float(slip)}


def window_metrics(series: pd.DataFrame, analysis: dict) -> dict:
    """Regime and generator voltage over the analysis window; {} without a window."""
    if not analysis:
        return {}
    window = series.loc[
        analysis.get("start_s", series.index[0]) : analysis.get("end_s", series.index[-1])
    ]
    if len(window) < 2:
        return {}
    found = metrics.harvester_metrics(metrics.statistics(window), {}, 0.0)
    out = {k: found[k] for k in VOLTAGE_KEYS if k in found}
    if {"pendulum.joint_angle_rad", "pendulum.wheel_angle_rad"} <= set(window.columns):
        out.update(classify(window["pendulum.joint_angle_rad"], window["pendulum.wheel_angle_rad"]))
    return out
