"""The build: `python -m cosim.build`, and the completed modelDescription.xml."""
from __future__ import annotations

import json
import xml.etree.ElementTree as ET
import zipfile

from fmpy import read_model_description
from fmpy.validation import validate_fmu

from .conftest import ROOT, build


def test_plant_fmu_validates_clean(plant_fmu):
    assert validate_fmu(str(plant_fmu)) == []


def test_signals_are_those_of_the_interface_contract(plant_fmu):
    variables = {v.name: v for v in read_model_description(plant_fmu).modelVariables}
    n = 2  # joints per arm of the default "paper" robot
    expected = {  # interface.md: name -> (causality, unit)
        **{f"base.position[{i}]": ("output", "m") for i in (1, 2, 3)},
        **{f"base.rpy[{i}]": ("output", "rad") for i in (1, 2, 3)},
        **{f"base.velocity[{i}]": ("output", "m/s") for i in (1, 2, 3)},
        **{f"base.angular_velocity[{i}]": ("output", "rad/s") for i in (1, 2, 3)},
        **{f"base.force[{i}]": ("input", "N") for i in (1, 2, 3)},
        **{f"base.torque[{i}]": ("input", "N.m") for i in (1, 2, 3)},
    }
    for arm in ("arm_R", "arm_L"):
        expected.update({f"{arm}.q[{i}]": ("output", "rad") for i in range(1, n + 1)})
        expected.update({f"{arm}.qd[{i}]": ("output", "rad/s") for i in range(1, n + 1)})
        expected.update({f"{arm}.tau[{i}]": ("input", "N.m") for i in range(1, n + 1)})
        expected.update({f"{arm}.tip.position[{i}]": ("output", "m") for i in (1, 2, 3)})
        expected.update({f"{arm}.tip.rpy[{i}]": ("output", "rad") for i in (1, 2, 3)})
    for name, (causality, unit) in expected.items():
        assert (variables[name].causality, variables[name].unit) == (causality, unit), name
        assert variables[name].variability == "continuous", name
        if causality == "output":
            # state signals get an init. parameter of the same unit
            init = variables[f"init.{name}"] if "tip" not in name else None
            assert init is None or (init.causality, init.unit) == ("parameter", unit), name
    inputs = {n for n, v in variables.items() if v.causality == "input"}
    assert inputs == {n for n, (c, _) in expected.items() if c == "input"}
    assert not [n for n in variables if n.startswith(("arm_R.q[3]", "arm_L.tau[3]"))]


def test_parameters_cover_fluid_solver_and_robot(plant_fmu):
    variables = {v.name: v for v in read_model_description(plant_fmu).modelVariables}
    for name, unit in [("fluid.density", "kg/m3"), ("fluid.current[3]", "m/s"), ("gravity[3]", "m/s2"),
                       ("hydro.added_mass_scale", "1"), ("hydro.drag_scale", "1"), ("solver.max_step", "s"),
                       ("base.mass", "kg"), ("base.transverse_inertia", "kg.m2"),
                       ("arm_R.link[2].length", "m"), ("arm_L.link[1].diameter", "m"),
                       ("arm_L.mount.rpy[3]", "rad")]:
        assert variables[name].causality == "parameter", name
        assert variables[name].unit == unit, name
    assert variables["solver.adaptive"].type == "Boolean"
    assert float(variables["gravity[3]"].start) == -9.81
    assert float(variables["base.mass"].start) == 23.25  # paper.toml


def test_model_description_is_complete(plant_fmu):
    md = read_model_description(plant_fmu)
    units = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real":
            assert v.unit in units, v.name
        if v.causality == "output":
            assert v.initial == "calculated" and v.variability == "continuous", v.name
        if v.causality == "parameter":
            assert v.variability in ("fixed", "tunable") and v.initial == "exact", v.name
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert [u.variable for u in md.outputs] == outputs
    assert [u.variable for u in md.initialUnknowns] == outputs
    assert all(u.dependencies == [] for u in md.outputs)  # the plant has no direct feedthrough
    assert md.defaultExperiment is not None and md.defaultExperiment.stepSize is not None
    assert md.coSimulation.needsExecutionTool is False
    assert md.coSimulation.canHandleVariableCommunicationStepSize is True


def test_unit_definitions_have_si_base_units(plant_fmu):
    with zipfile.ZipFile(plant_fmu) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    base = {u.get("name"): dict(u.find("BaseUnit").attrib) for u in root.iter("Unit")}
    assert base["N"] == {"kg": "1", "m": "1", "s": "-2"}
    assert base["N.m"] == {"kg": "1", "m": "2", "s": "-2"}
    assert base["kg/m3"] == {"kg": "1", "m": "-3"}
    assert base["rad/s"] == {"rad": "1", "s": "-1"}
    assert base["kg.m2"] == {"kg": "1", "m": "2"}
    assert base["1"] == {}


def test_bundle_holds_the_core_the_facade_support_and_the_robot(plant_fmu):
    with zipfile.ZipFile(plant_fmu) as zf:
        names = set(zf.namelist())
    for name in ("resources/uvms/__init__.py", "resources/uvms/robots/paper.toml",
                 "resources/fmus/common/facade.py", "resources/uvms_plant.py",
                 "resources/robot.toml", "resources/bundle.json", "binaries/linux64/uvms_plant.so"):
        assert name in names
    assert "resources/fmus/common/build.py" not in names  # build-time only
    assert not [n for n in names if "__pycache__" in n]


def test_bundle_carries_the_compiled_kernel_and_its_sources(plant_fmu):
    """The library is found from resources/ (no compiler needed where the FMU runs), and the C
    sources are part of the bundle id: editing them makes the FMU refuse a stale core."""
    from uvms import kernel

    with zipfile.ZipFile(plant_fmu) as zf:
        names = set(zf.namelist())
        record = json.loads(zf.read("resources/bundle.json"))
    assert f"resources/uvms/kernel-{kernel.key()}/{kernel.LIBRARY}" in names
    assert {"kernel.c", "kernel.h"} <= set(record["modules"]["uvms"]["files"])


def test_default_build_packs_the_closed_loop(plant_fmu):
    with zipfile.ZipFile(plant_fmu.parent / "uvms_rac.ssp") as zf:
        names = zf.namelist()
    assert "SystemStructure.ssd" in names
    assert sum(n.endswith(".fmu") for n in names) == 2


def test_other_robot_builds_with_its_own_joint_count(tmp_path):
    result = build(tmp_path, "--robot", str(ROOT / "uvms" / "robots" / "dual_6dof.toml"))
    assert result.returncode == 0, result.stderr
    assert "uvms_plant.fmu" in result.stdout
    fmu = tmp_path / "uvms_plant.fmu"
    assert validate_fmu(str(fmu)) == []
    names = {v.name for v in read_model_description(fmu).modelVariables}
    assert {"arm_R.tau[6]", "arm_L.q[6]", "init.arm_L.qd[6]", "arm_R.link[6].mass"} <= names
    assert "arm_R.tau[7]" not in names
    # its closed loop, with an SSD generated for six joints per arm, valid and consistent
    from fmpy.ssp.ssd import read_ssd
    ssd = read_ssd(str(tmp_path / "uvms_rac.ssp"), validate=True)
    connected = {c.endConnector for c in ssd.system.connections if c.endElement == "plant"}
    assert {"arm_R.tau[6]", "arm_L.tau[6]"} <= connected and "arm_R.tau[7]" not in connected


def test_bad_robot_file_is_a_clear_error(tmp_path):
    robot = tmp_path / "bad.toml"
    robot.write_text((ROOT / "uvms" / "robots" / "paper.toml").read_text()
                     .replace("mass = 23.25", "mass = -23.25"))
    result = build(tmp_path / "out", "--robot", str(robot))
    assert result.returncode == 2
    assert "bad robot file" in result.stderr and str(robot) in result.stderr and "mass" in result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "out" / "uvms_plant.fmu").exists()

    result = build(tmp_path / "out", "--robot", str(tmp_path / "missing.toml"))
    assert result.returncode == 2 and "missing.toml" in result.stderr
