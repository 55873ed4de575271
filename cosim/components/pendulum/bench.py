"""The thesis' bench pendulums (ch. 3.3): steel rods as distributed bodies.

Each rod is a 47 x 13 x 4 mm steel bar (density 7850 kg/m3, mass
rho*L*w*t = 19.2 g) pierced by a joint hole on its axis at e = 6.5 mm from
each end (EST: the thesis gives no hole position); a rod turning about a
hole has its centre at L/2 - e along the rod and the inertia
m (L^2 + w^2)/12 about it.  The 5.8 g tip mass is a point mass at
``tip_offset_m`` beyond the far hole (L - 2e + o from the joint; o = 0 by default, e on the
bench: at the rod's end).  The generator rotor (and its friction, through
the generator block) sits on the transducer joint A at OA = R*x1 on the disk,
R = 0.19 m by default (docs/physics.md §Test bench).  Coordinates are relative: alpha [rad]
of the first link from the radial axis x1, beta [rad] of the second link from
the first.  Equations: Lagrange's, from :mod:`.derive` (sympy.physics.mechanics).

* :class:`BenchSimplePendulum`: one rod on the shaft, tip mass beyond its far hole.
  Hanging at rest: omega^2 = g (m_rod (L/2 - e) + m_tip l_t) / I_A with l_t = L - 2e + o and
  I_A = m_rod ((L^2 + w^2)/12 + (L/2 - e)^2) + m_tip l_t^2 + J: 2.84 Hz with a 6.6 g mass at
  o = 0 and the rotor's J = 1.18 g cm2, against 2.50 Hz measured (59 ohm, thesis Table 3.2).
  The bench scenarios' o = e and J = 31 g cm2 (the shaft line) give Tables 3.2 and 3.3
  (the second rod alone) within 2.2 % (docs/calibration.md).
* :class:`BenchDoublePendulum`: two rods in series (the second pivots at the
  first one's far hole), tip mass beyond the second rod's far hole.
* :class:`BenchRottPendulum`: link 1 is a rod across the shaft, centred on A
  along y2, with the joint B at its hole b = L/2 - e along +y2 and, as the
  L-rod's leg, a counterweight m_cw at -b*y2 + h*x2; link 2 is a rod hanging
  from B with the tip mass.  m_cw = m_rod + m_tip puts the pivots level at
  rest (Rott's first condition); h = 6.27 mm makes Rott's partial frequencies
  2:1 (link 2 alone 2.85 Hz, link 1 with link 2 lumped at B 1.42 Hz; the
  thesis measured 2.94 Hz and 1.48 Hz, Table 3.4; its L-rod is not dimensioned).
"""

from __future__ import annotations

from ...block import param
from .base import (
    COMMON_PARAMETERS,
    COMMON_SYMBOLS,
    KINEMATIC_VARIABLES,
    LEDGER_VARIABLES,
    SECOND_DAMPING,
    SHAFT_VARIABLES,
    TRANSDUCER_DAMPING,
    ChainPendulum,
    RimPendulum,
    coordinate_variables,
    joint_torque_pairs,
    me,
    relative_links,
    shaft_rotor,
    with_defaults,
)
from .rigid_rott import planar_body

ROD_SYMBOLS = {
    **COMMON_SYMBOLS,
    "m_r": "rod_mass_kg",
    "I_r": "rod_inertia_kgm2",
    "d": "rod_centre_m",
    "l": "hole_spacing_m",
    "m_t": "tip_mass_kg",
    "o_t": "tip_offset_m",
}
ROD_PARAMETERS = (
    *with_defaults(COMMON_PARAMETERS, pivot_radius_m=0.19),
    param("rod_length_m", 47e-3, "m", "rod length L (thesis ch. 3.3.2.1)"),
    param("rod_width_m", 13e-3, "m", "rod width w in the swing plane"),
    param("rod_thickness_m", 4e-3, "m", "rod thickness t along the axis"),
    param("rod_density_kg_m3", 7850.0, "kg/m3", "density of steel"),
    param("hole_offset_m", 6.5e-3, "m", "joint hole from the rod end e (EST)"),
    param(
        "tip_mass_kg",
        5.8e-3,
        "kg",
        "tip mass at the last rod's far hole (docs/physics.md §Bench pendulums)",
    ),
    param(
        "tip_offset_m",
        0.0,
        "m",
        "tip mass centre beyond the last rod's far hole, along the rod (the bench's: at the "
        "rod's end, e; docs/calibration.md)",
    ),
    TRANSDUCER_DAMPING,
)
ROD_POSITIVE = (
    "rod_length_m",
    "rod_width_m",
    "rod_thickness_m",
    "rod_density_kg_m3",
    "tip_mass_kg",
)
INTERFACE = (*KINEMATIC_VARIABLES, *SHAFT_VARIABLES, *LEDGER_VARIABLES)


def tip(frame, far, p):
    """The tip mass, ``tip_offset_m`` beyond the far hole ``far`` of a rod along ``frame.x``."""
    return me.Particle("tip", far.locatenew("tip_centre", p["o_t"] * frame.x), p["m_t"])


def rod(name, frame, hole, p, centre_offset=None):
    """A steel rod along ``frame.x`` turning about ``hole``; returns the body and
    its far hole.  ``centre_offset`` overrides where its centre is, from ``hole``."""
    centre = hole.locatenew(
        f"G_{name}", centre_offset if centre_offset is not None else p["d"] * frame.x
    )
    return planar_body(name, frame, centre, p["m_r"], p["I_r"]), hole.locatenew(
        f"far_{name}", p["l"] * frame.x
    )


class RodPendulum:
    """Mixin of the bench pendulums made of the steel rods: the rods' mass [kg], inertia
    about their centre [kg m2], centre and hole spacing [m] follow from their dimensions."""

    def derived_parameters(self):
        p = self.params
        mass = p["rod_density_kg_m3"] * p["rod_length_m"] * p["rod_width_m"] * p["rod_thickness_m"]
        return {
            "rod_mass_kg": mass,
            "rod_inertia_kgm2": mass * (p["rod_length_m"] ** 2 + p["rod_width_m"] ** 2) / 12,
            "rod_centre_m": p["rod_length_m"] / 2 - p["hole_offset_m"],
            "hole_spacing_m": p["rod_length_m"] - 2 * p["hole_offset_m"],
        }


class BenchSimplePendulum(RodPendulum, RimPendulum):
    """One steel rod on the generator shaft with the tip mass (bench simple pendulum)."""

    coordinates = ("alpha",)
    symbols = ROD_SYMBOLS
    torque_names = ("T",)
    positive_parameters = ROD_POSITIVE
    variables = (*ROD_PARAMETERS, *coordinate_variables({"alpha": -1.5707963267948966}), *INTERFACE)

    @staticmethod
    def bodies(rim, pivot, q, p):
        link = rim.orientnew("rod1", "Axis", (q[0], rim.z))
        body, far = rod("rod1", link, pivot, p)
        return [body, tip(link, far, p), shaft_rotor(rim, rim.z, pivot, q[0], p)]

    @staticmethod
    def torque_forcelist(rim, q, tq):
        return joint_torque_pairs([rim, rim.orientnew("rod1", "Axis", (q[0], rim.z))], tq)


class BenchDoublePendulum(RodPendulum, ChainPendulum):
    """Two steel rods in series on the generator shaft, tip mass on the second."""

    symbols = ROD_SYMBOLS
    positive_parameters = ROD_POSITIVE
    variables = (
        *ROD_PARAMETERS,
        with_defaults((SECOND_DAMPING,), second_damping_Nms_per_rad=0.0)[0],
        *coordinate_variables({"alpha": -1.5707963267948966, "beta": 0.0}),
        *INTERFACE,
    )

    @staticmethod
    def bodies(rim, pivot, q, p):
        _, link1, link2 = relative_links(rim, q)
        rod1, elbow = rod("rod1", link1, pivot, p)
        rod2, far = rod("rod2", link2, elbow, p)
        return [
            rod1,
            rod2,
            tip(link2, far, p),
            shaft_rotor(rim, rim.z, pivot, q[0], p),
        ]


class BenchRottPendulum(RodPendulum, ChainPendulum):
    """Bench Rott's pendulum: a counterweighted rod across the shaft, a rod hanging from its end."""

    symbols = {**ROD_SYMBOLS, "m_cw": "counterweight_mass_kg", "h": "counterweight_drop_m"}
    positive_parameters = (*ROD_POSITIVE, "counterweight_mass_kg")
    variables = (
        *ROD_PARAMETERS,
        with_defaults((SECOND_DAMPING,), second_damping_Nms_per_rad=0.0)[0],
        param(
            "counterweight_mass_kg",
            7850.0 * 47e-3 * 13e-3 * 4e-3 + 5.8e-3,
            "kg",
            "counterweight m_cw of link 1 (rod + tip mass: pivots level at rest)",
        ),
        param(
            "counterweight_drop_m",
            6.27e-3,
            "m",
            "counterweight offset h along x2 (2:1 partial frequencies)",
        ),
        *coordinate_variables({"alpha": 0.0, "beta": 0.0}),
        *INTERFACE,
    )

    @staticmethod
    def bodies(rim, pivot, q, p):
        _, link1, link2 = relative_links(rim, q)
        half = p["d"]  # the bar is centred on A: its holes are L/2 - e from A
        rod1, _ = rod("rod1", link1, pivot.locatenew("bar_end", -half * link1.y), p, half * link1.y)
        joint = pivot.locatenew("B", half * link1.y)
        rod2, far = rod("rod2", link2, joint, p)
        counterweight = pivot.locatenew("CW", -half * link1.y + p["h"] * link1.x)
        return [
            rod1,
            me.Particle("counterweight", counterweight, p["m_cw"]),
            rod2,
            tip(link2, far, p),
            shaft_rotor(rim, rim.z, pivot, q[0], p),
        ]
