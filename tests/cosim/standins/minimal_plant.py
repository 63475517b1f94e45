"""Minimal third-party plant: the signals of the plant role and nothing else (no init.*, no
end-tip poses, no parameters, no diagnostics). Every coordinate is a damped double integrator,
starting from a fixed pose away from zero."""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave

from standin_common import add_real, coordinates, damped_step, reports_errors, actuator_names

START = {"base.position[3]": -2.0, "arm_R.q[1]": 0.5, "arm_R.q[2]": -0.4, "arm_L.q[1]": -0.5, "arm_L.q[2]": 0.4}
MASS, DAMPING = 20.0, 5.0


class MinimalPlant(Fmi2Slave):

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "Minimal plant: damped double integrators, only the interface's signals"
        self.values = {}
        self.coordinates = coordinates()
        for position, velocity, _ in self.coordinates:
            add_real(self, position, Fmi2Causality.output, START.get(position, 0.0), "state")
            add_real(self, velocity, Fmi2Causality.output, 0.0, "state")
        for name in actuator_names():
            add_real(self, name, Fmi2Causality.input, 0.0, "generalised force")

    @reports_errors
    def do_step(self, current_time, step_size):
        for position, velocity, force in self.coordinates:
            if not math.isfinite(self.values[force]):
                raise ValueError(f"input {force} is not finite: {self.values[force]}")
            self.values[position], self.values[velocity] = damped_step(
                self.values[position], self.values[velocity], self.values[force], MASS, DAMPING, 0.0, step_size)
        return True
