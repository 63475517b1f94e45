"""Stand-in plant FMU: every coordinate of the base and of the joints is an independent damped
double integrator, stepped exactly for an input held over the step (zero-order hold), so results
do not depend on any integrator setting. Pure Python: no numpy in the FMU, quick to load."""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave

from standin_common import (add_real, coordinates, damped_step, reports_errors, ARMS, N_JOINTS, actuator_names,
                            arm_points, vector)


class StandinPlant(Fmi2Slave):

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "Stand-in UVMS plant: damped double integrators on the interface"
        self.values = {}
        self.coordinates = coordinates()
        for position, velocity, _ in self.coordinates:
            for name in (position, velocity):
                add_real(self, name, Fmi2Causality.output, 0.0, "state")
                add_real(self, "init." + name, Fmi2Causality.parameter, 0.0, "initial " + name)
        for arm in ARMS:
            for name in vector(f"{arm}.tip.position") + vector(f"{arm}.tip.rpy"):
                add_real(self, name, Fmi2Causality.output, 0.0, "end-tip pose")
            for i in range(1, N_JOINTS + 1):
                for name in vector(f"{arm}.joint[{i}].position"):
                    add_real(self, name, Fmi2Causality.output, 0.0, "joint position")
        for name in actuator_names():
            add_real(self, name, Fmi2Causality.input, 0.0, "generalised force")
        for name, start, what in (("base.mass", 23.25, "base mass"),
                                  ("base.inertia", 2.4, "base inertia, all axes"),
                                  ("joint.inertia", 0.1, "inertia seen by every joint"),
                                  ("hydro.damping", 5.0, "linear damping, every coordinate"),
                                  ("hydro.added_mass_scale", 1.0, "added mass = 0.5·scale·mass"),
                                  ("hydro.drag_scale", 1.0, "scales the damping"),
                                  ("limit.speed", 10.0, "largest admissible speed")):
            add_real(self, name, Fmi2Causality.parameter, start, what)
        for name in vector("fluid.current"):
            add_real(self, name, Fmi2Causality.parameter, 0.0, "current, acts on the base")

    @reports_errors
    def exit_initialization_mode(self):
        for position, velocity, _ in self.coordinates:
            self.values[position] = self.values["init." + position]
            self.values[velocity] = self.values["init." + velocity]
        self._update_tips()

    def _inertia(self, position):
        if position.startswith("base.position"):
            mass = self.values["base.mass"]
        elif position.startswith("base.rpy"):
            mass = self.values["base.inertia"]
        else:
            mass = self.values["joint.inertia"]
        return mass * (1 + 0.5 * self.values["hydro.added_mass_scale"])

    @reports_errors
    def do_step(self, current_time, step_size):
        damping = self.values["hydro.damping"] * self.values["hydro.drag_scale"]
        for position, velocity, force in self.coordinates:
            drift = 0.0
            if position.startswith("base.position"):
                drift = self.values["fluid.current" + position[len("base.position"):]]
            self.values[position], self.values[velocity] = damped_step(
                self.values[position], self.values[velocity], self.values[force],
                self._inertia(position), damping, drift, step_size)
            if abs(self.values[velocity]) > self.values["limit.speed"]:
                raise ValueError(f"{velocity} = {self.values[velocity]:.6g} exceeds limit.speed = "
                                 f"{self.values['limit.speed']:.6g} at t = {current_time + step_size:.6g} s")
        self._update_tips()
        return True

    def _update_tips(self):
        x, y, z = (self.values[name] for name in vector("base.position"))
        pitch = self.values["base.rpy[2]"]
        for arm in ARMS:
            q = [self.values[name] for name in vector(f"{arm}.q", N_JOINTS)]
            points, tip_pitch = arm_points(arm, x, z, pitch, q)
            for i, (px, pz) in enumerate(points[:-1], start=1):
                for name, value in zip(vector(f"{arm}.joint[{i}].position"), (px, y, pz)):
                    self.values[name] = value
            for name, value in zip(vector(f"{arm}.tip.position"), (points[-1][0], y, points[-1][1])):
                self.values[name] = value
            self.values[f"{arm}.tip.rpy[2]"] = math.atan2(math.sin(tip_pitch), math.cos(tip_pitch))
