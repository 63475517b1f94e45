"""Minimal third-party controller: the signals of the controller role and two parameters of its
own (PD gains kp, kd); no sampling period T, no reference or error outputs. It holds every
coordinate at the value measured at the start, recomputing its output at every step."""

from pythonfmu import Fmi2Causality, Fmi2Slave

from standin_common import add_real, reports_errors, ARMS, BASE_STATE, N_JOINTS, actuator_names, sensor_names, vector


class MinimalPD(Fmi2Slave):

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "Minimal controller: PD hold of the initial state, only the interface's signals"
        self.values = {}
        for name in sensor_names():
            add_real(self, name, Fmi2Causality.input, 0.0, "measured state")
        for name in actuator_names():
            add_real(self, name, Fmi2Causality.output, 0.0, "commanded generalised force")
        add_real(self, "kp", Fmi2Causality.parameter, 40.0, "proportional gain")
        add_real(self, "kd", Fmi2Causality.parameter, 12.0, "derivative gain")
        self.hold = None

    @reports_errors
    def do_step(self, current_time, step_size):
        v = self.values
        if self.hold is None:
            self.hold = {name: v[name] for name in sensor_names()}
        forces = iter(actuator_names())
        pairs = [(x, xd) for position, _, velocity, _ in BASE_STATE
                 for x, xd in zip(vector(position), vector(velocity))]
        pairs += [(q, qd) for arm in ARMS for q, qd in zip(vector(f"{arm}.q", N_JOINTS), vector(f"{arm}.qd", N_JOINTS))]
        for x, xd in pairs:
            v[next(forces)] = v["kp"] * (self.hold[x] - v[x]) - v["kd"] * v[xd]
        return True
