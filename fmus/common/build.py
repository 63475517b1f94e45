"""Build a PythonFMU FMU from a facade and finish what PythonFMU leaves out of it.

`build_fmu` stages the bundled sources (the `uvms` package, the runtime part of `fmus.common`), the
robot file and the bundle id, lets `FmuBuilder.build_FMU` write the FMU, then completes its
modelDescription.xml from the facade's own variable table (`Interface`) and runs
`POST_BUILD_STEPS`.
"""
from __future__ import annotations

import atexit
import functools
import importlib.metadata
import json
import shutil
import tempfile
import warnings
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from pythonfmu.builder import FmuBuilder, get_model_class

from cosim.units import UNITS
from .facade import (BUNDLE_FILE, ROBOT_FILE, Interface, bundle_id, imported_root, module_digest,
                     source_files)

# Packages copied into every FMU's resources/: a name maps to the files it takes, None meaning
# the whole package. Only the runtime half of fmus.common goes in; this module stays behind.
BUNDLED = {"uvms": None, "fmus.common": ("__init__.py", "facade.py")}

# What the bundle imports at run time but does not carry, written to resources/requirements.txt
# with this machine's versions, so that `pythonfmu deploy` on another machine installs the
# versions the FMU was built and tested with.
RUNTIME_REQUIREMENTS = ("numpy", "scipy", "pythonfmu")
REQUIREMENTS_FILE = "requirements.txt"

# Steps run on the finished FMU, in order, each `step(fmu_path)`. The single place where other
# build parts (e.g. the libpython loader for non-Python hosts) hook in; they may rewrite the
# archive with `rewrite_fmu`.
POST_BUILD_STEPS: list[Callable[[Path], None]] = []


def _portable_or_warn(fmu: Path) -> None:
    """Add the libpython loader for non-Python hosts; where this machine cannot (not Linux, no
    shared libpython, no gcc or patchelf) the FMU still runs in Python hosts, so say so and go on."""
    from .portable import make_portable

    try:
        make_portable(fmu)
    except (RuntimeError, OSError) as exc:
        warnings.warn(f"{fmu.name} will load only in Python hosts (FMPy, …): {exc}", stacklevel=2)


POST_BUILD_STEPS.append(_portable_or_warn)

CO_SIMULATION = {
    "needsExecutionTool": "false",
    "canHandleVariableCommunicationStepSize": "true",
    "canInterpolateInputs": "false",
    "canBeInstantiatedOnlyOncePerProcess": "false",
    # honest because the facades replace PythonFMU's state (the registered variables only) with
    # one that holds the hidden state too: fmus.common.facade.fmu_state_hooks
    "canGetAndSetFMUstate": "true",
    "canSerializeFMUstate": "true",
}


class BuildError(RuntimeError):
    pass


@dataclass(frozen=True)
class BuiltFmu:
    path: Path
    variables: int
    bundle_id: str


def build_fmu(script, robot_file, out_dir, bundled=BUNDLED) -> BuiltFmu:
    """Build the FMU of the facade `script` for the robot file (already validated by the caller)."""
    script, robot_file, out_dir = Path(script).resolve(), Path(robot_file), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="uvms_fmu_stage_") as tmp:
        stage = Path(tmp)
        record = _stage_bundle(stage, script, bundled)
        shutil.copyfile(robot_file, stage / ROBOT_FILE)
        (stage / REQUIREMENTS_FILE).write_text(runtime_requirements())
        project_files = [stage / top for top in sorted({name.split(".")[0] for name in bundled})]
        project_files += [stage / BUNDLE_FILE, stage / ROBOT_FILE, stage / REQUIREMENTS_FILE]
        fmu = Path(FmuBuilder.build_FMU(script, dest=out_dir, project_files=project_files))
        slave = get_model_class(script)(instance_name="build", resources=str(stage))
    rewrite_fmu(fmu, {"modelDescription.xml": complete_model_description(
        _read(fmu, "modelDescription.xml"), slave.interface,
        direct_feedthrough=slave.direct_feedthrough)})
    for step in POST_BUILD_STEPS:
        step(fmu)
    return BuiltFmu(fmu, len(slave.interface.variables), record["id"])


def runtime_requirements() -> str:
    """requirements.txt pinning RUNTIME_REQUIREMENTS to the versions installed here."""
    return "".join(f"{name}=={importlib.metadata.version(name)}\n" for name in RUNTIME_REQUIREMENTS)


def _stage_bundle(stage: Path, script: Path, bundled: dict) -> dict:
    """Copy the bundled modules into `stage` as they will sit in resources/ and write their id.

    The files are taken from where this process imports the modules, so the id is computed
    exactly as `facade.check_bundle` recomputes it at instantiation.
    """
    modules = {}
    for name, files in bundled.items():
        root = imported_root(name)
        files = source_files(root) if files is None else list(files)
        rel = Path(*name.split("."))
        for f in files:
            (stage / rel / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(root / f, stage / rel / f)
        modules[name] = {"path": rel.as_posix(), "files": files, "digest": module_digest(root, files)}
    _ship_kernel(stage / "uvms")
    # PythonFMU copies the facade script itself to resources/; it is shared by module name too.
    modules[script.stem] = {"path": ".", "files": [script.name],
                            "digest": module_digest(script.parent, [script.name])}
    record = {"id": bundle_id({name: m["digest"] for name, m in modules.items()}), "modules": modules}
    (stage / BUNDLE_FILE).write_text(json.dumps(record, indent=1))
    return record


def _ship_kernel(bundled_uvms: Path) -> None:
    """Put uvms' compiled kernel into the bundle, where the FMU finds it whatever its host;
    without a compiler the FMU still runs (compiling on first use where it can, else on numpy),
    so warn."""
    from uvms import kernel

    try:
        target = kernel.library_path(bundled_uvms)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(_compiled_kernel(), target)
    except (kernel.KernelUnavailable, OSError) as exc:
        warnings.warn(f"the FMU will carry no compiled kernel: {exc}", stacklevel=3)


@functools.lru_cache(maxsize=None)
def _compiled_kernel() -> Path:
    """The kernel compiled once per build process, in a directory of its own removed at exit:
    a build writes only where it is told to, never into the user's cache."""
    from uvms import kernel

    root = Path(tempfile.mkdtemp(prefix="uvms_kernel_build_"))
    atexit.register(shutil.rmtree, root, ignore_errors=True)
    return kernel.compile_library(root)


def complete_model_description(xml: bytes, interface: Interface, direct_feedthrough: bool) -> bytes:
    """Add what PythonFMU does not write: units, descriptions, a full ModelStructure."""
    root = ET.fromstring(xml)
    if root.find("DefaultExperiment") is None:
        raise BuildError("the facade declares no default_experiment")
    root.find("CoSimulation").attrib.update(CO_SIMULATION)

    scalars = root.find("ModelVariables").findall("ScalarVariable")
    if [s.get("name") for s in scalars] != [v.name for v in interface.variables]:
        raise BuildError("modelDescription.xml and the facade's Interface list different variables")
    for element, var in zip(scalars, interface.variables):
        element.set("description", var.description)
        if var.kind == "Real":
            if var.unit not in UNITS:
                raise BuildError(f"{var.name}: unit {var.unit!r} is not in cosim.units.UNITS")
            element.find("Real").set("unit", var.unit)

    used = sorted({v.unit for v in interface.variables if v.kind == "Real"})
    units = ET.Element("UnitDefinitions")
    for name in used:
        ET.SubElement(ET.SubElement(units, "Unit", name=name), "BaseUnit",
                      {k: str(e) for k, e in UNITS[name].items()})
    root.insert(list(root).index(root.find("CoSimulation")) + 1, units)

    root.remove(root.find("ModelStructure"))
    structure = ET.SubElement(root, "ModelStructure")
    outputs = ET.SubElement(structure, "Outputs")
    initial_unknowns = ET.SubElement(structure, "InitialUnknowns")
    for index, element in enumerate(scalars, start=1):
        causality, initial = element.get("causality"), element.get("initial")
        if causality == "output":
            # Without direct feedthrough an output is a function of the state alone: an empty
            # dependency list tells the master that there is no algebraic loop through it.
            ET.SubElement(outputs, "Unknown", index=str(index),
                          **({} if direct_feedthrough else {"dependencies": ""}))
        if (causality == "output" and initial in ("approx", "calculated")) \
                or causality == "calculatedParameter":
            ET.SubElement(initial_unknowns, "Unknown", index=str(index))
    for parent in (outputs, initial_unknowns):
        if len(parent) == 0:
            structure.remove(parent)
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _read(fmu: Path, name: str) -> bytes:
    with zipfile.ZipFile(fmu) as zf:
        return zf.read(name)


def rewrite_fmu(fmu: Path, replace: dict[str, bytes]) -> None:
    """Rewrite the archive with some members replaced or added (zip files cannot update in place)."""
    tmp = fmu.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            if info.filename not in replace:
                dst.writestr(info, src.read(info), compress_type=zipfile.ZIP_DEFLATED)
        for name, data in replace.items():
            dst.writestr(name, data)
    tmp.replace(fmu)
