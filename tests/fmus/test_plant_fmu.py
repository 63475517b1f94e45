"""The plant FMU run by FMPy in this process: initialisation, stepping, refusals."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Error

from .conftest import Plant

# PythonFMU 0.7.0 reports every Python exception as fmi2Fatal; the loader of our portable build
# turns the facade's deliberate refusals (checked before anything changed) into fmi2Error.
REFUSED = (fmi2Error,)


def test_outputs_are_valid_right_after_initialisation(plant):
    plant.initialise({"init.base.position[3]": -2.0, "init.base.rpy[3]": 0.5, "init.arm_R.q[1]": 0.3,
                      "init.arm_L.qd[2]": -0.1, "init.base.velocity[1]": 0.2})
    assert plant.get("base.position[3]", "base.rpy[3]", "arm_R.q[1]", "arm_L.qd[2]", "base.velocity[1]") \
        == pytest.approx([-2.0, 0.5, 0.3, -0.1, 0.2], abs=1e-15)
    tip = plant.get("arm_R.tip.position[1]", "arm_R.tip.position[2]", "arm_R.tip.position[3]")
    assert math.dist(tip, (0, 0, -2.0)) > 0.3  # an arm's length away from the base, not zero-filled
    assert plant.get("energy.kinetic")[0] > 0.0


def test_steps_respond_to_inputs(plant):
    plant.initialise()
    plant.set({"arm_R.tau[1]": 1.0, "base.force[1]": 5.0})
    for k in range(20):
        plant.fmu.doStep(k * 0.01, 0.01)
    x, qd = plant.get("base.position[1]", "arm_R.qd[1]")
    assert x > 1e-4 and qd > 1e-2
    assert all(np.isfinite(plant.get(*plant.names("output"))))


def test_neutrally_buoyant_robot_at_rest_stays_at_rest(plant):
    """paper.toml sizes every cylinder for neutral buoyancy in water, centre of buoyancy at the
    centre of mass: with no input nothing may move (10 s at the default step)."""
    pose = ["init.base.rpy[2]", "init.arm_R.q[1]", "init.arm_R.q[2]", "init.arm_L.q[1]", "init.arm_L.q[2]"]
    plant.initialise({"fluid.density": 1000.0, **dict(zip(pose, (0.2, 0.4, -0.7, 0.5, 0.3)))})
    positions = ["base.position[1]", "base.position[2]", "base.position[3]"] + [
        f"{arm}.tip.position[{i}]" for arm in ("arm_R", "arm_L") for i in (1, 2, 3)]
    start = np.array(plant.get(*positions))
    h = 0.01
    for k in range(1000):
        plant.fmu.doStep(k * h, h)
    drift = np.abs(np.array(plant.get(*positions)) - start).max()
    assert drift < 1e-9
    assert np.abs(plant.get("arm_R.qd[1]", "arm_L.qd[2]", "base.angular_velocity[2]")).max() < 1e-9


def test_adaptive_solver_agrees_with_rk4(plant_dir):
    finals = []
    for adaptive in (False, True):
        plant = Plant(plant_dir, f"solver_{adaptive}")
        plant.fmu.setupExperiment(startTime=0.0)
        plant.fmu.enterInitializationMode()
        plant.fmu.setBoolean([plant.vr["solver.adaptive"]], [adaptive])
        plant.fmu.exitInitializationMode()
        plant.set({"arm_R.tau[1]": 2.0, "base.torque[2]": 1.0})
        for k in range(50):
            plant.fmu.doStep(k * 0.02, 0.02)
        finals.append(plant.get("base.rpy[2]", "arm_R.q[1]", "arm_R.q[2]", "base.position[1]"))
        plant.close()
    assert np.abs(finals[0][1]) > 0.1
    assert finals[1] == pytest.approx(finals[0], abs=1e-7)


@pytest.mark.parametrize("name, value, message", [
    ("fluid.density", -1.0, "fluid.density = -1.0 must be >= 0"),
    ("base.mass", -23.25, "base.mass = -23.25 must be > 0"),
    ("arm_L.link[2].transverse_inertia", math.nan, "arm_L.link[2].transverse_inertia = nan is not finite"),
    ("init.base.rpy[1]", math.inf, "init.base.rpy[1] = inf is not finite"),
    ("solver.max_step", 0.0, "solver.max_step = 0.0 must be > 0"),
    ("hydro.drag_scale", -0.5, "hydro.drag_scale = -0.5 must be >= 0"),
])
def test_bad_parameter_is_refused_with_its_name_and_value(plant_dir, capsys, name, value, message):
    plant = Plant(plant_dir, "bad_parameter")
    with pytest.raises(FMICallException) as refused:
        plant.initialise({name: value})
    assert refused.value.status in REFUSED
    assert message in capsys.readouterr().out
    plant.close()
    # the host survives and a fresh instance works
    again = Plant(plant_dir, "after_refusal")
    again.initialise()
    again.fmu.doStep(0.0, 0.01)
    again.close()


def test_non_finite_input_is_refused_at_the_step(plant, capsys):
    plant.initialise()
    plant.fmu.doStep(0.0, 0.01)
    plant.set({"arm_L.tau[2]": math.nan})
    with pytest.raises(FMICallException) as refused:
        plant.fmu.doStep(0.01, 0.01)
    assert refused.value.status in REFUSED
    assert "arm_L.tau[2] = nan is not finite" in capsys.readouterr().out


def backend_outputs(unzip_dir, parameters, inputs, booleans=None, steps=50):
    """Every Real output after `steps` steps of 0.01 s, on the numpy and the compiled backend
    (and "names": the outputs' names)."""
    from uvms import kernel

    outputs = {}
    for backend in ("numpy", "compiled"):
        previous = kernel.set_backend(backend)
        try:
            plant = Plant(unzip_dir, f"backend_{backend}")
            plant.fmu.setupExperiment(startTime=0.0)
            plant.fmu.enterInitializationMode()
            plant.set(parameters)
            for name, value in (booleans or {}).items():
                plant.fmu.setBoolean([plant.vr[name]], [value])
            plant.fmu.exitInitializationMode()
            plant.set(inputs)
            for k in range(steps):
                plant.fmu.doStep(k * 0.01, 0.01)
            outputs["names"] = plant.names("output")
            outputs[backend] = np.array(plant.get(*outputs["names"]))
            plant.close()
        finally:
            kernel.set_backend(previous)
    return outputs


def assert_same_outputs(outputs):
    assert np.abs(outputs["numpy"]).max() > 0.1
    assert not np.array_equal(outputs["compiled"], outputs["numpy"])   # two paths did run
    assert np.abs(outputs["compiled"] - outputs["numpy"]).max() <= 1e-10 * np.abs(outputs["numpy"]).max()


def test_compiled_and_numpy_backends_publish_the_same_outputs(plant_dir):
    """The FMU on the compiled kernel (one call per step) and on the numpy reference: every
    output after 50 steps, with inputs and a current, to what 50 steps of round-off allow."""
    assert_same_outputs(backend_outputs(
        plant_dir, {"fluid.current[1]": 0.2, "init.base.rpy[2]": 0.3, "init.arm_L.qd[1]": 0.5},
        {"arm_R.tau[1]": 2.0, "base.force[3]": 3.0, "base.torque[2]": -1.0}))


@pytest.fixture(scope="module")
def thruster_plant_dir(sized_thrusters_build, tmp_path_factory) -> Path:
    return Path(extract(sized_thrusters_build / "uvms_plant.fmu", unzipdir=tmp_path_factory.mktemp("thruster_plant")))


@pytest.mark.parametrize("direct", (False, True), ids=("allocated", "direct"))
def test_a_thruster_plant_publishes_the_same_outputs_on_both_backends(thruster_plant_dir, direct):
    """paper_thrusters: the thrust, saturation and applied wrench as well as the motion, with
    a wrench (or commands) beyond the thrusters' limits for part of the time."""
    parameters = {"fluid.current[1]": 0.2, "init.base.rpy[3]": 0.4, "init.base.angular_velocity[3]": 0.3}
    inputs = {"arm_R.tau[1]": 2.0, "arm_L.tau[2]": -1.0}
    if direct:
        inputs.update({f"thruster.command[{i}]": 0.6 * (-1) ** i * i for i in range(1, 9)})
    else:
        inputs.update({"base.force[1]": 3.0, "base.force[3]": -2.0, "base.torque[3]": 0.5})
    outputs = backend_outputs(thruster_plant_dir, parameters, inputs, {"thrusters.direct": direct})
    assert_same_outputs(outputs)
    published = dict(zip(outputs["names"], outputs["numpy"]))
    if direct:   # each thrust: its command clipped to the thruster's limits, through the lag over 50 steps
        import uvms

        clipped = []
        for i, thruster in enumerate(uvms.load_robot("paper_thrusters").thrusters, start=1):
            command = inputs[f"thruster.command[{i}]"]
            held = min(max(command, -thruster.reverse_limit), thruster.forward_limit)
            lag = 1.0 - math.exp(-0.5 / thruster.time_constant) if thruster.time_constant > 0 else 1.0
            assert published[f"thruster.thrust[{i}]"] == pytest.approx(held * lag, rel=1e-9), i
            clipped.append(held != command)
        assert any(clipped) and not all(clipped)
    else:
        assert published["thrusters.scale"] < 0.9


def test_setting_an_output_is_refused_by_name(plant, capsys):
    plant.initialise()
    with pytest.raises(FMICallException):
        plant.set({"energy.kinetic": 1.0})
    assert "energy.kinetic is an output: it cannot be set" in capsys.readouterr().out


@pytest.mark.filterwarnings("ignore:overflow:RuntimeWarning", "ignore:invalid value:RuntimeWarning")
@pytest.mark.parametrize("backend", ["numpy", "compiled"])
@pytest.mark.parametrize("torque", [1e9, 1e200])
def test_a_motion_that_blows_up_is_reported_as_divergence(plant_dir, capsys, backend, torque):
    """A finite but absurd joint torque flings the state out within one step: to inf/nan, or far
    enough that the mass matrix can no longer be factorised at the stage states. Either way the
    message says the motion diverged, never that the (physical) model's mass matrix is singular."""
    from uvms import kernel

    previous = kernel.set_backend(backend)
    try:
        plant = Plant(plant_dir, f"blow_up_{backend}_{torque:g}")
        plant.initialise({"fluid.density": 0.0, "gravity[3]": 0.0})
        plant.set({"arm_R.tau[1]": torque})
        with pytest.raises(FMICallException) as refused:
            for k in range(100):
                plant.fmu.doStep(k * 0.01, 0.01)
        plant.close()
    finally:
        kernel.set_backend(previous)
    assert refused.value.status in REFUSED
    log = capsys.readouterr().out
    assert "the closed loop diverged" in log and "not positive definite" not in log
