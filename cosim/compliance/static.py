"""Checks of the FMU archive and its modelDescription.xml: they read files and never load the
FMU's binary, so they run in the checker's own process."""
from __future__ import annotations

import platform
import zipfile
from pathlib import Path, PurePosixPath

import fmpy
from lxml import etree

from . import Outcome

# FMI 2.0 §2.3 platform folder names
PLATFORMS = ("win32", "win64", "linux32", "linux64", "darwin32", "darwin64")
_SUFFIX = {"win": ".dll", "linux": ".so", "darwin": ".dylib"}
_SCHEMA = Path(fmpy.__file__).parent / "schema" / "fmi2" / "fmi2ModelDescription.xsd"


def _outcome(check, problems, good):
    if problems:
        return Outcome(check, "fail", f"{len(problems)} problem(s): " + "; ".join(problems))
    return Outcome(check, "pass", good)


def _xml(fmu: Path):
    with zipfile.ZipFile(fmu) as zf:
        return etree.fromstring(zf.read("modelDescription.xml"))


def validate(fmu: Path, role) -> Outcome:
    from fmpy.validation import validate_fmu

    return _outcome("validate", validate_fmu(str(fmu)), "fmpy validate reports no problem")


def zip_layout(fmu: Path, role) -> Outcome:
    """FMI 2.0 §2.3: a zip with modelDescription.xml at the root and, for a binary FMU, the
    shared library binaries/<platform>/<modelIdentifier><suffix>, at least for this machine."""
    check = "zip-layout"
    try:
        zf = zipfile.ZipFile(fmu)
    except (OSError, zipfile.BadZipFile) as exc:
        return Outcome(check, "fail", f"not a zip archive: {exc}")
    with zf:
        names = zf.namelist()
        problems = [f"{n}: not a relative path inside the archive" for n in names
                    if n.startswith("/") or ".." in PurePosixPath(n).parts or "\\" in n]
        if "modelDescription.xml" not in names:
            return Outcome(check, "fail", "no modelDescription.xml at the root of the archive")
        if bad := zf.testzip():
            problems.append(f"{bad}: damaged (CRC mismatch)")
        root = etree.fromstring(zf.read("modelDescription.xml"))
    cs = root.find("CoSimulation")
    if cs is None:
        return _outcome(check, problems + ["no CoSimulation element"], "")
    identifier = cs.get("modelIdentifier")
    platforms = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2})
    problems += [f"binaries/{p}: not an FMI 2.0 platform folder ({', '.join(PLATFORMS)})"
                 for p in platforms if p not in PLATFORMS]
    for p in (p for p in platforms if p in PLATFORMS):
        library = f"binaries/{p}/{identifier}{_SUFFIX[p.rstrip('3264')]}"
        if library not in names:
            problems.append(f"{library} missing (the library must be named after the modelIdentifier)")
    here = {"Linux": "linux", "Windows": "win", "Darwin": "darwin"}.get(platform.system(), "?") + \
        ("64" if platform.architecture()[0] == "64bit" else "32")
    if here not in platforms and not any(n.startswith("sources/") for n in names):
        problems.append(f"no binaries/{here} and no sources/: this machine cannot run it")
    return _outcome(check, problems, f"modelDescription.xml, binaries/{{{','.join(platforms)}}}/"
                                     f"{identifier}, {sum(n.startswith('resources/') for n in names)} "
                                     f"resource files")


def schema(fmu: Path, role) -> Outcome:
    """The modelDescription against the FMI 2.0 XML schema (the one FMPy ships)."""
    root = _xml(fmu)
    if root.get("fmiVersion") != "2.0":
        return Outcome("schema", "fail", f"fmiVersion {root.get('fmiVersion')!r}: the suite checks FMI 2.0")
    xsd = etree.XMLSchema(etree.parse(str(_SCHEMA)))
    xsd.validate(root)
    return _outcome("schema", [f"line {e.line}: {e.message}" for e in xsd.error_log],
                    "valid against fmi2ModelDescription.xsd")


def units(fmu: Path, role) -> Outcome:
    """Every Real has a unit (interface.md), and every unit and displayUnit used is defined in
    UnitDefinitions (FMI 2.0 §2.2.2), a type's unit counting for its variables."""
    root = _xml(fmu)
    defined = {u.get("name"): {d.get("name") for d in u.findall("DisplayUnit")}
               for u in root.iterfind("UnitDefinitions/Unit")}
    types = {t.get("name"): t.find("Real") for t in root.iterfind("TypeDefinitions/SimpleType")}
    problems = []
    for v in root.iterfind("ModelVariables/ScalarVariable"):
        real = v.find("Real")
        if real is None:
            continue
        declared = types.get(real.get("declaredType"))
        unit = real.get("unit") or (declared.get("unit") if declared is not None else None)
        display = real.get("displayUnit") or (declared.get("displayUnit") if declared is not None else None)
        if not unit:
            problems.append(f"{v.get('name')}: no unit")
        elif unit not in defined:
            problems.append(f"{v.get('name')}: unit {unit!r} not in UnitDefinitions")
        elif display and display not in defined[unit]:
            problems.append(f"{v.get('name')}: displayUnit {display!r} is not a DisplayUnit of {unit!r}")
    count = sum(1 for _ in root.iterfind("ModelVariables/ScalarVariable/Real"))
    return _outcome("units", problems, f"{count} Reals, each with a unit of the {len(defined)} defined")


def _indices(parent):
    return [int(u.get("index")) for u in parent.findall("Unknown")] if parent is not None else []


def model_structure(fmu: Path, role) -> Outcome:
    """FMI 2.0 §2.2.8 for Co-Simulation: Outputs lists exactly the outputs, InitialUnknowns
    exactly the outputs with initial approx/calculated and the calculated parameters, in
    ascending order; dependencies name inputs, and dependenciesKind matches them."""
    root = _xml(fmu)
    variables = root.findall("ModelVariables/ScalarVariable")
    n = len(variables)

    def causality(i):
        return variables[i - 1].get("causality", "local")

    structure = root.find("ModelStructure")
    problems = []
    outputs = [i for i in range(1, n + 1) if causality(i) == "output"]
    initial = [i for i in outputs if variables[i - 1].get("initial", "calculated") in ("approx", "calculated")]
    initial += [i for i in range(1, n + 1) if causality(i) == "calculatedParameter"]
    for part, expected in (("Outputs", outputs), ("InitialUnknowns", sorted(initial))):
        element = structure.find(part) if structure is not None else None
        listed = _indices(element)
        if listed != expected:
            missing = sorted(set(expected) - set(listed))
            extra = sorted(set(listed) - set(expected))
            what = [f"{len(missing)} missing (first {variables[missing[0] - 1].get('name')})" if missing else "",
                    f"{len(extra)} not allowed (first index {extra[0]})" if extra else "",
                    "not in ascending order" if not missing and not extra else ""]
            problems.append(f"{part}: " + ", ".join(w for w in what if w))
        for unknown in element.findall("Unknown") if element is not None else []:
            deps = [int(d) for d in (unknown.get("dependencies") or "").split()]
            kinds = (unknown.get("dependenciesKind") or "").split()
            name = variables[int(unknown.get("index")) - 1].get("name") if 0 < int(unknown.get("index")) <= n else unknown.get("index")
            bad = [d for d in deps if not 0 < d <= n or causality(d) not in ("input", "parameter", "local")]
            if bad:
                problems.append(f"{part} {name}: dependencies {bad} are not inputs, parameters or states")
            if kinds and len(kinds) != len(deps):
                problems.append(f"{part} {name}: {len(kinds)} dependenciesKind for {len(deps)} dependencies")
    return _outcome("model-structure", problems,
                    f"{len(outputs)} Outputs, {len(initial)} InitialUnknowns, dependencies consistent")


def interface(fmu: Path, role) -> Outcome:
    """The contract of interface.md for the role, required and optional reported apart: the
    required signals (names, causality, type, unit, continuous, described) must all be there;
    optional variables are checked where present and their absence is only reported. Through
    the master's own check, so the checker and the master cannot disagree."""
    from fmpy import read_model_description

    from cosim.interface import interface_report, joint_counts, optional_variables, required_variables

    if role is None:
        return Outcome("interface", "skip", "no --role given (plant or controller)")
    md = read_model_description(str(fmu))
    names = [v.name for v in md.modelVariables]
    n_R, n_L = joint_counts(names)
    required_problems, optional_problems, absent = interface_report(md, role, n_R, n_L)
    variables = {v.name: v for v in md.modelVariables}
    required = required_variables(role, n_R, n_L)
    for name, _, _ in required:
        v = variables.get(name)
        if v is not None and v.variability != "continuous":
            required_problems.append(f"{name}: variability {v.variability}, expected continuous")
    contract = [name for name, _, _ in required + optional_variables(role, n_R, n_L)]
    required_problems += [f"{name}: no description" for name in contract
                          if name in variables and not variables[name].description]
    optional = (f"optional: {len(optional_problems)} mismatched ({'; '.join(optional_problems)})"
                if optional_problems else "optional: as expected where present")
    if absent:
        optional += f", absent: {', '.join(absent)}"
    undescribed = [v.name for v in md.modelVariables if not v.description and v.name not in contract]
    if undescribed:
        optional += f", {len(undescribed)} other variable(s) without description (e.g. {undescribed[0]})"
    if required_problems or optional_problems:
        required = (f"required: {len(required_problems)} problem(s): {'; '.join(required_problems)}"
                    if required_problems else "required: all present")
        return Outcome("interface", "fail", f"{required} | {optional}")
    return Outcome("interface", "pass", f"required: the {role} signals for n_R = {n_R}, n_L = {n_L} joints "
                                        f"({len(required)} variables) | {optional}")


STATIC_CHECKS = {"validate": validate, "zip-layout": zip_layout, "schema": schema, "units": units,
                 "model-structure": model_structure, "interface": interface}
