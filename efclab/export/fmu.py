"""An exported controller as an FMI 2.0 co-simulation FMU (``efclab export CONFIG --fmu OUT.fmu``).

The FMU holds

    modelDescription.xml            variables with units, the 1 ms default step, the GUID
    binaries/linux64/<id>.so        compiled here with gcc (-O2, no -march: the binary may run on another machine)
    sources/                        everything to rebuild it for another target:
        efclab_fmu.c                the model-independent wrapper kept in the repository (efclab/export/fmi/)
        efclab_model.h              generated: sizes, GUID, parameter defaults and bounds
        efclab_model_functions.c/h  CasADi-generated: the parametric step and its constants
        fmi2*.h, LICENSE.txt        the official FMI 2.0.5 headers and their BSD notice
    documentation/index.html        the signal list

The controller is :class:`~efclab.export.config.ExportedController` (sensing chain, strategy, inverse damper
model, limits) as :meth:`~efclab.export.config.ExportedController.parametric_functions`: its parameters are the
FMU's parameters. The GUID is a hash of the generated code and the model description without it, so a binary
built from other code refuses to instantiate.
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from datetime import UTC, datetime
from pathlib import Path
from xml.etree import ElementTree

from efclab.codegen import CompilerSettings
from efclab.control.sensing import SIGNAL_NAMES
from efclab.control.strategies import EnergyFlowControl
from efclab.errors import InputError
from efclab.export.config import PARAMETER_RANGES, ControllerConfig, ExportedController
from efclab.fileio import atomic_path
from efclab.models.damper.base import Demand

FMI_SOURCE_DIRECTORY = Path(__file__).parent / "fmi"
WRAPPER_FILE = "efclab_fmu.c"
MODEL_HEADER = "efclab_model.h"
FUNCTIONS_FILE = "efclab_model_functions"
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
# Portable flags: the binary travels with the FMU (no -march=native).
FMU_COMPILER = CompilerSettings(flags=("-O2",))

# Units of the modelDescription, with their SI base-unit exponents.
_UNITS: dict[str, dict[str, int]] = {
    "m/s2": {"m": 1, "s": -2},
    "m/s": {"m": 1, "s": -1},
    "m": {"m": 1},
    "A": {"A": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "N/m": {"kg": 1, "s": -2},
    "s/m": {"s": 1, "m": -1},
    "rad/s": {"rad": 1, "s": -1},
    "1": {},
}
_INPUT_UNITS = {
    "carbody_acceleration": ("m/s2", "carbody lateral acceleration at the damper mounting point"),
    "carbody_velocity": ("m/s", "carbody lateral velocity at the damper mounting point"),
    "deflection": ("m", "secondary lateral deflection y_cf = y_c - y_f"),
    "deflection_rate": ("m/s", "secondary lateral deflection rate dy_cf/dt"),
}
# Unit and description of each parameter a strategy can offer; bounds from config.PARAMETER_RANGES (command
# limits are added per damper).
_PARAMETERS = {
    "c_sky_Ns_per_m": ("N.s/m", "EFC kinetic-energy regulation gain c_sky"),
    "fractional_order": ("1", "EFC fractional order alpha of D^alpha"),
    "beta_s_per_m": ("s/m", "EFC weighting coefficient beta of lambda = tanh((beta v_c)^4)"),
    "isolation_stiffness_N_per_m": ("N/m", "EFC isolation gain k_sc"),
    "secondary_stiffness_N_per_m": ("N/m", "PDD gain k_s"),
    "frequency_selector_rad_per_s": ("rad/s", "SH-ADD frequency selector a"),
    "level": ("1", "passive damping level u: c_min + u (c_max - c_min), or u x 1 A"),
}


def signal_list(config: ControllerConfig) -> list[dict[str, object]]:
    """The FMU's variables in value-reference order: name, causality, unit, description, start, bounds."""
    controller = ExportedController(config)
    command = config.damper_command
    command_unit = "A" if command.command_name == "current_A" else "N.s/m"
    command_variable = "current" if command.command_name == "current_A" else "damping"
    identity_scaling = all(s == 1.0 for s in config.scaling.scale) and all(o == 0.0 for o in config.scaling.offset)
    variables: list[dict[str, object]] = []
    for index, signal in enumerate(SIGNAL_NAMES):
        unit, description = _INPUT_UNITS[signal]
        if not identity_scaling:
            description += (
                f" (raw value; SI = {config.scaling.scale[index]!r} * raw + {config.scaling.offset[index]!r})"
            )
            unit = "1"
        variables.append({"name": signal, "causality": "input", "unit": unit, "description": description})
    lower, upper = command.limits
    variables.append(
        {
            "name": command_variable,
            "causality": "output",
            "unit": command_unit,
            "description": f"damper command {command.command_name}, clipped to [command_minimum, command_maximum]",
        }
    )
    if config.strategy.demand is Demand.FORCE:
        variables.append(
            {"name": "desired_force", "causality": "output", "unit": "N", "description": "desired force F_d"}
        )
    else:
        variables.append(
            {"name": "damping_level", "causality": "output", "unit": "1", "description": "damping level u in [0, 1]"}
        )
    if isinstance(config.strategy, EnergyFlowControl):
        variables.append(
            {
                "name": "allocation",
                "causality": "output",
                "unit": "1",
                "description": "EFC energy-flow allocation factor lambda = tanh((beta v_c)^4), in [0, 1]",
            }
        )
    for name, value in controller.parameters().items():
        if name in ("command_minimum", "command_maximum"):
            unit, minimum, maximum = command_unit, lower, upper
            description = f"{'lower' if name.endswith('minimum') else 'upper'} limit of the damper command"
        else:
            unit, description = _PARAMETERS[name]
            minimum, maximum, _ = PARAMETER_RANGES.get(name, (0.0, 1.0, ""))  # only the level lacks a range
        variables.append(
            {
                "name": name,
                "causality": "parameter",
                "unit": unit,
                "description": description,
                "start": float(value),
                "min": minimum,
                "max": maximum,
            }
        )
    return variables


def _model_description(config: ControllerConfig, model_identifier: str, guid: str, variables: list[dict]) -> str:
    from efclab import __version__

    root = ElementTree.Element(
        "fmiModelDescription",
        {
            "fmiVersion": "2.0",
            "modelName": model_identifier,
            "guid": guid,
            "description": f"efclab {config.strategy.name} controller of one secondary lateral damper, "
            f"{config.sample_time_s} s step",
            "generationTool": f"efclab {__version__}",
            "generationDateAndTime": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "variableNamingConvention": "structured",
            "numberOfEventIndicators": "0",
        },
    )
    cosimulation = ElementTree.SubElement(
        root,
        "CoSimulation",
        {
            "modelIdentifier": model_identifier,
            "canHandleVariableCommunicationStepSize": "true",
            "canBeInstantiatedOnlyOncePerProcess": "false",
            "canNotUseMemoryManagementFunctions": "true",
            "canGetAndSetFMUstate": "false",
            "canSerializeFMUstate": "false",
            "providesDirectionalDerivative": "false",
        },
    )
    sources = ElementTree.SubElement(cosimulation, "SourceFiles")
    for name in (WRAPPER_FILE, f"{FUNCTIONS_FILE}.c"):
        ElementTree.SubElement(sources, "File", {"name": name})
    units = ElementTree.SubElement(root, "UnitDefinitions")
    for name in sorted({str(variable["unit"]) for variable in variables}):
        unit = ElementTree.SubElement(units, "Unit", {"name": name})
        ElementTree.SubElement(unit, "BaseUnit", {key: str(value) for key, value in _UNITS[name].items()})
    categories = ElementTree.SubElement(root, "LogCategories")
    ElementTree.SubElement(categories, "Category", {"name": "logStatusError", "description": "refused calls"})
    ElementTree.SubElement(
        root,
        "DefaultExperiment",
        {"startTime": "0.0", "stepSize": repr(config.sample_time_s)},
    )
    model_variables = ElementTree.SubElement(root, "ModelVariables")
    for reference, variable in enumerate(variables):
        causality = str(variable["causality"])
        attributes = {
            "name": str(variable["name"]),
            "valueReference": str(reference),
            "description": str(variable["description"]),
            "causality": causality,
        }
        real: dict[str, str] = {"unit": str(variable["unit"])}
        if causality == "input":
            attributes["variability"] = "continuous"
            real["start"] = "0.0"
        elif causality == "output":
            # Sampled: constant between steps; exactly 0 before the first fmi2DoStep.
            attributes |= {"variability": "discrete", "initial": "exact"}
            real["start"] = "0.0"
        else:
            attributes |= {"variability": "fixed", "initial": "exact"}
            real["start"] = repr(float(variable["start"]))
            for bound in ("min", "max"):
                if math.isfinite(float(variable[bound])):
                    real[bound] = repr(float(variable[bound]))
        element = ElementTree.SubElement(model_variables, "ScalarVariable", attributes)
        ElementTree.SubElement(element, "Real", real)
    structure = ElementTree.SubElement(root, "ModelStructure")
    outputs = ElementTree.SubElement(structure, "Outputs")
    inputs = [index + 1 for index, variable in enumerate(variables) if variable["causality"] == "input"]
    for index, variable in enumerate(variables):
        if variable["causality"] == "output":
            ElementTree.SubElement(
                outputs, "Unknown", {"index": str(index + 1), "dependencies": " ".join(map(str, inputs))}
            )
    ElementTree.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ElementTree.tostring(root, encoding="unicode") + "\n"


def _c_number(value: float) -> str:
    if math.isinf(value):
        return "HUGE_VAL" if value > 0 else "-HUGE_VAL"
    return repr(float(value))


def _model_header(config: ControllerConfig, step, constants, variables: list[dict], guid: str) -> str:
    parameters = [variable for variable in variables if variable["causality"] == "parameter"]
    outputs = [variable for variable in variables if variable["causality"] == "output"]
    controller = ExportedController(config)

    def array(values: list[str]) -> str:
        return "{" + ", ".join(values) + "}" if values else "{0}"

    lines = [
        f"/* efclab FMU model header: {config.strategy.name} controller, generated by `efclab export --fmu`. */",
        "#ifndef EFCLAB_MODEL_H",
        "#define EFCLAB_MODEL_H",
        f'#include "{FUNCTIONS_FILE}.h"',
        f'#define EFCLAB_MODEL_GUID "{guid}"',
        f"#define EFCLAB_SAMPLE_TIME_S {config.sample_time_s!r}",
        f"#define EFCLAB_STATE_SIZE {controller.state_size}",
        f"#define EFCLAB_INPUT_COUNT {len(SIGNAL_NAMES)}",
        f"#define EFCLAB_OUTPUT_COUNT {len(outputs)}",
        f"#define EFCLAB_PARAMETER_COUNT {len(parameters)}",
        f"#define EFCLAB_CONSTANT_SIZE {constants.numel_out(0)}",
        f"#define EFCLAB_WORK_ARGUMENTS {max(step.sz_arg(), constants.sz_arg())}",
        f"#define EFCLAB_WORK_RESULTS {max(step.sz_res(), constants.sz_res())}",
        f"#define EFCLAB_WORK_INTEGERS {max(step.sz_iw(), constants.sz_iw())}",
        f"#define EFCLAB_WORK_REALS {max(step.sz_w(), constants.sz_w())}",
        "static const double efclab_parameter_defaults[] = "
        + array([_c_number(float(p["start"])) for p in parameters])
        + ";",
        "static const double efclab_parameter_minimum[] = "
        + array([_c_number(float(p["min"])) for p in parameters])
        + ";",
        "static const double efclab_parameter_maximum[] = "
        + array([_c_number(float(p["max"])) for p in parameters])
        + ";",
        "static const char* const efclab_parameter_names[] = " + array([f'"{p["name"]}"' for p in parameters]) + ";",
        "#endif",
        "",
    ]
    return "\n".join(lines)


def _guid(*parts: str) -> str:
    """A GUID from the generated code and the model description (without its GUID): same code, same GUID."""
    digest = hashlib.sha256("\n".join(parts).encode("utf-8")).digest()
    return "{" + str(uuid.UUID(bytes=digest[:16], version=4)) + "}"


def compile_fmu_binary(sources: Path, model_identifier: str, target: Path, settings: CompilerSettings) -> None:
    """Compile the FMU's ``sources/`` into the shared object ``target`` (gcc, the two C files, -lm)."""
    if shutil.which(settings.command) is None:
        raise InputError(f"--fmu needs the C compiler '{settings.command}', which was not found")
    command = [
        settings.command,
        *settings.flags,
        "-fPIC",
        "-shared",
        "-I",
        str(sources),
        str(sources / WRAPPER_FILE),
        str(sources / f"{FUNCTIONS_FILE}.c"),
        "-lm",
        "-o",
        str(target),
    ]
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        subprocess.run(command, check=True, capture_output=True, text=True)
    except subprocess.CalledProcessError as error:
        raise InputError(f"compiling {model_identifier}.so failed: {error.stderr.strip()[:300]}") from None


def build_fmu(
    config_path: str | os.PathLike[str],
    output_path: str | os.PathLike[str],
    settings: CompilerSettings = FMU_COMPILER,
) -> Path:
    """Build the FMU of a controller config; written atomically (staged beside ``output_path``, then renamed).

    Returns the path written. Raises InputError for a bad config, a bad output path or a failed compilation.
    """
    import casadi

    config_path = Path(config_path)
    output_path = Path(output_path)
    if output_path.suffix != ".fmu":
        raise InputError(f"--fmu {output_path}: the file name must end in .fmu")
    if output_path.is_dir():
        raise InputError(f"--fmu {output_path}: is a folder")
    if not output_path.parent.is_dir():
        raise InputError(f"--fmu {output_path}: folder {output_path.parent} does not exist")
    config = ControllerConfig.read(config_path)
    controller = ExportedController(config)
    step, constants = controller.parametric_functions()
    model_identifier = f"efclab_{config.strategy.name}"
    variables = signal_list(config)
    with tempfile.TemporaryDirectory(prefix="efclab-fmu-") as work:
        root = Path(work) / "fmu"
        sources = root / "sources"
        sources.mkdir(parents=True)
        generator = casadi.CodeGenerator(f"{FUNCTIONS_FILE}.c", {"with_header": True})
        generator.add(step)
        generator.add(constants)
        generator.generate(str(sources) + os.sep)
        wrapper = (FMI_SOURCE_DIRECTORY / WRAPPER_FILE).read_text(encoding="utf-8")
        generated = (sources / f"{FUNCTIONS_FILE}.c").read_text(encoding="utf-8")
        unsigned = _model_description(config, model_identifier, "", variables)
        unsigned = "\n".join(line for line in unsigned.splitlines() if "generationDateAndTime" not in line)
        guid = _guid(generated, wrapper, _model_header(config, step, constants, variables, ""), unsigned)
        (sources / MODEL_HEADER).write_text(_model_header(config, step, constants, variables, guid), encoding="utf-8")
        (sources / WRAPPER_FILE).write_text(wrapper, encoding="utf-8")
        for name in (*FMI_HEADERS, "LICENSE.txt"):
            shutil.copyfile(FMI_SOURCE_DIRECTORY / "headers" / name, sources / name)
        (root / "modelDescription.xml").write_text(
            _model_description(config, model_identifier, guid, variables), encoding="utf-8"
        )
        documentation = root / "documentation"
        documentation.mkdir()
        (documentation / "index.html").write_text(_documentation(config, variables), encoding="utf-8")
        compile_fmu_binary(
            sources, model_identifier, root / "binaries" / "linux64" / f"{model_identifier}.so", settings
        )
        with atomic_path(output_path) as staged:
            with zipfile.ZipFile(staged, "w", zipfile.ZIP_DEFLATED) as archive:
                for path in sorted(root.rglob("*")):
                    if path.is_file():
                        archive.write(path, path.relative_to(root).as_posix())
    return output_path


def _documentation(config: ControllerConfig, variables: list[dict]) -> str:
    rows = "\n".join(
        f"<tr><td>{reference}</td><td>{v['name']}</td><td>{v['causality']}</td><td>{v['unit']}</td>"
        f"<td>{v['description']}</td></tr>"
        for reference, v in enumerate(variables)
    )
    return (
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>efclab controller FMU</title></head><body>"
        f"<h1>efclab {config.strategy.name} controller</h1>"
        f"<p>Fixed step {config.sample_time_s} s; a communication step must be a whole number of it. Outputs "
        "after fmi2DoStep(t, h) are the last controller step's, computed from the inputs set before the call. "
        "The FMI 2.0 headers in sources/ are under the BSD 2-clause licence of sources/LICENSE.txt.</p>"
        "<table border='1'><tr><th>value reference</th><th>name</th><th>causality</th><th>unit</th>"
        f"<th>description</th></tr>\n{rows}</table></body></html>\n"
    )
