"""Stand-in controller FMU: a sampled PD law on every coordinate, on the controller side of
the interface. The base holds the pose measured at the start (the inputs when initialisation
ends); each joint follows
q0 + amplitude·sin(2π t / period). Diagnostics `ref.*`, `error.*`, `W.sigma_min` as the RAC
controller's. Samples at t = k·T and holds its output in between; a step larger than T is an
error (fmi2Error), as interface.md demands."""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave

from standin_common import (add_controller_signals, add_real, coordinates, reports_errors, ARMS, N_JOINTS,
                            arm_points, arm_sigma_min, sensor_names, vector)

TASK_TIP = ("tip.position[1]", "tip.position[3]")      # the planar arms' selected task components


class StandinPD(Fmi2Slave):

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "Stand-in controller: sampled PD law on the UVMS interface"
        self.values = {}
        add_controller_signals(self)
        for group in self._task_groups():
            for name in group:
                add_real(self, "ref." + name, Fmi2Causality.output, 0.0, "desired task value")
                add_real(self, "error." + name, Fmi2Causality.output, 0.0, "tracking error")
        add_real(self, "W.sigma_min", Fmi2Causality.output, 0.0, "smallest singular value of the arm Jacobians")
        for name, start, what in (("T", 0.01, "sampling period"), ("kp", 40.0, "proportional gain"),
                                  ("kd", 12.0, "derivative gain"),
                                  ("scenario.amplitude", 0.2, "joint reference amplitude"),
                                  ("scenario.period", 4.0, "joint reference period")):
            add_real(self, name, Fmi2Causality.parameter, start, what)
        self.coordinates = coordinates()
        self.hold = None   # base pose and joint angles measured at the start

    @staticmethod
    def _task_groups():
        return [vector("base.position"), vector("base.rpy")] + [
            [f"{arm}.{c}" for c in TASK_TIP] for arm in ARMS]

    @reports_errors
    def exit_initialization_mode(self):
        # the references are offsets from the state measured at the start (the inputs now)
        self._check_inputs()
        self.hold = {name: self.values[name] for name in sensor_names()}
        self._publish_reference(0.0)

    @reports_errors
    def do_step(self, current_time, step_size):
        period = self.values["T"]
        if step_size > period * (1 + 1e-9):
            raise ValueError(f"communication step {step_size:g} s is larger than the sampling period T = {period:g} s")
        k = round(current_time / period)
        if abs(current_time - k * period) <= 1e-9 * period:
            self._sample(current_time)
        self._publish_reference(current_time + step_size)
        return True

    def _check_inputs(self):
        for name in sensor_names():
            if not math.isfinite(self.values[name]):
                raise ValueError(f"input {name} is not finite: {self.values[name]}")

    def _desired(self, t):
        """{task name: x_d(t)} and the joint references q_d(t)."""
        offset = self.values["scenario.amplitude"] * math.sin(2 * math.pi * t / self.values["scenario.period"])
        q_ref = {q: self.hold[q] + offset for arm in ARMS for q in vector(f"{arm}.q", N_JOINTS)}
        desired = {name: self.hold[name] for name in vector("base.position") + vector("base.rpy")}
        for arm in ARMS:
            tip = arm_points(arm, self.hold["base.position[1]"], self.hold["base.position[3]"],
                             self.hold["base.rpy[2]"], [q_ref[q] for q in vector(f"{arm}.q", N_JOINTS)])[0][-1]
            desired.update({f"{arm}.{component}": d for component, d in zip(TASK_TIP, tip)})
        return desired, q_ref

    def _publish_reference(self, t):
        """ref.* := x_d(t): the value at the time of the row the host records next."""
        for name, value in self._desired(t)[0].items():
            self.values["ref." + name] = value

    def _sample(self, t):
        v = self.values
        self._check_inputs()
        desired, q_ref = self._desired(t)
        target = {**desired, **q_ref}
        for x, xd, force in self.coordinates:
            v[force] = v["kp"] * (target[x] - v[x]) - v["kd"] * v[xd]
        for name in vector("base.position") + vector("base.rpy"):
            v["error." + name] = desired[name] - v[name]
        sigma = []
        for arm in ARMS:
            joints = vector(f"{arm}.q", N_JOINTS)
            actual = arm_points(arm, v["base.position[1]"], v["base.position[3]"],
                                v["base.rpy[2]"], [v[q] for q in joints])[0][-1]
            for component, a in zip(TASK_TIP, actual):
                v[f"error.{arm}.{component}"] = desired[f"{arm}.{component}"] - a
            sigma.append(arm_sigma_min([v[q] for q in joints]))
        v["W.sigma_min"] = min(sigma)
