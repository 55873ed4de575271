"""Wheel drive replaying a driving profile (GPS trace or standard cycle) through the drive loop.

At initialisation the profile is read and cleaned (:mod:`cosim.profiles`) and
the drive loop (:mod:`.drive_loop`) is simulated over the whole of it at
``loop_step_s``, giving the vehicle speed v_k and acceleration a_k on a
uniform grid.  Between grid points the speed is the cubic Hermite
interpolant of (v_k, a_k) (C1 speed, continuous acceleration); acceleration
and distance are its exact derivative and integral, so the rim kinematics are
consistent at every instant (SI)::

    v(s) = c0 + c1 s + c2 s^2 + c3 s^3,  s = (t - t_k)/h in [0, 1],
           c0 = v_k, c1 = h a_k, c2 = 3(v_k+1 - v_k) - h(2 a_k + a_k+1),
           c3 = 2(v_k - v_k+1) + h(a_k + a_k+1)
    a    = dv/dt,   x = x_k + h * integral_0^s v(s') ds'     (x_0 = 0)
    theta = theta0 - x / R0,  dtheta/dt = -v / R0,  d2theta/dt2 = -a / R0

(rolling without slip, thesis ch. 2; the hub moves along +x, no vertical
motion).  The outputs are those of
:class:`~.vehicle.AnalyticVehicleDrive`, plus the reference speed, the
distance and the drive force.  The state is the time alone (the response is
precomputed), so get/set state rolls the block back exactly.  A run beyond
the profile's end is a ConfigError (:meth:`ProfileDrive.check_horizon`, which
the master asks before stepping; the kernel holds the end values past it).

Kernel layout (:mod:`cosim.kernel`): ``p`` = the declared parameters, then
[h, end, n_rows] and the table's rows (above) row-major; ``x`` = (t, t_start);
no inputs.  The profile reading and the drive loop's simulation run in Python
at set-up (cached per profile and parameters; the response also in the cache folder,
:func:`cosim.cache.stored_arrays`).

The profile is not a number: give it as ``parameters = { profile = "FILE or
cycle name" }`` in a scenario, or ``tpms-cosim run --profile``.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import sys
from importlib import metadata
from pathlib import Path

import numpy as np
from numba import njit

from ... import cache
from ...block import Capability, out, param
from ...errors import ConfigError
from ...kernel import Kernel, KernelBlock
from ...metrics import rms
from . import KMH, RIM_KINEMATICS, drive_loop, rim_outputs
from .drive_loop import DriverSpec, Vehicle, design, simulate

VEHICLE_PARAMETERS = (
    param("mass_kg", 1300.0, "kg", "vehicle mass with driver (compact car, EST)"),
    param("drag_coefficient", 0.30, "1", "aerodynamic drag coefficient c_d (EST)"),
    param("frontal_area_m2", 2.2, "m2", "frontal area A (EST)"),
    param("rolling_resistance", 0.010, "1", "rolling resistance coefficient c_r (EST)"),
    param("air_density_kg_m3", 1.204, "kg/m3", "air density (20 degC, 1 atm)"),
    param("road_grade_rad", 0.0, "rad", "road grade angle phi (uphill > 0)"),
    param("gravity_m_s2", 9.81, "m/s2", "gravitational acceleration g"),
    param("max_accel_m_s2", 3.0, "m/s2", "traction force limit / mass (EST)"),
    param("max_decel_m_s2", 8.0, "m/s2", "braking force limit / mass (EST)"),
    param("actuator_time_constant_s", 0.2, "s", "powertrain / brake response lag tau (EST)"),
)
DRIVER_PARAMETERS = (
    param("crossover_rad_s", 1.0, "rad/s", "driver loop crossover frequency target"),
    param("integral_ratio", 4.0, "1", "PI integral time T_i = integral_ratio / crossover"),
    param(
        "design_speed_kmh", 50.0, "km/h", "speed at which the plant is linearised for the design"
    ),
    param("loop_step_s", 0.05, "s", "sample time of the discrete drive loop"),
    param(
        "feedforward",
        1.0,
        "1",
        "1: driver feeds forward m dv_ref/dt + F_road(v_ref); 0: feedback only",
    ),
    param("anti_windup", 1.0, "1", "1: back-calculation anti-windup; 0: none"),
)
BOOLEAN_PARAMETERS = ("feedforward", "anti_windup")


@dataclasses.dataclass(frozen=True)
class Kinematics:
    """The precomputed response: rows [x, c0, c1, c2, c3, v_ref, dv_ref, F, dF] per grid
    interval."""

    step_s: float
    end_s: float
    table: np.ndarray

    @functools.cached_property
    def kernel_table(self) -> np.ndarray:
        """What the kernel reads after the declared parameters: [h, end, n_rows, rows...]."""
        flat = np.concatenate(
            [
                [self.step_s, self.end_s, float(len(self.table))],
                np.ascontiguousarray(self.table, dtype=float).ravel(),
            ]
        )
        flat.flags.writeable = False
        return flat


# Kernel layout (cosim.kernel): p = the declared parameters (rolling radius, initial
# angle, vehicle, driver), then [h, end, n_rows] and the table row-major (ROW_LEN a row);
# x = (t, t_start): the profile starts when the block does; no inputs.
R0, THETA0 = 0, 1
N_PARAMETERS = 2 + len(VEHICLE_PARAMETERS) + len(DRIVER_PARAMETERS)
STEP, END, ROWS, TABLE = N_PARAMETERS, N_PARAMETERS + 1, N_PARAMETERS + 2, N_PARAMETERS + 3
ROW_LEN = 9
T, START = 0, 1


@njit(cache=True)
def _outputs(p, x, u, y):
    h, rows = p[STEP], int(p[ROWS])
    elapsed = x[T] - x[START]
    k = int(elapsed / h)
    if k > rows - 1:  # at the end (s = 1) and beyond it: held at the end (check_horizon raises)
        k = rows - 1
    elif k < 0:
        k = 0
    s = elapsed / h - k
    if s > 1.0:
        s = 1.0
    row = TABLE + ROW_LEN * k
    x0, c0, c1, c2, c3 = p[row], p[row + 1], p[row + 2], p[row + 3], p[row + 4]
    vr, dvr, f, df = p[row + 5], p[row + 6], p[row + 7], p[row + 8]
    v = c0 + s * (c1 + s * (c2 + s * c3))
    a = (c1 + s * (2 * c2 + 3 * s * c3)) / h
    dist = x0 + h * s * (c0 + s * (c1 / 2 + s * (c2 / 3 + s * c3 / 4)))
    rim_outputs(p[THETA0], p[R0], dist, v, a, y)
    y[8] = (vr + s * dvr) / KMH  # reference_speed_kmh
    y[9] = dist  # distance_m
    y[10] = f + s * df  # drive_force_N


@njit(cache=True)
def _advance(p, x, u, t, h):
    x[T] = t + h


class ProfileDrive(KernelBlock):
    """Rim kinematics of a car driven along a cleaned profile by the PI drive loop."""

    capabilities = KernelBlock.capabilities | {Capability.CHECK_HORIZON}

    role = "drive"

    variables = (
        param("rolling_radius_m", 0.31725, "m", "rolling radius R0 of a 195/65 R15 tyre"),
        param("initial_angle_rad", 0.0, "rad", "wheel angle theta at t = 0"),
        *VEHICLE_PARAMETERS,
        *DRIVER_PARAMETERS,
        *RIM_KINEMATICS,
        out("reference_speed_kmh", "km/h", "speed of the cleaned profile the driver tracks"),
        out("distance_m", "m", "distance travelled since t = 0"),
        out("drive_force_N", "N", "traction (> 0) or braking (< 0) force at the wheels"),
    )
    metric_variables = ("vehicle_speed_kmh", "reference_speed_kmh", "distance_m")
    text_parameters = {
        "profile": "GPS trace file or standard cycle name the wheel replays",
        "profile_options": "how to read and clean it: 'KEY=VALUE; ...' with the CSV reader's "
        "time/lat/lon/speed_column, speed_unit, format, cleaning thresholds",
    }
    kernel = Kernel(_outputs, _advance)
    state_names = ("t", "start_s")

    def __init__(self, name, parameters=None, batch_shape=()):
        self.kinematics: Kinematics | None = None
        self._p_key = None
        self._horizon = None  # a run's end asked before initialisation (check_horizon)
        super().__init__(name, parameters, batch_shape)

    @property
    def profile(self) -> str:
        return self.text["profile"]

    def validate_parameters(self):
        if not self.profile:
            raise ConfigError(
                f"component {self.name!r}: no profile; set parameters.profile to a trace file "
                f"or cycle name, or use tpms-cosim run --profile"
            )
        self.require_positive("rolling_radius_m")

    def initialize(self, t0=0.0):
        self.kinematics = self.compute_kinematics()  # before p is built from it
        horizon, self._horizon = self._horizon, None
        if horizon is not None:  # asked before initialisation: the start is known now
            self.check_horizon(horizon, t0_s=float(t0))
        super().initialize(t0)

    def compute_kinematics(self) -> Kinematics:
        """The drive loop's response over the whole profile (cached per profile and parameters)."""
        self.validate_parameters()
        values = {n: self.single_value(n) for n in self.params}
        vehicle = Vehicle(**{p.name: values[p.name] for p in VEHICLE_PARAMETERS})
        driver = DriverSpec(
            **{
                p.name: bool(values[p.name]) if p.name in BOOLEAN_PARAMETERS else values[p.name]
                for p in DRIVER_PARAMETERS
            }
        )
        return _kinematics(
            *_profile_key(self.profile), self.text["profile_options"], vehicle, driver
        )

    def kernel_initial_state(self):
        return [self.time, self.time]  # the profile starts when the block does

    def kernel_parameters(self):
        table = self.kinematics.kernel_table
        if self.batch_shape:  # one response for the whole batch (compute_kinematics checks it)
            table = np.broadcast_to(table, (int(np.prod(self.batch_shape)), len(table)))
        return [*super().kernel_parameters(), table]

    def refresh_kernel_parameters(self):
        # p holds the whole table: rebuild it only when a parameter or the response changed
        # (set_state restores the parameters, usually unchanged)
        key = (self.kinematics, [self.params[n].tobytes() for n in self.names("parameter")])
        if self._p_key is None or self._p_key[0] is not key[0] or self._p_key[1] != key[1]:
            super().refresh_kernel_parameters()
            self._p_key = key

    def check_horizon(self, t_end_s: float, t0_s: float | None = None):
        """Raise ConfigError if a run to ``t_end_s`` [s] goes beyond the profile's end.  The
        profile starts at ``t0_s`` or, when not given, when the block was initialised; asked
        before initialisation, the profile is read now and the end is checked by
        :meth:`initialize`, which knows the start."""
        kin = self.kinematics or self.compute_kinematics()
        if t0_s is None:
            if "x" not in self.state:
                self._horizon = float(t_end_s)
                return
            t0_s = float(np.min(self.state["x"][..., START]))
        if t_end_s - t0_s > kin.end_s * (1 + 1e-12) + 1e-9:
            raise ConfigError(
                f"component {self.name!r}: profile {self.profile} ends at "
                f"{kin.end_s:g} s; the run goes beyond it (tpms-cosim run "
                f"--profile sets the duration to the profile's)"
            )

    def advance(self, t, h):
        self.check_horizon(t + h)
        super().advance(t, h)

    @staticmethod
    def metrics(series) -> dict:
        t = series.index.to_numpy(dtype=float)
        reference = series["reference_speed_kmh"].to_numpy(dtype=float)
        distance = series["distance_m"].to_numpy(dtype=float)
        return {
            "profile_duration_s": float(t[-1] - t[0]),
            "profile_distance_km": float(np.trapezoid(reference, t)) * KMH / 1000.0,
            "vehicle_distance_km": float(distance[-1] - distance[0]) / 1000.0,
            "speed_tracking_rms_kmh": rms(
                series["vehicle_speed_kmh"] - series["reference_speed_kmh"]
            ),
        }


def _profile_key(ref: str) -> tuple[str, int]:
    """(absolute path or cycle name, modification time) so that an edited file is read again."""
    path = Path(ref)
    return (str(path.resolve()), path.stat().st_mtime_ns) if path.is_file() else (ref, 0)


@functools.lru_cache(maxsize=8)
def _kinematics(
    ref: str, _mtime_ns: int, options: str, vehicle: Vehicle, driver: DriverSpec
) -> Kinematics:
    from ...profiles import load_profile, parse_options

    profile = load_profile(ref, **parse_options(options))

    def response() -> dict[str, np.ndarray]:
        response = simulate(design(vehicle, driver), profile.time_s, profile.speed_m_s)
        return {
            "end_s": np.float64(response.time_s[-1] - response.time_s[0]),
            "table": hermite_table(response, driver.loop_step_s),
        }

    # on disk: a new process skips the design's python-control and the Python loop (~0.4 s)
    stored = cache.stored_arrays(
        "drive_response_" + _response_key(profile.time_s, profile.speed_m_s, vehicle, driver),
        response,
    )
    return Kinematics(driver.loop_step_s, float(stored["end_s"]), stored["table"])


def _response_key(time_s, speed_m_s, vehicle: Vehicle, driver: DriverSpec) -> str:
    """A key of everything the drive loop's response depends on: the cleaned profile's
    samples, the parameters, the code that designs and simulates the loop and the libraries
    the design uses."""
    samples = hashlib.sha256()
    for column in (time_s, speed_m_s):
        samples.update(np.ascontiguousarray(column, dtype=float).tobytes())
    return cache.key(
        samples.hexdigest(),
        repr(vehicle),
        repr(driver),
        cache.source_of(drive_loop, sys.modules[__name__]),
        metadata.version("control"),
        metadata.version("scipy"),
    )


def hermite_table(response, h: float) -> np.ndarray:
    """Per-interval rows [x_k, c0..c3, v_ref, dv_ref, F, dF] (module docstring)."""
    v, a = response.speed_m_s, response.accel_m_s2
    c0, c1 = v[:-1], h * a[:-1]
    c2 = 3 * (v[1:] - v[:-1]) - h * (2 * a[:-1] + a[1:])
    c3 = 2 * (v[:-1] - v[1:]) + h * (a[:-1] + a[1:])
    x = np.concatenate([[0.0], np.cumsum(h * (c0 + c1 / 2 + c2 / 3 + c3 / 4))])[:-1]
    vr, force = response.reference_m_s, response.force_N
    return np.column_stack([x, c0, c1, c2, c3, vr[:-1], np.diff(vr), force[:-1], np.diff(force)])


def profile_wheel(ref: str, old: dict | None = None, options: str = "") -> tuple[dict, float]:
    """Scenario table of a profile wheel replaying ``ref`` read with ``options`` (the
    ``profile_options`` text), keeping the parameters of ``old`` that a profile wheel
    has, and the profile's end time [s]."""
    path = Path(ref)
    profile = str(path.resolve()) if path.is_file() else ref
    names = {v.name for v in ProfileDrive.variables if v.causality == "parameter"}
    kept = {k: v for k, v in ((old or {}).get("parameters") or {}).items() if k in names}
    spec = {
        "type": "wheel.profile:ProfileDrive",
        "parameters": {
            **kept,
            "profile": profile,
            **({"profile_options": options} if options else {}),
        },
    }
    wheel = ProfileDrive("wheel", spec["parameters"])
    return spec, wheel.compute_kinematics().end_s
