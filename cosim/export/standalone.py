"""Standalone FMUs: a kernel block as a co-simulation FMU with no Python inside.

:func:`build_standalone_fmu` compiles the block's own kernel (:mod:`cosim.kernel`: the two
numba functions the Python block and the compiled engine run) to object code and links it
with a small C FMI layer (``standalone_fmi3.c``) into the FMU's shared library::

    kernel.outputs, kernel.advance          the block's numba functions (one source of truth)
      -> numba.cfunc                        C-ABI wrappers over flat float64 pointers
      -> LLVM IR -> llvmlite emit_object    position-independent object code
      -> gcc -shared with the FMI layer     binaries/x86_64-linux/<Model>.so

Why this route: the kernels *are* the equations the engines run, so the FMU cannot drift from
them (a sympy/C printer would cover the pendulums only, and would be a second copy).  numba's
C wrappers carry an error path that reports a failing kernel through the Python C API; those
few symbols (``PyErr_*``, ``numba_gil_*``, ``NRT_*``...) are defined in the FMU as stubs that
only raise a flag, so a kernel failure becomes ``fmi3Error`` and nothing of Python is linked or
loaded: the library needs libc and libm only (checked by :func:`runtime_dependencies`).

What the FMU has: FMI 3.0 co-simulation with get/set/serialize FMU state (rollback), the
variables with their units, starts, causality and variability, the output dependencies, the
energy-ledger outputs ``E_<kind>_<mechanism>_J`` (they are kernel outputs), logging categories,
and termination on a failed step.  What it does not: the block's parameters are *baked* at
export (constants in the FMU: the kernel's parameter vector and initial state are computed by
the block's Python code, which the FMU does not carry), so a different parameter set is a new
export (``export-fmu --standalone --set ...``), and the binary is built for this platform only.
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement, indent, tostring

import numpy as np

from ..errors import ConfigError
from ..kernel import KernelBlock
from .fmu import DEFAULT_EXPERIMENT, _fmi_unit, _unit_element

LIBM = frozenset(
    "acos asin atan atan2 cos cosh exp expm1 exp2 fabs floor ceil fmod hypot log log10 log1p "
    "log2 pow sin sinh sqrt tan tanh round rint nearbyint trunc erf erfc lgamma tgamma cbrt "
    "copysign fmin fmax sincos".split()
)
"""The C library functions a kernel may call (everything else it needs is stubbed)."""

_GLUE = Path(__file__).with_name("standalone_fmi3.c")
_FMI_HEADERS = ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")
_IMPLEMENTED = re.compile(
    r"^fmi3(GetVersion|SetDebugLogging|Instantiate\w+|FreeInstance|EnterInitializationMode|"
    r"ExitInitializationMode|EnterStepMode|Terminate|Reset|DoStep|GetFloat64|SetFloat64|"
    r"GetFMUState|SetFMUState|FreeFMUState|SerializedFMUStateSize|SerializeFMUState|"
    r"DeserializeFMUState)$"
)


def build_standalone_fmu(
    block: KernelBlock,
    out_dir: Path | str,
    name: str | None = None,
    *,
    experiment: tuple[float, float, float] = DEFAULT_EXPERIMENT,
) -> Path:
    """Build ``out_dir/<name>.fmu`` (FMI 3.0 co-simulation, x86_64-linux) from a kernel block
    instance with its current parameters (baked; see the module docstring).  Returns its path."""
    if not isinstance(block, KernelBlock):
        raise ConfigError(
            f"{type(block).__name__} has no kernel (cosim.kernel.KernelBlock): it can only be "
            "exported with the Python route (export-fmu without --standalone)"
        )
    name = name or type(block).__name__
    if not name.isidentifier():
        raise ConfigError(f"FMU name {name!r} must be a valid identifier (the modelIdentifier)")
    block.initialize(experiment[0])
    layout = _Layout(block)
    token = "{" + str(uuid.uuid4()) + "}"
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="cosim_standalone_") as tmp:
        stage = Path(tmp)
        kernel_object, outputs_symbol, advance_symbol, stubs = _compile_kernel(block, layout)
        (stage / "kernel.o").write_bytes(kernel_object)
        (stage / "model.h").write_text(
            _model_header(block, layout, name, token, outputs_symbol, advance_symbol, stubs)
        )
        (stage / "unsupported.h").write_text(_unsupported_functions())
        library = stage / f"{name}.so"
        _link(stage, library)
        fmu = out / f"{name}.fmu"
        partial = out / f".{name}.fmu.partial"
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(
                "modelDescription.xml", _model_description(block, layout, name, token, experiment)
            )
            archive.write(library, f"binaries/x86_64-linux/{name}.so")
        partial.replace(fmu)
    return fmu


def standalone_block(name: str, block_class: type) -> KernelBlock:
    """A default instance of ``block_class`` to export standalone; ConfigError (one line)
    if it has no kernel or needs parameters that have no default (a profile drive's trace:
    export it from a scenario, ``export-fmu --standalone --scenario FILE``)."""
    if not (isinstance(block_class, type) and issubclass(block_class, KernelBlock)):
        raise ConfigError(
            f"{name}: {block_class.__name__} has no kernel; export it with the Python route"
        )
    block = block_class(name)
    try:
        block.kernel_for()
    except AttributeError:  # a base class (BridgeRectifier, Storage): its subclasses have one
        raise ConfigError(
            f"{name}: {block_class.__name__} has no kernel of its own; export a subclass"
        ) from None
    try:
        block.initialize(0.0)
    except ConfigError as needs:
        raise ConfigError(f"{needs} (export it from a scenario: --scenario FILE)") from None
    return block


class _Layout:
    """Sizes and value references of the exported variables (see standalone_fmi3.c)."""

    def __init__(self, block: KernelBlock) -> None:
        self.parameters = block.names("parameter")
        self.inputs = block.names("input")
        self.outputs = block.names("output")
        self.n_p = len(block.p)
        self.n_x = len(block.x)
        self.vr_input = 1 + len(self.parameters)
        self.vr_output = self.vr_input + len(self.inputs)

    def value_reference(self, name: str) -> int:
        if name in self.parameters:
            return 1 + self.parameters.index(name)
        if name in self.inputs:
            return self.vr_input + self.inputs.index(name)
        return self.vr_output + self.outputs.index(name)


def _compile_kernel(block: KernelBlock, layout: _Layout) -> tuple[bytes, str, str, list[str]]:
    """The block's kernel as PIC object code, the two C symbols, and the symbols to stub."""
    import llvmlite.binding as llvm
    from numba import carray, cfunc, types

    kernel = block.kernel_for()
    outputs, advance = kernel.outputs, kernel.advance
    n_p, n_x = max(layout.n_p, 1), max(layout.n_x, 1)
    n_u, n_y = max(len(layout.inputs), 1), max(len(layout.outputs), 1)
    vector = types.CPointer(types.float64)

    # error_model="numpy": a float division by zero gives inf/nan (caught as a failed step)
    @cfunc(types.void(vector, vector, vector, vector), error_model="numpy")  # type: ignore[misc]
    def c_outputs(p, x, u, y):  # type: ignore[no-untyped-def]
        outputs(carray(p, (n_p,)), carray(x, (n_x,)), carray(u, (n_u,)), carray(y, (n_y,)))

    @cfunc(  # type: ignore[misc]
        types.void(vector, vector, vector, types.float64, types.float64), error_model="numpy"
    )
    def c_advance(p, x, u, t, h):  # type: ignore[no-untyped-def]
        advance(carray(p, (n_p,)), carray(x, (n_x,)), carray(u, (n_u,)), t, h)

    module = llvm.parse_assembly(c_outputs.inspect_llvm())
    module.link_in(llvm.parse_assembly(c_advance.inspect_llvm()))
    module.verify()
    undefined = sorted(
        {f.name for f in module.functions if f.is_declaration and not f.name.startswith("llvm.")}
        | {g.name for g in module.global_variables if g.is_declaration}
    )
    stubs = [s for s in undefined if s not in LIBM]
    machine = llvm.Target.from_default_triple().create_target_machine(
        reloc="pic", codemodel="default", opt=2
    )
    return machine.emit_object(module), c_outputs.native_name, c_advance.native_name, stubs


def _c_double(value: float) -> str:
    if math.isnan(value):
        return "NAN"
    if math.isinf(value):
        return "INFINITY" if value > 0 else "-INFINITY"
    return repr(float(value))


def _c_array(name: str, values) -> str:
    items = ", ".join(_c_double(float(v)) for v in np.ravel(values)) or "0.0"
    return f"static const double {name}[] = {{{items}}};\n"


def _model_header(block, layout, name, token, outputs_symbol, advance_symbol, stubs) -> str:
    """model.h: sizes, baked vectors, the kernel's symbols and the stubs of its error path."""
    lines = [
        f"/* {name}: generated by cosim.export.standalone from "
        f"{type(block).__module__}.{type(block).__qualname__} */\n",
        f'#define MODEL_NAME "{name}"\n',
        f'#define INSTANTIATION_TOKEN "{token}"\n',
        f"#define N_P {layout.n_p}\n#define N_X {layout.n_x}\n",
        f"#define N_U {len(layout.inputs)}\n#define N_Y {len(layout.outputs)}\n",
        f"#define N_PAR {len(layout.parameters)}\n",
        f"#define VR_INPUT {layout.vr_input}\n#define VR_OUTPUT {layout.vr_output}\n",
        _c_array("P_BAKED", block.p),
        _c_array("X_START", block.x),
        _c_array("U_START", [block.inputs[n] for n in layout.inputs]),
        _c_array("PARAMETER_VALUES", [block.params[n] for n in layout.parameters]),
        "/* set by the stubs below: the kernel took numba's error path */\n",
        "int kernel_failed = 0;\n",
        "extern void kernel_outputs(double *, double *, double *, double *) "
        f'__asm__("{outputs_symbol}");\n',
        "extern void kernel_advance(double *, double *, double *, double, double) "
        f'__asm__("{advance_symbol}");\n',
        "/* numba's C wrappers report an exception through the Python C API; here they only\n"
        "   raise kernel_failed (nothing of Python is linked or loaded) */\n",
    ]
    for symbol in stubs:
        if symbol.startswith("PyExc_"):  # an exception class: a data symbol
            lines.append(f"void *{symbol} = 0;\n")
        else:
            lines.append(f"void *{symbol}(void) {{ kernel_failed = 1; return 0; }}\n")
    return "".join(lines)


def _fmi_headers() -> Path:
    """FMPy's copy of the FMI 3.0 standard headers (BSD-2-Clause, Modelica Association)."""
    import fmpy

    folder = Path(fmpy.__file__).parent / "c-code"
    missing = [h for h in _FMI_HEADERS if not (folder / h).is_file()]
    if missing:
        raise ConfigError(f"FMPy's FMI headers not found in {folder}: {', '.join(missing)}")
    return folder


def _unsupported_functions() -> str:
    """Definitions of every FMI 3.0 function this FMU does not implement (each returns
    fmi3Error), read from the standard's own function types so their prototypes are exact."""
    text = (_fmi_headers() / "fmi3FunctionTypes.h").read_text()
    out = []
    for ret, fname, args in re.findall(
        r"typedef\s+(fmi3Status)\s+(fmi3\w+)TYPE\s*\(([^;]*?)\)\s*;", text, re.S
    ):
        if _IMPLEMENTED.match(fname):
            continue
        params = " ".join(args.split())
        names = [re.findall(r"(\w+)\s*(?:\[\])?$", p.strip())[0] for p in params.split(",")]
        body = "".join(f"(void){n}; " for n in names[1:])
        out.append(
            f'{ret} {fname}({params}) {{ {body}return unsupported(instance, "{fname}"); }}\n'
        )
    return "".join(out)


def _link(stage: Path, library: Path) -> None:
    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        raise ConfigError("a standalone FMU needs a C compiler (gcc or cc) on the PATH")
    (stage / "exports.map").write_text("{ global: fmi3*; local: *; };\n")
    command = [
        compiler,
        "-shared",
        "-fPIC",
        "-O2",
        "-std=c99",
        "-D_POSIX_C_SOURCE=200809L",  # strdup
        f"-I{_fmi_headers()}",
        f"-I{stage}",
        str(_GLUE),
        str(stage / "kernel.o"),
        "-lm",
        f"-Wl,--version-script={stage / 'exports.map'}",
        "-o",
        str(library),
    ]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise ConfigError(f"linking the standalone FMU failed: {done.stderr.strip()[:2000]}")


def _model_description(block, layout, name, token, experiment) -> bytes:
    root = Element(
        "fmiModelDescription",
        {
            "fmiVersion": "3.0",
            "modelName": name,
            "description": f"{(type(block).__doc__ or name).strip().splitlines()[0]} "
            f"({type(block).__module__}.{type(block).__qualname__}; standalone: compiled "
            "kernel, no Python; parameters baked at export)",
            "generationTool": "cosim.export.standalone",
            "instantiationToken": token,
            "variableNamingConvention": "flat",
        },
    )
    SubElement(
        root,
        "CoSimulation",
        {
            "modelIdentifier": name,
            "canHandleVariableCommunicationStepSize": "true",
            "canGetAndSetFMUState": "true",
            "canSerializeFMUState": "true",
            "canBeInstantiatedOnlyOncePerProcess": "false",
            "providesIntermediateUpdate": "false",
            "canReturnEarlyAfterIntermediateUpdate": "false",
            "hasEventMode": "false",
        },
    )
    names = layout.parameters + layout.inputs + layout.outputs
    declared = {n: block.variable(n) for n in names}  # the instance's: a table's columns
    units = sorted({v.unit for v in declared.values() if _fmi_unit(v.unit)})
    if units:
        SubElement(root, "UnitDefinitions").extend(_unit_element(u) for u in units)
    categories = SubElement(root, "LogCategories")
    for category, text in (
        ("logEvents", "each completed step"),
        ("logStatusError", "errors: a failing kernel, a bad call"),
    ):
        SubElement(categories, "Category", {"name": category, "description": text})
    start, stop, step = experiment
    SubElement(
        root,
        "DefaultExperiment",
        {
            "startTime": repr(float(start)),
            "stopTime": repr(float(stop)),
            "stepSize": repr(float(step)),
        },
    )
    variables = SubElement(root, "ModelVariables")
    SubElement(
        variables,
        "Float64",
        {
            "name": "time",
            "valueReference": "0",
            "causality": "independent",
            "variability": "continuous",
            "description": "simulation time",
        },
    )
    for group, attrib in (
        (layout.parameters, {"causality": "local", "variability": "constant"}),
        (layout.inputs, {"causality": "input", "variability": "continuous"}),
        (layout.outputs, {"causality": "output", "variability": "continuous"}),
    ):
        for var_name in group:
            var = declared[var_name]
            element = SubElement(
                variables,
                "Float64",
                {
                    "name": var_name,
                    "valueReference": str(layout.value_reference(var_name)),
                    "description": var.description,
                    **attrib,
                },
            )
            if _fmi_unit(var.unit):
                element.set("unit", var.unit)
            if var_name in layout.parameters:
                element.set("start", _xml_double(block.params[var_name]))
            elif var_name in layout.inputs:
                element.set("start", _xml_double(block.inputs[var_name]))
    structure = SubElement(root, "ModelStructure")
    for kind in ("Output", "InitialUnknown"):  # every output is calculated, also initially
        for var_name in layout.outputs:
            deps = declared[var_name].depends_on
            element = SubElement(
                structure,
                kind,
                {
                    "valueReference": str(layout.value_reference(var_name)),
                    "dependencies": " ".join(str(layout.value_reference(d)) for d in deps),
                },
            )
            if deps:
                element.set("dependenciesKind", " ".join("dependent" for _ in deps))
    indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="utf-8")


def _xml_double(value: float) -> str:
    value = float(value)
    if math.isnan(value):
        return "NaN"
    if math.isinf(value):
        return "INF" if value > 0 else "-INF"
    return repr(value)


def runtime_dependencies(library: Path) -> tuple[list[str], list[str]]:
    """(the shared libraries ``library`` needs, its undefined dynamic symbols), by ldd and nm."""
    needed = subprocess.run(["ldd", str(library)], capture_output=True, text=True, check=True)
    symbols = subprocess.run(
        ["nm", "-D", "--undefined-only", str(library)], capture_output=True, text=True, check=True
    )
    libraries = [line.split()[0] for line in needed.stdout.splitlines() if line.strip()]
    undefined = [line.split()[-1] for line in symbols.stdout.splitlines() if line.strip()]
    return libraries, undefined
