"""Minimal third-party controller: the signals of the controller role and two parameters of its
own (PD gains kp, kd); no sampling period T, no reference or error outputs. It holds every
coordinate at the value measured at the start, recomputing its output at every step."""

from pythonfmu import Fmi2Causality, Fmi2Slave

from standin_common import add_controller_signals, add_real, coordinates, reports_errors, sensor_names


class MinimalPD(Fmi2Slave):

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "Minimal controller: PD hold of the initial state, only the interface's signals"
        self.values = {}
        add_controller_signals(self)
        add_real(self, "kp", Fmi2Causality.parameter, 40.0, "proportional gain")
        add_real(self, "kd", Fmi2Causality.parameter, 12.0, "derivative gain")
        self.coordinates = coordinates()
        self.hold = None

    @reports_errors
    def do_step(self, current_time, step_size):
        v = self.values
        if self.hold is None:
            self.hold = {name: v[name] for name in sensor_names()}
        for x, xd, force in self.coordinates:
            v[force] = v["kp"] * (self.hold[x] - v[x]) - v["kd"] * v[xd]
        return True
