"""The controller FMU as a host sees it: built by `python -m cosim.build`, validated, and run
against the plant FMU in FMPy with a minimal Gauss–Seidel loop (controller, then plant)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2Error
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from .closed_loop import home_joints, paper_model

REFUSED = (fmi2Error,)   # a deliberate refusal: the portable build's loader reports it as such
T = 0.01


@pytest.fixture(scope="module")
def fmus(default_build):
    return {name: default_build / f"{name}.fmu" for name in ("uvms_plant", "rac_controller")}


@pytest.fixture(scope="module")
def unzipped(fmus, tmp_path_factory):
    return {name: Path(extract(path, unzipdir=tmp_path_factory.mktemp(name))) for name, path in fmus.items()}


class Instance:
    def __init__(self, unzip_dir, name):
        self.md = read_model_description(str(unzip_dir))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=str(unzip_dir),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(loggingOn=True)

    def initialise(self, reals=None, strings=None):
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        if reals:
            self.fmu.setReal([self.vr[k] for k in reals], [float(v) for v in reals.values()])
        if strings:
            self.fmu.setString([self.vr[k] for k in strings], list(strings.values()))
        self.fmu.exitInitializationMode()

    def refs(self, names):
        return [self.vr[n] for n in names]


def cosimulate(unzipped, seconds, plant_parameters=None, controller_parameters=None, scenario="paper"):
    plant = Instance(unzipped["uvms_plant"], "plant")
    controller = Instance(unzipped["rac_controller"], "controller")
    plant.initialise(plant_parameters)   # from the plant's default pose: the robot's home
    controller.initialise({"T": T, **(controller_parameters or {})}, {"scenario": scenario})
    sensors = [v.name for v in controller.md.modelVariables
               if v.causality == "input" and not v.name.startswith("ref_in.")]
    actuators = [v.name for v in plant.md.modelVariables if v.causality == "input"]
    diagnostics = [v.name for v in controller.md.modelVariables if v.name.startswith(("ref.", "error.", "W."))]
    tips = [f"arm_{arm}.tip.position[{i}]" for arm in "RL" for i in (1, 3)]
    from_plant, to_controller = plant.refs(sensors + tips), controller.refs(sensors)
    from_controller, to_plant = controller.refs(actuators), plant.refs(actuators)
    watched = controller.refs(diagnostics)
    log = {"diagnostics": diagnostics, "rows": [], "tips": [], "u": []}
    for k in range(int(round(seconds / T))):
        t = k * T
        measured = plant.fmu.getReal(from_plant)
        controller.fmu.setReal(to_controller, measured[:len(sensors)])
        controller.fmu.doStep(t, T)
        u = controller.fmu.getReal(from_controller)
        plant.fmu.setReal(to_plant, u)
        plant.fmu.doStep(t, T)
        log["rows"].append(controller.fmu.getReal(watched))
        log["tips"].append(measured[len(sensors):])
        log["u"].append(u)
    for instance in (controller, plant):
        instance.fmu.terminate()
        instance.fmu.freeInstance()
    return {key: np.array(value) if key != "diagnostics" else value for key, value in log.items()}


def test_controller_fmu_validates_clean(fmus):
    assert validate_fmu(str(fmus["rac_controller"])) == []


def test_variables_are_those_of_the_interface_contract(fmus):
    variables = {v.name: v for v in read_model_description(fmus["rac_controller"]).modelVariables}
    for name, causality, unit in [("base.position[1]", "input", "m"), ("base.rpy[3]", "input", "rad"),
                                  ("base.velocity[2]", "input", "m/s"), ("base.angular_velocity[3]", "input", "rad/s"),
                                  ("arm_R.q[2]", "input", "rad"), ("arm_L.qd[1]", "input", "rad/s"),
                                  ("base.force[3]", "output", "N"), ("base.torque[1]", "output", "N.m"),
                                  ("arm_R.tau[2]", "output", "N.m"), ("arm_L.tau[1]", "output", "N.m"),
                                  ("ref.arm_R.tip.position[1]", "output", "m"), ("ref.base.rpy[3]", "output", "rad"),
                                  ("error.arm_L.tip.position[3]", "output", "m"), ("W.sigma_min", "output", "m"),
                                  ("T", "parameter", "s"), ("lambda[10]", "parameter", "1"), ("gamma[1]", "parameter", "1"),
                                  ("model.base.mass", "parameter", "kg"), ("model.fluid.density", "parameter", "kg/m3"),
                                  ("model.hydro.added_mass_scale", "parameter", "1"),
                                  ("model.arm_L.link[2].length", "parameter", "m")]:
        assert (variables[name].causality, variables[name].unit) == (causality, unit), name
    assert "lambda[11]" not in variables and "ref.arm_R.tip.position[2]" not in variables
    assert variables["scenario"].type == "String" and variables["scenario"].start == "paper"
    plant = {v.name for v in read_model_description(fmus["uvms_plant"]).modelVariables
             if v.causality == "parameter" and not v.name.startswith(("init.", "solver."))}
    assert {n for n in variables if n.startswith("model.")} == {f"model.{n}" for n in plant}


@pytest.fixture(scope="module")
def paper_run(unzipped):
    return cosimulate(unzipped, 11.0)


def test_paper_scenario_through_both_fmus(paper_run):
    names, rows = paper_run["diagnostics"], paper_run["rows"]
    error = {n[len("error."):]: rows[:, i] for i, n in enumerate(names) if n.startswith("error.")}
    tips = np.array([error[f"arm_{arm}.tip.position[{i}]"] for arm in "RL" for i in (1, 3)])
    assert np.sqrt(np.mean(tips ** 2)) < 0.5e-3
    assert np.abs(tips).max() < 1e-3
    assert max(np.abs(error[f"base.position[{i}]"]).max() for i in (1, 2, 3)) < 1e-3
    assert max(np.degrees(np.abs(error[f"base.rpy[{i}]"])).max() for i in (1, 2, 3)) < 0.05
    # the reference really moves both tips 0.1 m up and 0.1 m in, as the plant measures them
    travelled = paper_run["tips"][-1] - paper_run["tips"][0]
    assert travelled == pytest.approx([-0.1, 0.1, 0.1, 0.1], abs=1e-3)
    # and the reactions on the base do not cancel: its attitude loop has work to do
    assert np.abs(paper_run["u"][:, 4]).max() > 0.05
    sigma = rows[:, names.index("W.sigma_min")]
    assert np.all(sigma > 0.04) and np.isfinite(paper_run["u"]).all()


def test_reference_starts_at_the_measured_pose(unzipped):
    run = cosimulate(unzipped, 0.02, plant_parameters={"init.base.position[3]": -3.0, "init.base.rpy[2]": 0.1})
    names, first = run["diagnostics"], run["rows"][0]
    assert first[names.index("ref.base.position[3]")] == pytest.approx(-3.0, abs=1e-12)
    assert first[names.index("ref.base.rpy[2]")] == pytest.approx(0.1, abs=1e-12)
    assert np.abs([first[i] for i, n in enumerate(names) if n.startswith("error.")]).max() < 1e-12


def test_smaller_steps_hold_the_output_and_larger_ones_are_refused(unzipped, capfd):
    controller = Instance(unzipped["rac_controller"], "steps")
    joints = [f"arm_{arm}.q[{i}]" for arm in "RL" for i in (1, 2)]
    controller.initialise({"T": T, **dict(zip(joints, home_joints(paper_model()))), "base.velocity[1]": 0.01})
    force = controller.refs(["base.force[1]"])
    controller.fmu.doStep(0.0, T / 2)
    sampled = controller.fmu.getReal(force)[0]
    assert sampled < -0.1                                   # braking the measured 1 cm/s
    controller.fmu.setReal(controller.refs(["base.velocity[1]"]), [0.05])
    controller.fmu.doStep(T / 2, T / 2)
    assert controller.fmu.getReal(force)[0] == sampled      # held between samples
    with pytest.raises(FMICallException) as refused:
        controller.fmu.doStep(T, 2 * T)
    assert refused.value.status in REFUSED
    assert "larger than the sampling period T = 0.01" in capfd.readouterr().out


def test_step_passing_a_sample_instant_is_refused(unzipped, capfd):
    controller = Instance(unzipped["rac_controller"], "offgrid")
    controller.initialise({"T": T})
    controller.fmu.doStep(0.0, 0.004)
    with pytest.raises(FMICallException):
        controller.fmu.doStep(0.004, T)
    assert "passes the sample instant 0.01" in capfd.readouterr().out


@pytest.mark.parametrize("reals, strings, message", [
    ({"lambda[4]": 1.5}, None, "lambda[4] = 1.5 must lie in (0, 1)"),
    ({"model.base.mass": -1.0}, None, "model.* parameters"),
    ({"T": math.nan}, None, "T = nan is not finite"),
    (None, {"scenario": "circle"}, "scenario = 'circle'"),
])
def test_bad_parameters_are_refused_with_their_name(unzipped, capfd, reals, strings, message):
    controller = Instance(unzipped["rac_controller"], "bad")
    with pytest.raises(FMICallException) as refused:
        controller.initialise(reals, strings)
    assert refused.value.status in REFUSED
    assert message in capfd.readouterr().out


@pytest.mark.parametrize("mode", ["base-controlled", "free-floating"])
def test_initial_sigma_min_is_that_of_the_first_sample(unzipped, mode):
    """W.sigma_min published after initialisation is σ_min of the W the first sample (t = 0, same
    measured state) uses: in free-floating mode that W has the momentum rows, not [E6 0]."""
    plant = Instance(unzipped["uvms_plant"], "plant")
    plant.initialise()
    controller = Instance(unzipped["rac_controller"], f"sigma_{mode}")
    sensors = [v.name for v in controller.md.modelVariables
               if v.causality == "input" and not v.name.startswith("ref_in.")]
    measured = dict(zip(sensors, plant.fmu.getReal(plant.refs(sensors))))
    controller.initialise({"T": T, **measured}, {"mode": mode})
    [sigma] = controller.refs(["W.sigma_min"])
    initial = controller.fmu.getReal([sigma])[0]
    controller.fmu.doStep(0.0, T)
    first = controller.fmu.getReal([sigma])[0]
    for instance in (controller, plant):
        instance.fmu.freeInstance()
    assert initial > 0.0 and initial == pytest.approx(first, rel=1e-12)
