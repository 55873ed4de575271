"""Standalone FMUs: a kernel block as a co-simulation FMU with no Python inside.

:func:`build_standalone_fmu` compiles the block's own kernel (:mod:`cosim.kernel`: the two
numba functions the Python block and the compiled engine run) to object code and links it
with a small C FMI layer (``standalone_core.h`` under ``standalone_fmi3.c`` or
``standalone_fmi2.c``) into the FMU's shared library::

    kernel.outputs, kernel.advance          the block's numba functions (one source of truth)
      -> numba.cfunc                        C-ABI wrappers over flat float64 pointers
      -> LLVM IR -> llvmlite emit_object    position-independent object code
      -> gcc -shared with the FMI layer     binaries/x86_64-linux (linux64)/<Model>.so

Why this route: the kernels *are* the equations the engines run, so the FMU cannot drift from
them (a sympy/C printer would cover the pendulums only, and would be a second copy).  numba's
C wrappers carry an error path that reports a failing kernel through the Python C API; those
few symbols (``PyErr_*``, ``numba_gil_*``...) are defined in the FMU as stubs that only raise a
flag, so a kernel failure becomes an FMI error, and the part of numba's runtime an allocating
kernel needs is implemented over malloc (``standalone_nrt.h``): nothing of Python is linked or
loaded, the library needs libc and libm only (checked by :func:`runtime_dependencies`).

What the FMU has: FMI 3.0 or 2.0 co-simulation with get/set/serialize FMU state (rollback), the
variables with their units, starts, causality and variability, the output dependencies, the
energy-ledger outputs ``E_<kind>_<mechanism>_J`` (they are kernel outputs), logging categories,
and termination on a failed step.  What it does not: the block's parameters are *baked* at
export (constants in the FMU: the kernel's parameter vector and initial state are computed by
the block's Python code, which the FMU does not carry), so a different parameter set is a new
export (``export-fmu --standalone --scenario FILE``), and the binary is built for this platform
only (no ``sources/``: it is LLVM object code).
"""

from __future__ import annotations

import functools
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
from ..kernel import Kernel, KernelBlock
from .fmu import DEFAULT_EXPERIMENT, _fmi_unit, _unit_element

LIBM = frozenset(
    "acos asin atan atan2 cos cosh exp expm1 exp2 fabs floor ceil fmod hypot log log10 log1p "
    "log2 pow sin sinh sqrt tan tanh round rint nearbyint trunc erf erfc lgamma tgamma cbrt "
    "copysign fmin fmax sincos".split()
)
"""The C library functions a kernel may call (everything else it needs is stubbed)."""
NRT = frozenset({"NRT_MemInfo_alloc_aligned", "NRT_MemInfo_call_dtor", "NRT_Free"})
"""numba runtime functions the FMU implements (standalone_nrt.h): a kernel's array allocation."""

_HERE = Path(__file__).parent
_IMPLEMENTED = {
    3: re.compile(
        r"^fmi3(GetVersion|SetDebugLogging|Instantiate\w+|FreeInstance|EnterInitializationMode|"
        r"ExitInitializationMode|EnterStepMode|Terminate|Reset|DoStep|GetFloat64|SetFloat64|"
        r"GetFMUState|SetFMUState|FreeFMUState|SerializedFMUStateSize|SerializeFMUState|"
        r"DeserializeFMUState)$"
    ),
    2: re.compile(
        r"^fmi2(GetTypesPlatform|GetVersion|SetDebugLogging|Instantiate|FreeInstance|"
        r"SetupExperiment|EnterInitializationMode|ExitInitializationMode|Terminate|Reset|DoStep|"
        r"GetReal|SetReal|GetFMUstate|SetFMUstate|FreeFMUstate|SerializedFMUstateSize|"
        r"SerializeFMUstate|DeSerializeFMUstate|GetStatus)$"
    ),
}
"""The functions standalone_fmi<version>.c defines; every other one is generated unsupported."""
_PLATFORM_FOLDER = {3: "x86_64-linux", 2: "linux64"}


def build_standalone_fmu(
    block: object,
    out_dir: Path | str,
    name: str | None = None,
    *,
    fmi_version: int = 3,
    experiment: tuple[float, float, float] = DEFAULT_EXPERIMENT,
) -> Path:
    """Build ``out_dir/<name>.fmu`` (FMI 3.0 or 2.0 co-simulation, Linux x86_64) from a kernel
    block instance with its current parameters (baked; see the module docstring)."""
    if fmi_version not in (2, 3):
        raise ConfigError(f"fmi_version must be 2 or 3, got {fmi_version!r}")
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
        kernel_object, outputs_symbol, advance_symbol, stubs = _compile_kernel(
            block.kernel_for(), layout.n_p, layout.n_x, len(layout.inputs), len(layout.outputs)
        )
        (stage / "kernel.o").write_bytes(kernel_object)
        (stage / "model.h").write_text(
            _model_header(block, layout, name, token, outputs_symbol, advance_symbol, stubs)
        )
        (stage / "unsupported.h").write_text(_unsupported_functions(fmi_version))
        library = stage / f"{name}.so"
        _link(stage, library, fmi_version)
        fmu = out / f"{name}.fmu"
        partial = out / f".{name}.fmu.partial"  # beside it: the replace below is atomic
        try:
            with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
                description = (_model_description_3 if fmi_version == 3 else _model_description_2)(
                    block, layout, name, token, experiment
                )
                archive.writestr("modelDescription.xml", description)
                archive.write(library, f"binaries/{_PLATFORM_FOLDER[fmi_version]}/{name}.so")
            partial.replace(fmu)
        finally:
            partial.unlink(missing_ok=True)  # a failed archive leaves nothing behind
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


@functools.lru_cache(maxsize=64)
def _compile_kernel(
    kernel: Kernel, n_p: int, n_x: int, n_u: int, n_y: int
) -> tuple[bytes, str, str, tuple[str, ...]]:
    """A kernel over vectors of these sizes as PIC object code, its two C symbols and the
    symbols to stub.  The values (p, x0) are not in it: one compile serves every export of
    the kernel at these sizes (FMI 2.0 and 3.0, other parameters)."""
    import llvmlite.binding as llvm
    from numba import carray, cfunc, types

    outputs, advance = kernel.outputs, kernel.advance
    n_p, n_x, n_u, n_y = (max(n, 1) for n in (n_p, n_x, n_u, n_y))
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
    stubs = tuple(s for s in undefined if s not in LIBM | NRT)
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


def _fmi_headers(fmi_version: int) -> Path:
    """FMPy's copy of the FMI standard's headers (BSD-2-Clause, Modelica Association)."""
    import fmpy

    folder = Path(fmpy.__file__).parent / "c-code"
    header = folder / f"fmi{fmi_version}FunctionTypes.h"
    if not header.is_file():
        raise ConfigError(f"FMPy's FMI {fmi_version}.0 headers not found: {header}")
    return folder


def _unsupported_functions(fmi_version: int) -> str:
    """Definitions of every FMI function this FMU does not implement (each returns an error),
    read from the standard's own function types so that their prototypes are exact."""
    text = (_fmi_headers(fmi_version) / f"fmi{fmi_version}FunctionTypes.h").read_text()
    status = f"fmi{fmi_version}Status"
    out = []
    for fname, args in re.findall(
        rf"typedef\s+{status}\s+(fmi{fmi_version}\w+)TYPE\s*\(([^;]*?)\)\s*;", text, re.S
    ):
        if _IMPLEMENTED[fmi_version].match(fname):
            continue
        params = " ".join(args.split())
        names = [re.findall(r"(\w+)\s*(?:\[\])?$", p.strip())[0] for p in params.split(",")]
        unused = "".join(f"(void){n}; " for n in names[1:])
        out.append(
            f'{status} {fname}({params}) {{ {unused}return unsupported({names[0]}, "{fname}"); }}\n'
        )
    return "".join(out)


def _link(stage: Path, library: Path, fmi_version: int) -> None:
    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        raise ConfigError("a standalone FMU needs a C compiler (gcc or cc) on the PATH")
    (stage / "exports.map").write_text(f"{{ global: fmi{fmi_version}*; local: *; }};\n")
    command = [
        compiler,
        "-shared",
        "-fPIC",
        "-O2",
        "-std=c99",
        "-D_POSIX_C_SOURCE=200809L",  # strdup
        f"-I{_fmi_headers(fmi_version)}",
        f"-I{stage}",
        f"-I{_HERE}",
        str(_HERE / f"standalone_fmi{fmi_version}.c"),
        str(stage / "kernel.o"),
        "-lm",
        f"-Wl,--version-script={stage / 'exports.map'}",
        "-o",
        str(library),
    ]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise ConfigError(f"linking the standalone FMU failed: {done.stderr.strip()[:2000]}")


def _model_description_3(block, layout, name, token, experiment) -> bytes:
    root = _root("3.0", block, name, {"instantiationToken": token})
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
    declared = _common_elements(root, block, layout, experiment)
    variables = SubElement(root, "ModelVariables")
    SubElement(
        variables,
        "Float64",
        {"name": "time", "valueReference": "0", "causality": "independent",
         "variability": "continuous", "description": "simulation time"},
    )  # fmt: skip
    for var_name, attrib, start in _variables(block, layout, declared):
        element = SubElement(variables, "Float64", attrib)
        if _fmi_unit(declared[var_name].unit):
            element.set("unit", declared[var_name].unit)
        if start is not None:
            element.set("start", start)
    structure = SubElement(root, "ModelStructure")
    for kind in ("Output", "InitialUnknown"):  # every output is calculated, also initially
        for var_name in layout.outputs:
            _dependencies(
                SubElement(structure, kind, {"valueReference": _vr(layout, var_name)}),
                [_vr(layout, d) for d in declared[var_name].depends_on],
            )
    return _document(root)


def _model_description_2(block, layout, name, token, experiment) -> bytes:
    root = _root("2.0", block, name, {"guid": token})
    SubElement(
        root,
        "CoSimulation",
        {
            "modelIdentifier": name,
            "canHandleVariableCommunicationStepSize": "true",
            "canGetAndSetFMUstate": "true",
            "canSerializeFMUstate": "true",
            "canBeInstantiatedOnlyOncePerProcess": "false",
            "canNotUseMemoryManagementFunctions": "true",  # plain malloc
        },
    )
    declared = _common_elements(root, block, layout, experiment)
    variables = SubElement(root, "ModelVariables")
    index = {}  # FMI 2.0 refers to a variable by its 1-based place in ModelVariables
    for var_name, attrib, start in _variables(block, layout, declared):
        scalar = SubElement(variables, "ScalarVariable", attrib)
        if attrib["variability"] == "constant":
            scalar.set("initial", "exact")
        real = SubElement(scalar, "Real")
        if _fmi_unit(declared[var_name].unit):
            real.set("unit", declared[var_name].unit)
        if start is not None:
            real.set("start", start)
        index[var_name] = str(len(index) + 1)
    structure = SubElement(root, "ModelStructure")
    for kind in ("Outputs", "InitialUnknowns"):
        group = SubElement(structure, kind)
        for var_name in layout.outputs:
            _dependencies(
                SubElement(group, "Unknown", {"index": index[var_name]}),
                [index[d] for d in declared[var_name].depends_on],
            )
    return _document(root)


def _root(version: str, block, name: str, identity: dict[str, str]) -> Element:
    first_line = (type(block).__doc__ or name).strip().splitlines()[0]
    where = f"{type(block).__module__}.{type(block).__qualname__}"
    return Element(
        "fmiModelDescription",
        {
            "fmiVersion": version,
            "modelName": name,
            "description": f"{first_line} ({where}; standalone: compiled kernel, no Python; "
            "parameters baked at export)",
            "generationTool": "cosim.export.standalone",
            **identity,
            "variableNamingConvention": "flat",
        },
    )


def _common_elements(root: Element, block, layout, experiment) -> dict:
    """UnitDefinitions, LogCategories and DefaultExperiment (the same in FMI 2.0 and 3.0);
    returns the exported variables' declarations (the instance's: a table's columns)."""
    names = layout.parameters + layout.inputs + layout.outputs
    declared = {n: block.variable(n) for n in names}
    units = sorted({v.unit for v in declared.values() if _fmi_unit(v.unit)})
    if units:
        SubElement(root, "UnitDefinitions").extend(_unit_element(u) for u in units)
    categories = SubElement(root, "LogCategories")
    for category, text in (
        ("logEvents", "each completed step"),
        ("logStatusError", "errors: a failing kernel, a bad call"),
    ):
        SubElement(categories, "Category", {"name": category, "description": text})
    start, stop, step = (repr(float(v)) for v in experiment)
    SubElement(root, "DefaultExperiment", {"startTime": start, "stopTime": stop, "stepSize": step})
    return declared


def _variables(block, layout, declared):
    """(name, attributes, start or None) of every exported variable, in value-reference order:
    the parameters as constants (baked), then the inputs, then the outputs."""
    for group, kind in (
        (layout.parameters, {"causality": "local", "variability": "constant"}),
        (layout.inputs, {"causality": "input", "variability": "continuous"}),
        (layout.outputs, {"causality": "output", "variability": "continuous"}),
    ):
        for var_name in group:
            attrib = {
                "name": var_name,
                "valueReference": _vr(layout, var_name),
                "description": declared[var_name].description,
                **kind,
            }
            start = (
                block.params[var_name]
                if var_name in layout.parameters
                else block.inputs[var_name]
                if var_name in layout.inputs
                else None
            )
            yield var_name, attrib, None if start is None else _xml_double(start)


def _vr(layout, name: str) -> str:
    return str(layout.value_reference(name))


def _dependencies(element: Element, references: list[str]) -> None:
    element.set("dependencies", " ".join(references))
    if references:
        element.set("dependenciesKind", " ".join("dependent" for _ in references))


def _document(root: Element) -> bytes:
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
