"""The compiled kernel of a pendulum design, generated from its sympy derivation.

:func:`kernel_module` returns, per design class, a module in the cache folder
(:mod:`cosim.cache`) holding ``@njit(cache=True)`` functions:

``model(*q, *qd, theta, theta_d, theta_dd, ax, ay, *symbols, *torques)``
    -> ``(*mass matrix rows, *forcing, drive_power, kinetic)``: the expressions of
    :mod:`.derive` printed by sympy's Python code printer after ``sympy.cse``
    (the same common subexpressions and operations the lambdified model had)
``kinetic_energy(*q, *qd, *symbols)``
    T_rel alone (cse of that expression), for ``outputs``
``rhs``, ``outputs(p, x, u, y)``, ``advance(p, x, u, t, h)``
    the block's kernel (:mod:`cosim.kernel`), doing what :mod:`.base` describes:
    RK4 on ``ceil(h / max_substep_s)`` sub-steps, or, when the viscous damping
    makes that unstable, the 3-stage Radau IIA of :mod:`.radau` on the same
    sub-steps (``advance_stiff``, that module's stepper bound to the design's
    ``rhs_into``).

The RK4 path of ``advance`` is written out stage by stage (:class:`StageCode`): the model
as a polynomial in what changes within a step (sines and cosines of the coordinates and of
theta, the speeds, theta', the hub's vertical acceleration, the joint torques) whose
coefficients are computed once per call; the first stage's mass matrix also serves the
stiffness check; sin/cos of the stage angles are turned from those at the start of the call
(:func:`.runtime.turn`, to rounding), stages 2 and 3 share theta; sums are printed as balanced
trees (the stages are latency bound).  The stiff path and :meth:`RimPendulum.evaluate_model`
use ``model``.  Same equations, rounding-level differences.

The module's name carries a key of the class's qualified name, the sympy
version and the text of the files its equations depend on (the class's
modules and this folder), so a new process imports it without deriving -- and
without importing sympy -- and an edited design gets a new module.

The package's designs ship that text (``shipped/``, :func:`write_shipped`): on a cold cache it
is copied instead of derived (sympy's derivation and printing take 0.2-3 s CPU a design), if
its key (:func:`shipped_key`: the design and the text of the files it depends on, this
generator's among them) is today's; otherwise, and for a user's design, the module is derived
as above.  After editing a design or the generator, ``python -m
cosim.components.pendulum.codegen`` writes them again; a test regenerates each and compares.

A design that declares the elastic joint's parameters (``JOINT_SPRING``, :mod:`.elastic`) gets
its spring and end-stop torque on the transducer joint at every stage of both paths
(:func:`.runtime.joint_spring`), the stops' loss in the damping integral and the output
``E_stored_spring_J``; every other design's module is as before.

Every design also gets ``pivot_load`` (|F_A|, :mod:`.derive`), ``rhs_bearing`` and
``advance_bearing``: with ``bearing_friction_radius_m`` > 0, ``advance`` hands its sub-steps
(made fine enough for RK4's stability) to ``advance_bearing`` (:mod:`.bearing`'s stepper bound
to the design's ``bearing_rates``), which integrates the slip phases with RK4 and locates each
stick and let-go of the bearing by bisection (:mod:`.base`); with 0 it runs the code above,
unchanged.  Only the design's equations and its RK4 loop are generated text.

Kernel layout: ``p`` = the declared parameters, then the derived values
(:meth:`RimPendulum.derived_parameters`) of the symbols that are neither
parameters nor inputs, in ``symbols`` order; ``x`` = ``(*q, *q', E_drive,
E_loss, E_port)``; ``u``, ``y`` in declaration order.
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
import sys
from importlib import metadata
from pathlib import Path

from ...cache import cache_dir, generated_module, key

HERE = Path(__file__).resolve().parent
SHIPPED = HERE / "shipped"  # the package's designs' modules, generated in advance (write_shipped)
SHIPPED_MARK = "cosim shipped pendulum module, key"
# the load's torque law (cosim.components.shaft_law): the stage names of the rates it
# integrates (its terminal, friction, copper and conversion powers, the conducting line's
# current and i^2: the design's extra states, outputs shaft_law.INTEGRALS[1:])
LAW_RATES = ("pt", "pf", "pc", "pv", "pq", "ps")
STIFF_RATE_STEP = 2.0  # damping rate x sub-step above which RK4 hands over to Radau IIA
JOINT_SPRING = (  # a design declaring these has an elastic transducer joint (:mod:`.elastic`)
    "joint_stiffness_Nm_per_rad",
    "joint_preload_Nm",
    "joint_neutral_angle_rad",
    "stop_lower_rad",
    "stop_upper_rad",
    "stop_stiffness_Nm_per_rad",
    "stop_damping_Nms_per_rad2",
)


def dependency_files(cls) -> list[Path]:
    """The files the generated module of ``cls`` depends on: the modules of its
    classes (outside cosim.block/kernel), every file of this folder, and for a design that
    accepts the load's torque law the law's module (numba compiles its functions into the
    module's cached kernels: an edit there must change the module's name)."""
    files = {p.resolve() for p in HERE.glob("*.py")}
    if getattr(cls, "shaft_law", None) == "accepts":
        files.add((HERE.parent / "shaft_law.py").resolve())
    for base in cls.__mro__:
        if base.__module__ in ("builtins", "cosim.block", "cosim.kernel"):
            continue
        try:
            files.add(Path(inspect.getfile(base)).resolve())
        except (TypeError, OSError):
            pass
    return sorted(files)


def module_name(cls) -> str:
    texts = [f.read_text() for f in dependency_files(cls)]
    digest = key(f"{cls.__module__}.{cls.__qualname__}", metadata.version("sympy"), *texts)
    return f"cosim_pendulum_{cls.__name__}_{digest}"


def kernel_module(cls):
    """The generated module of the design ``cls``: from the cache folder, else the shipped text
    (:func:`shipped_source`), else derived; written to the cache folder if not there."""
    name = module_name(cls)
    if name in sys.modules:
        return sys.modules[name]
    path = cache_dir() / f"{name}.py"
    if path.is_file():
        source = path.read_text()
    else:
        source = shipped_source(cls) or module_source(cls)
    return generated_module(name, source)


# -- the shipped modules: the package's designs generated in advance --------------------------
def shipped_key(cls) -> str:
    """A hash of what the text of the design's module follows from: the class's qualified name
    and the text of :func:`dependency_files` (this generator among them). Not sympy's version:
    the shipped text is the same equations whichever sympy a user has, and the test that
    regenerates it fails when CI's sympy would print it otherwise."""
    digest = hashlib.sha256(f"{cls.__module__}.{cls.__qualname__}".encode())
    for path in dependency_files(cls):
        digest.update(b"\0" + path.read_bytes())
    return digest.hexdigest()[:16]


def shipped_path(cls) -> Path:
    return SHIPPED / f"{cls.__name__}.py.txt"


def shipped_text(cls) -> str:
    """What :func:`write_shipped` stores for ``cls``: a first line with its key, then the
    module's text (derived: imports sympy)."""
    return f"# {SHIPPED_MARK} {shipped_key(cls)}\n{module_source(cls)}"


def shipped_source(cls) -> str | None:
    """The module text shipped for ``cls`` if it was generated from the files it depends on now
    (None for a design the package does not ship, or one edited since: it is derived)."""
    if not cls.__module__.startswith(f"{__package__}."):
        return None
    try:
        head, text = shipped_path(cls).read_text().split("\n", 1)
    except (OSError, ValueError):
        return None
    return text if head == f"# {SHIPPED_MARK} {shipped_key(cls)}" else None


def package_designs() -> list[type]:
    """The designs the package ships: each class of this folder's modules (imported by name,
    as :func:`cosim.export.fmu.shipped_blocks` does) that has a generated module (``compiled``)
    and declares variables (a block, not a base class or a mixin)."""
    designs = []
    for path in sorted(HERE.glob("[!_]*.py")):
        module = importlib.import_module(f"{__package__}.{path.stem}")
        designs += [
            c
            for c in vars(module).values()
            if isinstance(c, type)
            and c.__module__ == module.__name__
            and hasattr(c, "compiled")
            and getattr(c, "variables", None)
        ]
    return designs


def write_shipped(designs) -> list[Path]:
    """Generate the shipped module of each design class and write it to :data:`SHIPPED`,
    removing the files of designs not among them; the paths written."""
    SHIPPED.mkdir(exist_ok=True)
    written = []
    for cls in designs:
        path = shipped_path(cls)
        path.write_text(shipped_text(cls))
        written.append(path)
    for stale in set(SHIPPED.glob("*.py.txt")) - set(written):
        stale.unlink()
    return written


# -- the layout of p, u, x, y ----------------------------------------------------------
def layout(cls) -> dict:
    """Indices of the kernel vectors of ``cls`` (no sympy)."""
    params = [v.name for v in cls.variables if v.causality == "parameter"]
    inputs = [v.name for v in cls.variables if v.causality == "input"]
    outputs = [v.name for v in cls.variables if v.causality == "output"]
    derived = [n for n in cls.symbols.values() if n not in params and n not in inputs]
    p_index = {n: i for i, n in enumerate([*params, *dict.fromkeys(derived)])}
    return {
        "p": p_index,
        "u": {n: i for i, n in enumerate(inputs)},
        "y": outputs,
        "derived": list(dict.fromkeys(derived)),
    }


def _symbol_source(lay, name):
    return f"p[{lay['p'][name]}]" if name in lay["p"] else f"u[{lay['u'][name]}]"


# -- source ----------------------------------------------------------------------------
def _printer():
    from sympy.printing.pycode import PythonCodePrinter

    return PythonCodePrinter(
        {"fully_qualified_modules": True, "inline": True, "allow_unknown_functions": False}
    )


def _balanced_printer():
    """A printer writing sums as balanced trees ((a + b) + (c + d)): the RK4 stages follow one
    another, so a stage's time is the depth of its sums more than their number of terms."""
    from sympy.printing.pycode import PythonCodePrinter

    class Balanced(PythonCodePrinter):
        def _print_Add(self, expr, order=None):
            terms = [self._print(t) for t in self._as_ordered_terms(expr, order=None)]

            def tree(items):
                if len(items) == 1:
                    return items[0]
                half = len(items) // 2
                return f"({tree(items[:half])} + {tree(items[half:])})"

            return tree(terms)

    return Balanced(
        {"fully_qualified_modules": True, "inline": True, "allow_unknown_functions": False}
    )


def model_source(derivation) -> str:
    """``def model(...)``: the flat expressions after cse, printed as Python."""
    import sympy as sp

    printer = _printer()
    cses, exprs = sp.cse(derivation.flat(), list=False)
    lines = [f"def model({', '.join(s.name for s in derivation.arguments)}):"]
    lines += [f"    {printer.doprint(s)} = {printer.doprint(e)}" for s, e in cses]
    lines.append("    return (" + ", ".join(printer.doprint(e) for e in exprs) + ",)")
    return "@njit(cache=True)\n" + "\n".join(lines) + "\n"


def kinetic_source(derivation) -> str:
    """``def kinetic_energy(*q, *qd, *symbols)``: T_rel alone, after cse."""
    import sympy as sp

    printer = _printer()
    n = len(derivation.coordinates)
    args = [
        *derivation.arguments[: 2 * n],
        *derivation.arguments[2 * n + 5 : 2 * n + 5 + len(derivation.parameters)],
    ]
    cses, (expr,) = sp.cse([derivation.expressions["kinetic"]], symbols=sp.numbered_symbols("v"))
    lines = [f"def kinetic_energy({', '.join(s.name for s in args)}):"]
    lines += [f"    {printer.doprint(s)} = {printer.doprint(e)}" for s, e in cses]
    lines.append(f"    return {printer.doprint(expr)}")
    return "@njit(cache=True)\n" + "\n".join(lines) + "\n"


def pivot_load_source(derivation) -> str:
    """``def pivot_load(*q, *qd, theta, theta_d, theta_dd, ax, ay, *symbols)``: |F_A| [N]
    (:mod:`.derive`), after cse."""
    import sympy as sp

    printer = _printer()
    n = len(derivation.coordinates)
    args = derivation.arguments[: 2 * n + 5 + len(derivation.parameters)]
    cses, (expr,) = sp.cse([derivation.expressions["pivot_load"]], symbols=sp.numbered_symbols("v"))
    lines = [f"def pivot_load({', '.join(s.name for s in args)}):"]
    lines += [f"    {printer.doprint(s)} = {printer.doprint(e)}" for s, e in cses]
    lines.append(f"    return {printer.doprint(expr)}")
    return "@njit(cache=True)\n" + "\n".join(lines) + "\n"


class StageCode:
    """The mass matrix, forcing and drive power split for a fixed-step integrator: the model is a
    polynomial in the quantities that change within a step (sines and cosines of the coordinates
    and of theta, the speeds, theta', the hub's vertical acceleration a_y -- a line over the step,
    :mod:`.base` -- the joint torques) with coefficients that do not (parameters, theta'', a_x).
    ``constants`` are those coefficients (computed once per step), ``stage``
    the polynomial after cse (once per stage); sin(theta), cos(theta) are inputs of a stage, so
    stages at the same time share them."""

    def __init__(self, derivation):
        import sympy as sp

        self.sp = sp
        n = len(derivation.coordinates)
        args = derivation.arguments
        self.q, self.qd = args[:n], args[n : 2 * n]
        theta, self.theta_d = args[2 * n], args[2 * n + 1]
        self.fixed_inputs = args[2 * n + 2 : 2 * n + 5]
        self.ay = args[2 * n + 4]  # the hub's vertical acceleration: linear over the step
        self.symbols = args[2 * n + 5 : 2 * n + 5 + len(derivation.parameters)]
        self.torques = args[2 * n + 5 + len(derivation.parameters) :]
        self.sin_theta, self.cos_theta = sp.Symbol("sin_theta__"), sp.Symbol("cos_theta__")
        self.sin_q = [sp.Symbol(f"sin_q{i}__") for i in range(n)]
        self.cos_q = [sp.Symbol(f"cos_q{i}__") for i in range(n)]
        trig = {sp.sin(theta): self.sin_theta, sp.cos(theta): self.cos_theta}
        trig |= {
            f(q): v
            for q, sq, cq in zip(self.q, self.sin_q, self.cos_q)
            for f, v in ((sp.sin, sq), (sp.cos, cq))
        }
        const = (set(self.fixed_inputs) - {self.ay}) | set(self.symbols)
        # drive power = q'^T F(T = 0) + 1/2 q'^T M' q' (as :mod:`.derive` defines it), from the
        # pieces
        mass = derivation.expressions["mass_matrix"]
        free = derivation.expressions["forcing"].subs({s: 0 for s in self.torques})
        mass_dot = sum((mass.diff(qs) * qds for qs, qds in zip(self.q, self.qd)), sp.zeros(n, n))
        exprs = [
            sp.expand(sp.sympify(e)).subs(trig)
            for e in [*mass, *free, (sp.Matrix(self.qd).T * mass_dot * sp.Matrix(self.qd))[0] / 2]
        ]
        if any(theta in e.free_symbols for e in exprs):
            raise NotImplementedError(
                "theta enters the model other than through sin(theta), cos(theta)"
            )
        coefficients = {}  # constant expression -> symbol

        def coefficient(c):
            if c.is_Number or c.is_Symbol:
                return c
            if c not in coefficients:
                coefficients[c] = sp.Symbol(f"K{len(coefficients)}")
            return coefficients[c]

        polys = []
        for e in exprs:
            e = sp.expand(e)
            trig = sorted(
                (a for a in e.atoms(sp.sin, sp.cos) if not a.free_symbols <= const),
                key=sp.default_sort_key,
            )
            dummies = [sp.Dummy() for _ in trig]
            rest = e.xreplace(dict(zip(trig, dummies)))
            others = sorted(rest.free_symbols - const - set(dummies), key=sp.default_sort_key)
            gens = [*trig, *others]
            if not gens:
                polys.append(coefficient(e))
                continue
            terms = sp.Poly(e, *gens).as_dict(native=False)
            polys.append(
                sp.Add(
                    *[
                        coefficient(c) * sp.Mul(*[g**k for g, k in zip(gens, monomial)])
                        for monomial, c in sorted(terms.items())
                    ]
                )
            )
        self.constants = list(coefficients.items())  # (expression, symbol)
        self.joint_map = derivation.joint_map
        self.cses, self.exprs = sp.cse(polys, symbols=sp.numbered_symbols("e"), list=False)

    def constant_lines(self, indent, names):
        """Lines defining the coefficients K*, with ``names`` mapping the constant symbols to
        source."""
        sp, printer = self.sp, _printer()
        rename = {s: sp.Symbol(names[s.name]) for s in (*self.fixed_inputs, *self.symbols)}
        exprs = [e.xreplace(rename) for e, _ in self.constants]
        cses, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("c"), list=False)
        lines = [f"{indent}{printer.doprint(s)} = {printer.doprint(e)}" for s, e in cses]
        lines += [
            f"{indent}{printer.doprint(s)} = {printer.doprint(e)}"
            for (_, s), e in zip(self.constants, reduced)
        ]
        return lines

    def stage_lines(
        self, indent, tag, q, qd, sin_q, cos_q, sin_theta, cos_theta, theta_d, ay, torques, names
    ):
        """Lines computing the stage's outputs (named ``tag + m00, ... f0, ..., drive``) from the
        source names of the inputs (``sin_q``, ``cos_q``: of the coordinates' sines and cosines;
        ``ay``: of the hub's vertical acceleration at the stage); ``names`` maps the constant
        symbols to source names."""
        sp, printer = self.sp, _balanced_printer()
        rename = {s: sp.Symbol(names[s.name]) for s in (*self.fixed_inputs, *self.symbols)}
        rename |= {
            s: sp.Symbol(v) for s, v in zip((*self.q, *self.qd, *self.torques), (*q, *qd, *torques))
        }
        rename |= {
            self.sin_theta: sp.Symbol(sin_theta),
            self.cos_theta: sp.Symbol(cos_theta),
            self.theta_d: sp.Symbol(theta_d),
            self.ay: sp.Symbol(ay),
        }
        rename |= {s: sp.Symbol(v) for s, v in zip((*self.sin_q, *self.cos_q), (*sin_q, *cos_q))}
        rename |= {s: sp.Symbol(f"{tag}{s.name}") for s, _ in self.cses}
        lines = [
            f"{indent}{tag}{s.name} = {printer.doprint(e.xreplace(rename))}" for s, e in self.cses
        ]
        n = len(self.q)
        outs = (
            [f"{tag}m{i}{j}" for i in range(n) for j in range(n)]
            + [f"{tag}F{i}" for i in range(n)]
            + [f"{tag}mdot"]
        )
        lines += [
            f"{indent}{o} = {printer.doprint(e.xreplace(rename))}" for o, e in zip(outs, self.exprs)
        ]
        for i in range(n):  # F = F(T = 0) + B T
            terms = "".join(
                f" + {torques[j]}"
                if b == 1.0
                else f" - {torques[j]}"
                if b == -1.0
                else f" + {b!r} * {torques[j]}"
                for j, b in enumerate(self.joint_map[i])
                if b
            )
            lines.append(f"{indent}{tag}f{i} = {tag}F{i}{terms}")
        products = " + ".join(f"{qd[i]} * {tag}F{i}" for i in range(n))
        lines.append(f"{indent}{tag}drive = {products} + {tag}mdot")
        return lines


class _Design:
    """What the generated text of a design is written from: its sizes and joint map, where its
    parameters and inputs sit in ``p`` and ``u``, and the source names of its state, read once
    so that each part of the module below is generated from the same layout."""

    def __init__(self, cls):
        self.cls = cls
        self.derivation = cls.model()
        self.lay = layout(cls)
        self.n, self.nj = len(cls.coordinates), len(cls.torque_names)
        self.ny = 2 * self.n
        self.b = self.derivation.joint_map
        pi, ui = self.lay["p"], self.lay["u"]
        self.gear, self.substep = pi["gear_ratio"], pi["max_substep_s"]
        self.mu = pi["bearing_friction_radius_m"]
        self.damping = [pi[c] for c in self.cls.damping_parameters]
        self.spring = [f"p[{pi[c]}]" for c in JOINT_SPRING] if JOINT_SPRING[0] in pi else None
        self.kin = [
            ui[v]
            for v in (
                "wheel_angle_rad",
                "wheel_speed_rad_s",
                "wheel_accel_rad_s2",
                "hub_accel_x_m_s2",
                "hub_accel_y_m_s2",
            )
        ]
        self.tau_i, self.d_i = ui["shaft_torque_Nm"], ui["shaft_damping_Nms_per_rad"]
        # a design declaring ``shaft_law = "accepts"`` evaluates the load's torque law at every
        # stage and integrates its rates (LAW_RATES) as more states
        self.law = None
        if getattr(cls, "shaft_law", None) == "accepts":
            from ..shaft_law import LAW_INPUTS

            self.law = f"({', '.join(f'u[{ui[n]}]' for n in LAW_INPUTS)})"
        self.ne = self.ny + 3 + (len(LAW_RATES) if self.law is not None else 0)
        self.slope_i = ui["hub_accel_y_slope_m_s3"]
        # the rim's and the hub's jerks: theta'' and a_x are taken at the step's mean
        self.jerk = {"theta_dd": ui["wheel_jerk_rad_s3"], "ax": ui["hub_jerk_x_m_s3"]}
        self.symbols = ", ".join(_symbol_source(self.lay, name) for name in cls.symbols.values())
        self.ys = [f"y{i}" for i in range(self.ny)]
        self.qd = self.ys[self.n :]
        self.rows = [f"m{i}{j}" for i in range(self.n) for j in range(self.n)]
        self.force = [f"f{i}" for i in range(self.n)]
        n, b = self.n, self.b
        self.identity = all(
            b[i][j] == (1.0 if i == j else 0.0) for i in range(n) for j in range(self.nj)
        )
        # the shaft (generator, bearing, joint spring) acts on joint 0 alone, taken to be q0
        if any(b[i][0] != (1.0 if i == 0 else 0.0) for i in range(n)):
            raise NotImplementedError(f"{cls.__name__}: the transducer joint's torque is not on q0")
        # the RK4 stages' polynomial, and the names the step's constants have in the stages
        self.stages = StageCode(self.derivation)
        self.names = {
            name: f"s_{name}"
            for name in (*(str(s) for s in self.stages.fixed_inputs), *cls.symbols)
        }

    def rates(self, speeds):
        """The joints' relative speeds w_j = (B^T q')_j as expressions of ``speeds``."""
        if self.identity:
            return list(speeds)
        b = self.b
        return [
            " + ".join(f"{b[k][j]!r} * {speeds[k]}" for k in range(self.n) if b[k][j]) or "0.0"
            for j in range(self.nj)
        ]

    def spring_lines(self, indent, tag, angle, speed):
        """The elastic joint's torque on the transducer joint and its end-stop loss ``ls``
        (none for a design without the elastic joint, whose text stays as it was)."""
        if self.spring is None:
            return []
        return [
            f"{indent}{tag}ts, {tag}ls = joint_spring({', '.join(self.spring)}, {angle}, {speed})",
            f"{indent}{tag}t0 = {tag}t0 - {tag}ts",
        ]

    def torque_lines(self, indent, tag, speed):
        """The shaft's torque ``{tag}tau`` at the stage (the law's, or the step's linearisation)
        and, with the law, its powers ``{tag}pt`` ... (:data:`LAW_RATES`)."""
        if self.law is None:
            return [f"{indent}{tag}tau = tau0 + d_shaft * ({speed} - shaft0)"]
        rates = ", ".join(f"{tag}{r}" for r in LAW_RATES)
        return [f"{indent}{tag}tau, {rates} = law_rates(law, {speed})"]

    def law_rate(self, tag):
        """The law's powers among the derivatives (none without the law)."""
        return [f"{tag}{r}" for r in LAW_RATES] if self.law is not None else []

    def stop_loss(self, tag):
        return f" + {tag}ls" if self.spring else ""

    def step_inputs(self):
        """The tuple ``k`` the rhs functions read the step's held inputs from (their order is
        rhs's docstring's)."""
        kin = ", ".join([*(f"u[{i}]" for i in self.kin[:2]), "s_theta_dd", "s_ax"])
        return f"(gear, {kin}, ay_0, u[{self.tau_i}], u[{self.d_i}], gear * x[{self.n}], ay_slope)"


# -- the module's header: what it was generated from, its imports, its sizes -------------------
def _header(d: _Design) -> str:
    cls, lay = d.cls, d.lay
    design = f"{cls.__module__}.{cls.__qualname__}"
    spring_imports = (
        "from cosim.components.pendulum.runtime import joint_spring, joint_spring_energy"
        if d.spring
        else ""
    )
    speed_names = [c + "_rate" for c in cls.coordinates]
    states = [*cls.coordinates, *speed_names, "E_drive", "E_loss", "E_port"]
    states += [f"law_{rate}" for rate in LAW_RATES] if d.law is not None else []
    law_imports = (
        "\nfrom cosim.components.shaft_law import law_max_slope, law_rates"
        if d.law is not None
        else ""
    )
    return f'''"""Generated by cosim.components.pendulum.codegen for {design}: do not edit.

Equations: {cls.__module__} (sympy.physics.mechanics, cosim.components.pendulum.derive).
p: {", ".join(lay["p"])}
u: {", ".join(lay["u"])}
x: {", ".join(states)}
y: {", ".join(lay["y"])}
"""
import math

from numba import njit

from cosim.components.pendulum.bearing import bearing_stepper
from cosim.components.pendulum.radau import stiff_stepper
from cosim.components.pendulum.runtime import turn
{spring_imports}{law_imports}

NQ = {d.n}
NY = {d.ny}
NE = {d.ne}
JOINT_MAP = {tuple(tuple(r) for r in d.b)!r}
'''


# -- the state derivatives, for the stiff and bearing paths ------------------------------------
def _solve(d: _Design, rows, force):
    """M q'' = F solved in closed form (Cramer's rule for two coordinates: no LAPACK call)."""
    if d.n == 1:
        return [f"{force[0]} / {rows[0]}"]
    if d.n == 2:
        a, bb, c, dd = rows
        return [
            f"({dd} * {force[0]} - {bb} * {force[1]}) / det",
            f"({a} * {force[1]} - {c} * {force[0]}) / det",
        ]
    raise NotImplementedError("the generated kernel solves one or two coordinates")


def _rhs_lines(d: _Design, name, doc, extra_args="", extra_torque=(), extra_loss="", extra_acc=()):
    """The state derivatives at s into the step, as a function ``name``; the ``extra_*`` lines
    add the bearing's friction to the plain rhs."""
    ys, qd, nj = d.ys, d.qd, d.nj
    w = d.rates(qd)
    det = ["    det = m00 * m11 - m01 * m10"] if d.n == 2 else []
    return [
        "@njit(cache=True)",
        f"def {name}(p, u, k, {', '.join(ys)}, s{extra_args}):",
        *doc,
        "    gear = k[0]",
        "    theta = k[1] + k[2] * s + 0.5 * k[3] * s * s",
        "    theta_d = k[2] + k[3] * s",
        "    ay = k[5] + k[9] * s",
        f"    shaft_speed = gear * {qd[0]}",
        *(
            ["    tau = k[6] + k[7] * (shaft_speed - k[8])"]
            if d.law is None
            else [f"    law = {d.law}", *d.torque_lines("    ", "", "shaft_speed")]
        ),
        *[f"    w{j} = {w[j]}" for j in range(nj)],
        *[f"    t{j} = -p[{d.damping[j]}] * w{j}" for j in range(nj)],
        "    t0 = t0 - gear * tau",
        *d.spring_lines("    ", "", ys[0], "w0"),
        *extra_torque,
        f"    {', '.join(d.rows)}, {', '.join(d.force)}, drive, _ = "
        f"model({', '.join(ys)}, theta, theta_d, k[3], k[4], ay, "
        f"{d.symbols}, {', '.join(f't{j}' for j in range(nj))})",
        *det,
        *[f"    a{i} = {e}" for i, e in enumerate(_solve(d, d.rows, d.force))],
        *extra_acc,
        "    loss = "
        + " + ".join(f"p[{d.damping[j]}] * w{j} * w{j}" for j in range(nj))
        + d.stop_loss("")
        + extra_loss,
        f"    return ({', '.join(qd)}, {', '.join(f'a{i}' for i in range(d.n))}, "
        f"drive, loss, {', '.join(['-tau * shaft_speed', *d.law_rate('')])})",
    ]


def _rhs(d: _Design) -> str:
    """``rhs``: what the Radau IIA path (:mod:`.radau`) integrates."""
    doc = [
        '    """d/dt of (*q, *qd, E_drive, E_loss, E_port) at s into the step; '
        "k = (gear, theta0, theta_d0,",
        "    theta_dd, ax (the step's means), ay at the start, tau0, d, shaft speed at the start,",
        "    ay's slope): ay",
        '    linear over the step."""',
    ]
    return "\n".join(_rhs_lines(d, "rhs", doc))


def _rhs_into(d: _Design) -> str:
    """``rhs_into``: rhs of a state vector into an array, the interface :mod:`.radau` takes."""
    ny = d.ny
    return "\n".join(
        [
            "@njit(cache=True)",
            "def rhs_into(p, u, k, y, s, out):",
            f"    r = rhs(p, u, k, {', '.join(f'y[{i}]' for i in range(ny))}, s)",
            *[f"    out[{i}] = r[{i}]" for i in range(d.ne)],
        ]
    )


def _rhs_bearing(d: _Design) -> str:
    """``rhs_bearing``: rhs with the bearing's friction, what :mod:`.bearing` integrates."""
    doc = [
        '    """rhs with the bearing friction -sign mu_r |F_A| on the transducer joint (sign:',
        "    that of its speed over the phase), the friction's power in E_loss; ``stuck``: q0",
        '    held (q0\'\' = 0, the other rows solved with it), its speed 0 given."""',
    ]
    friction = [  # the bearing's torque -sign mu_r |F_A| on joint 0 and its loss
        f"    load = pivot_load({', '.join(d.ys)}, theta, theta_d, k[3], k[4], ay, {d.symbols})",
        f"    tf = sign * p[{d.mu}] * load",
        "    t0 = t0 - tf",
    ]
    stuck = ["    if stuck:", "        a0 = 0.0", *(["        a1 = f1 / m11"] if d.n == 2 else [])]
    return "\n".join(
        _rhs_lines(d, "rhs_bearing", doc, ", sign, stuck", friction, " + tf * w0", stuck)
    )


def _bearing_rates(d: _Design) -> str:
    """``bearing_rates``: rhs_bearing of a state vector into an array, for :mod:`.bearing`."""
    return "\n".join(
        [
            "@njit(cache=True)",
            "def bearing_rates(p, u, k, y, s, sign, stuck, out):",
            '    """rhs_bearing of the state vector y into out."""',
            f"    r = rhs_bearing(p, u, k, {', '.join(f'y[{i}]' for i in range(d.ny))}, s, sign, "
            "stuck)",
            *[f"    out[{i}] = r[{i}]" for i in range(d.ne)],
        ]
    )


# -- advance: the RK4 path written out stage by stage, and the hand-overs ----------------------
def _stage(d: _Design, tag, yq, yqd, sin_theta, cos_theta, theta_d, ay, indent, first=False):
    """Lines of one RK4 stage at the states yq, yqd: its derivatives ``tag_0 .. tag_{ny + 2}``
    (the sines and cosines of the coordinates turned from those at the start, unless
    ``first``: turning is cheaper than a sin and a cos per stage)."""
    n, nj = d.n, d.nj
    wr = d.rates(yqd)
    if first:
        sq, cq, lines = [f"sq{i}_0" for i in range(n)], [f"cq{i}_0" for i in range(n)], []
    else:
        sq, cq = [f"{tag}sq{i}" for i in range(n)], [f"{tag}cq{i}" for i in range(n)]
        lines = [
            f"{indent}{sq[i]}, {cq[i]} = turn(sq{i}_0, cq{i}_0, {yq[i]}, {yq[i]} - x{i}_0)"
            for i in range(n)
        ]
    lines += [
        f"{indent}{tag}shaft = gear * {yqd[0]}",
        *d.torque_lines(indent, tag, f"{tag}shaft"),
        *[f"{indent}{tag}w{j} = {wr[j]}" for j in range(nj)],
        *[f"{indent}{tag}t{j} = -damp{j} * {tag}w{j}" for j in range(nj)],
        f"{indent}{tag}t0 = {tag}t0 - gear * {tag}tau",
        *d.spring_lines(indent, tag, yq[0], f"{tag}w0"),
    ]
    torques = [f"{tag}t{j}" for j in range(nj)]
    lines += d.stages.stage_lines(
        indent, tag, yq, yqd, sq, cq, sin_theta, cos_theta, theta_d, ay, torques, d.names
    )
    r = [f"{tag}m{i}{j}" for i in range(n) for j in range(n)]
    f = [f"{tag}f{i}" for i in range(n)]
    if n == 2:
        lines.append(f"{indent}{tag}det = {r[0]} * {r[3]} - {r[1]} * {r[2]}")
        acc = [
            f"({r[3]} * {f[0]} - {r[1]} * {f[1]}) / {tag}det",
            f"({r[0]} * {f[1]} - {r[2]} * {f[0]}) / {tag}det",
        ]
    else:
        acc = [f"{f[0]} / {r[0]}"]
    loss = " + ".join(f"damp{j} * {tag}w{j} * {tag}w{j}" for j in range(nj)) + d.stop_loss(tag)
    derivs = [*yqd, *acc, f"{tag}drive", loss, f"-{tag}tau * {tag}shaft", *d.law_rate(tag)]
    lines += [f"{indent}{tag}{i} = {e}" for i, e in enumerate(derivs)]
    return lines


def _staged(d: _Design, tag, prev, scale):
    """A stage's state y + scale * prev (y itself without prev), as (lines, q names, qd names)."""
    n, ny = d.n, d.ny
    if prev is None:
        return [], d.ys[:n], d.ys[n:ny]
    lines = [f"        {tag}y{i} = y{i} + {scale} * {prev}{i}" for i in range(ny)]
    return lines, [f"{tag}y{i}" for i in range(n)], [f"{tag}y{i}" for i in range(n, ny)]


def _theta_at(time, suffix):
    """The rim's angle, its sine and cosine and its speed at ``time`` into the step (theta''
    held): the sine and cosine turned from the start's, as the coordinates' are."""
    return [
        f"        theta{suffix} = theta0 + theta_d0 * {time} + 0.5 * s_theta_dd * {time} * {time}",
        f"        sin{suffix}, cos{suffix} = "
        f"turn(sin_0, cos_0, theta{suffix}, theta{suffix} - theta0)",
        f"        theta_d{suffix} = theta_d0 + s_theta_dd * {time}",
        f"        ay{suffix} = ay_0 + ay_slope * {time}",
    ]


def _advance_setup(d: _Design) -> list[str]:
    """``advance``'s signature and what stays fixed over the step: the inputs and parameters
    under their stage names, the stage polynomial's coefficients (once a call, not a stage),
    the start state and its sines and cosines."""
    n, nj, cls = d.n, d.nj, d.cls
    fixed = zip(d.stages.fixed_inputs, d.kin[2:])
    return [
        "@njit(cache=True)",
        "def advance(p, x, u, t, h):",
        f"    gear = p[{d.gear}]",
        f"    theta0 = u[{d.kin[0]}]",
        f"    theta_d0 = u[{d.kin[1]}]",
        *[
            f"    {d.names[str(sym)]} = u[{i}]"
            + (f" + 0.5 * h * u[{d.jerk[str(sym)]}]" if str(sym) in d.jerk else "")
            for sym, i in fixed
        ],
        *[
            f"    {d.names[sym]} = {_symbol_source(d.lay, name)}"
            for sym, name in cls.symbols.items()
        ],
        *[f"    damp{j} = p[{d.damping[j]}]" for j in range(nj)],
        f"    tau0 = u[{d.tau_i}]",
        f"    d_shaft = u[{d.d_i}]",
        f"    shaft0 = gear * x[{n}]",
        *([f"    law = {d.law}"] if d.law is not None else []),
        f"    ay_slope = u[{d.slope_i}]",
        "    ay_0 = s_ay - 0.5 * h * ay_slope",  # s_ay: the step's mean
        *d.stages.constant_lines("    ", d.names),
        f"    n_sub = max(1, math.ceil(h / p[{d.substep}] - 1e-9))",
        "    dt = h / n_sub",
        *[f"    y{i} = x[{i}]" for i in range(d.ne)],
        "    sin_0 = math.sin(theta0)",
        "    cos_0 = math.cos(theta0)",
        *[f"    x{i}_0 = x[{i}]" for i in range(n)],
        *[f"    sq{i}_0 = math.sin(x{i}_0)" for i in range(n)],
        *[f"    cq{i}_0 = math.cos(x{i}_0)" for i in range(n)],
    ]


def _damping_trace(d: _Design) -> tuple[dict, str]:
    """C = B diag(c) B^T + n^2 d e0 e0^T (the entries c_ik as source, the shaft's n^2 d added
    in the text) and trace(M^-1 C), the damping rate that decides whether RK4 is stable."""
    n, nj, b = d.n, d.nj, d.b
    cmat = {}
    for i in range(n):
        for k in range(n):
            terms = [
                f"{b[i][j] * b[k][j]!r} * p[{d.damping[j]}]" for j in range(nj) if b[i][j] * b[k][j]
            ]
            cmat[i, k] = " + ".join(terms) or "0.0"
    if n == 1:
        return cmat, "(c00) / m00"
    return cmat, "((m11 * c00 - m01 * c10) + (m00 * c11 - m10 * c01)) / det"


def _advance_dispatch(d: _Design, q1, qd1) -> list[str]:
    """The first stage at the start of the step, whose mass matrix also gives the damping
    rate, and the hand-overs it decides: the bearing's located stick and slip phases (on
    sub-steps RK4 is stable on) when it has friction, Radau IIA when RK4 would be unstable."""
    n = d.n
    cmat, trace = _damping_trace(d)
    k = d.step_inputs()
    return [
        *_stage(d, "k1_", q1, qd1, "sin_0", "cos_0", "theta_d0", "ay_0", "    ", True),
        *[f"    c{i}{j} = {cmat[i, j]}" for i in range(n) for j in range(n)],
        # the law's largest slope: conservative across the bridge's kink (the held damping
        # is the step's start's line's, the off line's on a pulse's way up)
        f"    c00 = c00 + {'law_max_slope(law)' if d.law is not None else 'd_shaft'} * gear * gear",
        *[f"    {v} = k1_{v}" for v in d.rows],
        *(["    det = m00 * m11 - m01 * m10"] if n == 2 else []),
        f"    if p[{d.mu}] > 0.0:",
        f"        k = {k}",
        f"        n_rk4 = max(n_sub, math.ceil({trace} * h / {STIFF_RATE_STEP!r}))",
        "        advance_bearing(p, u, k, x, h, n_rk4)",
        "        return",
        f"    if {trace} * h / n_sub > {STIFF_RATE_STEP!r}:",
        f"        k = {k}",
        "        advance_stiff(p, u, k, x, h, n_sub)",
        "        return",
    ]


def _rk4_loop(d: _Design, q1, qd1) -> list[str]:
    """The RK4 sub-steps, every stage written out: the first stage of sub-step 0 is the
    dispatch's, stages 2 and 3 share theta at the half step, and the end's theta serves the
    next sub-step's first stage."""
    lines = [
        "    sin_s, cos_s, theta_d_s, ay_s = sin_0, cos_0, theta_d0, ay_0",
        "    for j in range(n_sub):",
        "        s = j * dt",
        "        if j > 0:",
        *_stage(d, "k1_", q1, qd1, "sin_s", "cos_s", "theta_d_s", "ay_s", "            "),
        *_theta_at("(s + 0.5 * dt)", "_h"),
    ]
    for tag, prev, scale, suffix in (
        ("k2_", "k1_", "0.5 * dt", "_h"),
        ("k3_", "k2_", "0.5 * dt", "_h"),
        ("k4_", "k3_", "dt", "_1"),
    ):
        if tag == "k4_":
            lines += _theta_at("(s + dt)", "_1")
        staged, qn, qdn = _staged(d, tag, prev, scale)
        lines += staged
        lines += _stage(
            d,
            tag,
            qn,
            qdn,
            f"sin{suffix}",
            f"cos{suffix}",
            f"theta_d{suffix}",
            f"ay{suffix}",
            " " * 8,
        )
    lines += [
        f"        {y} = {y} + dt / 6 * (k1_{i} + 2 * k2_{i} + 2 * k3_{i} + k4_{i})"
        for i, y in enumerate(f"y{i}" for i in range(d.ne))
    ]
    lines += ["        sin_s = sin_1", "        cos_s = cos_1", "        theta_d_s = theta_d_1"]
    lines += ["        ay_s = ay_1"]
    return lines


def _advance(d: _Design) -> str:
    """``advance(p, x, u, t, h)``: the kernel's step (the module docstring)."""
    _, q1, qd1 = _staged(d, "k1_", None, None)
    return "\n".join(
        [
            *_advance_setup(d),
            *_advance_dispatch(d, q1, qd1),
            *_rk4_loop(d, q1, qd1),
            *[f"    x[{i}] = y{i}" for i in range(d.ne)],
        ]
    )


# -- outputs -----------------------------------------------------------------------------------
def _output_expressions(d: _Design) -> dict[str, str]:
    """Each output's expression in the state (NotImplementedError for an output the generator
    does not know: a design's new output needs its expression here)."""
    n, ny, cls = d.n, d.ny, d.cls
    out_expr = {
        "shaft_speed_rad_s": f"gear * x[{n}]",
        "shaft_angle_rad": "gear * x[0]",
        "joint_speed_rad_s": f"x[{n}]",
        "joint_angle_rad": "x[0]",
        "E_in_drive_J": f"x[{ny}]",
        "E_loss_damping_J": f"x[{ny + 1}]",
        "E_port_shaft_J": f"x[{ny + 2}]",
        "E_stored_kinetic_J": "kinetic",
    }
    if d.law is not None:  # the law's integrals, and the shaft work the generator books
        from ..shaft_law import INTEGRALS

        out_expr[INTEGRALS[0][0]] = f"-x[{ny + 2}]"
        out_expr |= {name: f"x[{ny + 3 + j}]" for j, (name, _) in enumerate(INTEGRALS[1:])}
    if d.spring:
        out_expr["E_stored_spring_J"] = f"joint_spring_energy({', '.join(d.spring[:6])}, x[0])"
    for i, c in enumerate(cls.coordinates[1:], start=1):
        out_expr |= {f"{c}_rad": f"x[{i}]", f"{c}_rate_rad_s": f"x[{n + i}]"}
    missing = [name for name in d.lay["y"] if name not in out_expr]
    if missing:
        raise NotImplementedError(f"{cls.__name__}: no kernel expression for the outputs {missing}")
    return out_expr


def _outputs(d: _Design) -> str:
    """``outputs(p, x, u, y)``: the kernel's outputs, in declaration order."""
    out_expr = _output_expressions(d)
    state = ", ".join(f"x[{i}]" for i in range(d.ny))
    return "\n".join(
        [
            "@njit(cache=True)",
            "def outputs(p, x, u, y):",
            f"    gear = p[{d.gear}]",
            f"    kinetic = kinetic_energy({state}, {d.symbols})",
            *[f"    y[{j}] = {out_expr[name]}  # {name}" for j, name in enumerate(d.lay["y"])],
        ]
    )


def module_source(cls) -> str:
    """The text of the design's generated module (the module docstring), in the order numba
    needs: a function is defined before the functions that call it."""
    d = _Design(cls)
    return "\n\n\n".join(
        [
            _header(d),
            model_source(d.derivation),
            kinetic_source(d.derivation),
            _rhs(d),
            _advance(d),
            _outputs(d),
            _rhs_into(d),
            "advance_stiff = stiff_stepper(rhs_into, NY, NE, __name__)",
            pivot_load_source(d.derivation),
            _rhs_bearing(d),
            _bearing_rates(d),
            "advance_bearing = bearing_stepper(bearing_rates, NQ, NY, NE, __name__)",
        ]
    )


if __name__ == "__main__":  # python -m cosim.components.pendulum.codegen: after editing a design
    for written in write_shipped(package_designs()):
        print(written)
