"""The FMU interface contract of docs/interface.md, as data and as a check.

The contract is parametrised by the joint counts of the two arms, so one table serves every
robot; `joint_counts` reads them back from a model description or a list of names.

What a replacement of either half must declare (`required_variables`) is the signals of its
role and nothing else: a third-party FMU has its own parameters and diagnostics. What the master
uses when present (`optional_variables`) is checked only where it exists: a variable of that
name must then mean what ours does.
"""

import re
from dataclasses import dataclass

ARMS = ("arm_R", "arm_L")


@dataclass(frozen=True)
class Signal:
    name: str        # FMI structured name, e.g. "arm_R.q[2]"
    unit: str
    source: str      # "plant" or "controller": the component whose output it is


def _vector(prefix, size, unit, source):
    return [Signal(f"{prefix}[{i}]", unit, source) for i in range(1, size + 1)]


def sensor_signals(n_R, n_L):
    """Plant outputs that are controller inputs, in the order of interface.md."""
    signals = []
    for prefix, unit in (("base.position", "m"), ("base.rpy", "rad"),
                         ("base.velocity", "m/s"), ("base.angular_velocity", "rad/s")):
        signals += _vector(prefix, 3, unit, "plant")
    for arm, n in zip(ARMS, (n_R, n_L)):
        signals += _vector(f"{arm}.q", n, "rad", "plant")
        signals += _vector(f"{arm}.qd", n, "rad/s", "plant")
    return signals


def actuator_signals(n_R, n_L):
    """Controller outputs that are plant inputs."""
    signals = _vector("base.force", 3, "N", "controller") + _vector("base.torque", 3, "N.m", "controller")
    for arm, n in zip(ARMS, (n_R, n_L)):
        signals += _vector(f"{arm}.tau", n, "N.m", "controller")
    return signals


def tip_signals():
    """Plant outputs no controller needs but every result shows."""
    signals = []
    for arm in ARMS:
        signals += _vector(f"{arm}.tip.position", 3, "m", "plant")
        signals += _vector(f"{arm}.tip.rpy", 3, "rad", "plant")
    return signals


def coupling_signals(n_R, n_L):
    """Every signal connected between the two components, plant outputs first."""
    return sensor_signals(n_R, n_L) + actuator_signals(n_R, n_L)


def robot_name(description):
    """The robot our plant FMUs name in their description (`…, robot NAME: …`), else None."""
    found = re.search(r"\brobot ([\w.-]+):", description or "")
    return found.group(1) if found else None


def joint_counts(names):
    """(n_R, n_L) from the joint-angle names `arm_R.q[i]`, `arm_L.q[i]` among `names`."""
    counts = []
    for arm in ARMS:
        pattern = re.compile(re.escape(arm) + r"\.q\[(\d+)\]$")
        indices = [int(m.group(1)) for m in map(pattern.match, names) if m]
        counts.append(max(indices, default=0))
    return tuple(counts)


def required_variables(role, n_R, n_L):
    """[(name, causality, unit)] an FMU in `role` ("plant" or "controller") must declare: the
    signals connected to the other half."""
    return [(signal.name, "output" if signal.source == role else "input", signal.unit)
            for signal in coupling_signals(n_R, n_L)]


def optional_variables(role, n_R, n_L):
    """[(name, causality, unit)] the master uses when an FMU in `role` has them: the plant's
    end-tip poses (tracking errors, figures), the controller's sampling period T (the check
    that the step does not skip samples)."""
    if role == "plant":
        return [(s.name, "output", s.unit) for s in tip_signals()]
    return [("T", "parameter", "s")]


def _variable_problems(variables, expected):
    problems = []
    for name, causality, unit in expected:
        v = variables.get(name)
        if v is None:
            continue
        if v.type != "Real":
            problems.append(f"{name}: type {v.type}, expected Real")
        if v.causality != causality:
            problems.append(f"{name}: causality {v.causality}, expected {causality}")
        if v.unit != unit:
            problems.append(f"{name}: unit {v.unit or 'none'}, expected {unit}")
    return problems


def interface_report(model_description, role, n_R, n_L):
    """(required problems, optional problems, optional variables absent) of
    `model_description` (FMPy's) for `role`, one string per problem or name."""
    required_problems = []
    if model_description.fmiVersion != "2.0":
        required_problems.append(f"FMI version is {model_description.fmiVersion}, expected 2.0")
    if model_description.coSimulation is None:
        required_problems.append("no CoSimulation interface")
    variables = {v.name: v for v in model_description.modelVariables}
    required = required_variables(role, n_R, n_L)
    required_problems += [f"missing {causality} {name} [{unit}]" for name, causality, unit in required
                          if name not in variables]
    required_problems += _variable_problems(variables, required)
    optional = optional_variables(role, n_R, n_L)
    absent = [name for name, _, _ in optional if name not in variables]
    return required_problems, _variable_problems(variables, optional), absent


def interface_problems(model_description, role, n_R, n_L):
    """Every way `model_description` breaks the contract for `role`: a required variable
    missing or mismatched, or an optional one present but mismatched; one string each."""
    required_problems, optional_problems, _ = interface_report(model_description, role, n_R, n_L)
    return required_problems + optional_problems
