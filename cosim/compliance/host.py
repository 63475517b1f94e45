"""Checks that run the FMU in FMPy, in worker processes: a third party's FMU may crash its host,
and the checker must survive to report which check did it.

`run_host_checks` (the checker's side) starts `python -m cosim.compliance.host`, which runs
the checks one after the other and appends a JSON line per check to a results file. When the
worker dies, the check it was running fails with the signal or exit code, and a new worker
takes the remaining checks. The FMU's log goes through FMPy's default callbacks (FMPy's logger
proxy is process-wide, see cosim.master._LogHandlers), captured from stdout per check.
"""
from __future__ import annotations

import argparse
import contextlib
import gc
import io
import json
import math
import re
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..master import lost_exception_report
from . import Outcome

STEPS = 24                      # communication steps of a reference run
WORKER_TIMEOUT = 300.0          # s, for all the checks one worker runs
# Parameters a role's runs set where the FMU declares them, so that the FMU state is tested
# away from the defaults a fresh instance also has (sea water instead of fresh).
ROLE_PARAMETERS = {"plant": {"fluid.density": "1025"}, "controller": {"model.fluid.density": "1025"}}
# Parameters a role's contract bounds (interface.md: "values outside their physical range").
OUT_OF_RANGE = {"plant": {"fluid.density": -1.0}, "controller": {"T": -0.01}}


# ------------------------------------------------------------------------------------ worker side

class Log:
    """The FMU's messages as FMPy's default logger prints them: "[LEVEL] text"."""

    LEVELS = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING")

    def __init__(self):
        self.buffer = io.StringIO()

    def mark(self) -> int:
        return self.buffer.tell()

    def since(self, mark=0) -> list[tuple[str, str]]:
        messages = []
        for line in self.buffer.getvalue()[mark:].splitlines():
            m = re.match(r"\[(\w+)\] (.*)", line)
            if m and m.group(1) in self.LEVELS:
                messages.append([m.group(1), m.group(2)])
            elif messages:                      # a message of several lines
                messages[-1][1] += " " + line.strip()
        return [tuple(m) for m in messages]

    def complaints(self, mark=0) -> list[str]:
        """Messages at Discard level or worse, but not PythonFMU 0.7.0's own report of an
        exception whose text it has lost: that says nothing about the cause."""
        return [text for level, text in self.since(mark) if level in ("DISCARD", "ERROR", "FATAL")
                and not lost_exception_report(text)]


class Fmu:
    """One FMU file, extracted once, as the worker instantiates it."""

    def __init__(self, path, workdir, parameters, optional=None, step=None):
        """parameters: {name: text} set in every run; optional: the same, where declared;
        step: the communication step (default: the DefaultExperiment's)."""
        from fmpy import extract, read_model_description

        self.path = Path(path)
        self.md = read_model_description(str(path))
        self.dir = extract(str(path), unzipdir=tempfile.mkdtemp(dir=workdir))
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.outputs = [v for v in self.md.modelVariables if v.causality == "output" and v.type == "Real"]
        self.inputs = [v for v in self.md.modelVariables if v.causality == "input" and v.type == "Real"]
        self.out_vrs = [v.valueReference for v in self.outputs]
        self.in_vrs = [v.valueReference for v in self.inputs]
        self.in_start = np.array([float(v.start or 0.0) for v in self.inputs])
        cs = self.md.coSimulation
        self.h = float(self.md.defaultExperiment.stepSize) if self.md.defaultExperiment and \
            self.md.defaultExperiment.stepSize else 1e-3
        self.h = self.h if step is None else float(step)
        self.variable_step = bool(cs.canHandleVariableCommunicationStepSize)
        self.get_set_state = bool(cs.canGetAndSetFMUstate)
        self.serialize_state = bool(cs.canSerializeFMUstate)
        self.pythonfmu = (self.md.generationTool or "").startswith("PythonFMU")
        unknown = [n for n in parameters if n not in self.variables]
        if unknown:
            raise ValueError(f"--set: {self.path.name} has no variable {', '.join(unknown)}")
        chosen = {n: text for n, text in (optional or {}).items() if n in self.variables}
        self.parameters = {n: self._parse(n, text) for n, text in {**chosen, **parameters}.items()}
        self.counter = 0

    def _parse(self, name, text):
        kind = self.variables[name].type
        if kind == "Real":
            return float(text)
        if kind == "Boolean":
            return str(text).strip().lower() in ("1", "true")
        if kind in ("Integer", "Enumeration"):
            return int(text)
        return str(text)

    def stimulus(self, k, offset=0) -> np.ndarray:
        """Inputs at communication point k: small, deterministic, different per `offset` (so
        that instances sharing state would show it)."""
        i = np.arange(len(self.inputs))
        return self.in_start + 0.01 * (1.0 + np.abs(self.in_start)) * np.sin(0.7 * k + 1.3 * i + 2.1 * offset)

    def instance(self, label):
        from fmpy.fmi2 import FMU2Slave

        self.counter += 1
        slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                          modelIdentifier=self.md.coSimulation.modelIdentifier,
                          instanceName=f"{label}{self.counter}")
        slave.instantiate(loggingOn=True)
        return Instance(self, slave)


class Instance:
    def __init__(self, fmu: Fmu, slave):
        self.fmu, self.slave = fmu, slave

    def set(self, values: dict) -> None:
        setters = {"Real": self.slave.setReal, "Boolean": self.slave.setBoolean,
                   "Integer": self.slave.setInteger, "Enumeration": self.slave.setInteger,
                   "String": self.slave.setString}
        for name, value in values.items():
            v = self.fmu.variables[name]
            setters[v.type]([v.valueReference], [value])

    def initialise(self, parameters=None) -> "Instance":
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        self.set(self.fmu.parameters if parameters is None else parameters)
        self.slave.exitInitializationMode()
        return self

    def outputs(self) -> np.ndarray:
        return np.array(self.slave.getReal(self.fmu.out_vrs)) if self.fmu.out_vrs else np.zeros(0)

    def step(self, k, t, h, offset=0) -> np.ndarray:
        """Set the inputs of point k, step from t by h, return the outputs."""
        if self.fmu.in_vrs:
            self.slave.setReal(self.fmu.in_vrs, list(self.fmu.stimulus(k, offset)))
        self.slave.doStep(t, h)
        return self.outputs()

    def free(self) -> None:
        self.slave.freeInstance()


def grid(fmu: Fmu, steps=STEPS, varied=False):
    """[(k, t, h)]: fixed steps, or (where the FMU takes them) steps of h/2, h/2, h in turn, so
    that some communication points fall between the points of the fixed grid."""
    if not varied:
        return [(k, k * fmu.h, fmu.h) for k in range(steps)]
    points, t = [], 0.0
    for k in range(steps):
        h = fmu.h if k % 3 == 2 else fmu.h / 2
        points.append((k, t, h))
        t = (k // 3 + 1) * 2 * fmu.h if k % 3 == 2 else t + h    # no drift: every third point on k·2h
    return points


def run(instance: Instance, points, offset=0) -> np.ndarray:
    rows = [instance.outputs()]
    rows += [instance.step(k, t, h, offset) for k, t, h in points]
    return np.array(rows)


def fresh_run(fmu: Fmu, points, offset=0, label="run") -> np.ndarray:
    instance = fmu.instance(label).initialise()
    rows = run(instance, points, offset)
    instance.slave.terminate()
    instance.free()
    return rows


def difference(fmu: Fmu, expected, got, first_row=0) -> str | None:
    """Where two runs differ bit for bit (NaN equal to NaN), or None."""
    expected, got = np.asarray(expected), np.asarray(got)
    if expected.shape != got.shape:
        return f"{got.shape[0]} rows of {got.shape[1:]} outputs, expected {expected.shape}"
    same = expected.view(np.uint64) == got.view(np.uint64)
    if same.all():
        return None
    row, col = map(int, np.argwhere(~same)[0])
    return (f"{int((~same).any(axis=1).sum())} of {len(same)} rows differ, first at row {row + first_row}: "
            f"{fmu.outputs[col].name} = {float(got[row, col])!r}, expected {float(expected[row, col])!r}")


def _status_name(status):
    return ["fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending"][status] \
        if 0 <= status <= 5 else f"status {status}"


class Context:
    def __init__(self, fmu: Fmu, role, partner: Fmu | None, log: Log):
        self.fmu, self.role, self.partner, self.log = fmu, role, partner, log


def check_calling_sequence(c: Context):
    fmu = c.fmu
    rows = fresh_run(fmu, grid(fmu), label="sequence")
    if not np.isfinite(rows).all():
        row, col = map(int, np.argwhere(~np.isfinite(rows))[0])
        return False, f"{fmu.outputs[col].name} = {rows[row, col]} after step {row}"
    complaints = c.log.complaints()
    if complaints:
        return False, f"calls succeeded but the FMU logged: {complaints[0]}"
    return True, (f"instantiate, setupExperiment, enter/exitInitializationMode, {STEPS} doStep of "
                  f"{fmu.h:g} s, terminate, freeInstance: all fmi2OK, {len(fmu.outputs)} outputs finite")


def check_reset(c: Context):
    fmu = c.fmu
    points = grid(fmu)
    instance = fmu.instance("reset").initialise()
    first = run(instance, points)
    instance.slave.terminate()
    instance.slave.reset()
    second = run(instance.initialise(), points)
    instance.slave.terminate()
    instance.free()
    diff = difference(fmu, first, second)
    return (False, f"the run after fmi2Reset differs: {diff}") if diff else \
        (True, f"after terminate and fmi2Reset the same run is identical bit for bit ({len(points)} steps)")


def _interleaved(members, points):
    """Run (fmu, offset) members side by side, step by step; outputs per member."""
    instances = [fmu.instance("side").initialise() for fmu, _ in members]
    rows = [[i.outputs()] for i in instances]
    for k, t, h in points:
        for r, i, (_, offset) in zip(rows, instances, members):
            r.append(i.step(k, t, h, offset))
    for i in instances:
        i.slave.terminate()
        i.free()
    return [np.array(r) for r in rows]


def _compare_interleaved(groups, points, what):
    problems = []
    alone = {}
    for members in groups:
        for (fmu, offset), rows in zip(members, _interleaved(members, points)):
            key = (id(fmu), offset)
            if key not in alone:
                alone[key] = fresh_run(fmu, points, offset, label="alone")
            diff = difference(fmu, alone[key], rows)
            if diff:
                problems.append(f"{fmu.path.name} (stimulus {offset}) among {len(members)} instances: {diff}")
    if problems:
        return False, "; ".join(problems)
    return True, what


def check_instances(c: Context):
    fmu, points = c.fmu, grid(c.fmu)
    return _compare_interleaved([[(fmu, 0), (fmu, 1)], [(fmu, 0), (fmu, 1), (fmu, 2)]], points,
                                f"2 and 3 instances stepped in turn, each fed its own inputs, equal "
                                f"bit for bit to each run alone ({len(points)} steps)")


def check_instances_with_partner(c: Context):
    if c.partner is None:
        return None, "no --with FMU given"
    fmu, partner = c.fmu, c.partner
    h = max(fmu.h, partner.h)
    points = [(k, k * h, h) for k in range(STEPS)]
    return _compare_interleaved([[(fmu, 0), (partner, 0), (fmu, 1)]], points,
                                f"2 instances of {fmu.path.name} and 1 of {partner.path.name} in one "
                                f"process, stepped in turn, equal bit for bit to each run alone")


def check_variable_step(c: Context):
    """Steps split into h/2 + h/2 must end where one step of h ends. A sampled FMU (the
    controller, sampling at the fixed grid) must agree bit for bit; a continuous one within
    1e-4 of each output's scale, which catches an FMU that ignores the step size."""
    fmu = c.fmu
    if not fmu.variable_step:
        return None, "canHandleVariableCommunicationStepSize is false"
    fixed = [(k, k * fmu.h, fmu.h) for k in range(STEPS // 2)]
    split = []
    for k, t, h in fixed:
        split += [(k, t, h / 2), (k, t + h / 2, h / 2)]
    whole = fresh_run(fmu, fixed, label="whole")
    halves = fresh_run(fmu, split, label="halves")[::2]
    if not np.isfinite(halves).all():
        return False, "non-finite outputs with half steps"
    scale = np.abs(whole).max(axis=0) + np.ptp(whole, axis=0)
    excess = np.abs(halves - whole) - (1e-4 * scale + 1e-12)
    if (excess > 0).any():
        row, col = np.unravel_index(int(np.argmax(excess)), excess.shape)
        return False, (f"half steps end elsewhere than whole steps: {fmu.outputs[col].name} = "
                       f"{float(halves[row, col])!r} at t = {row * fmu.h:g} s, whole steps give {float(whole[row, col])!r}")
    worst = float(np.max(np.abs(halves - whole) / np.maximum(scale, 1e-300)))
    return True, (f"{len(split)} half steps agree with {len(fixed)} whole steps of {fmu.h:g} s "
                  f"(largest deviation {worst:.1e} of the output's scale)")


def _refusal(c: Context, action, names=()):
    """Run `action(instance)` on a fresh instance; it must fail with a log message (naming
    `names` if given) and leave a host that frees the instance and still runs another one."""
    from fmpy.fmi1 import FMICallException

    fmu = c.fmu
    instance = fmu.instance("bad")
    mark = c.log.mark()
    try:
        action(instance)
        status, function = None, None
    except FMICallException as exc:
        status, function = exc.status, exc.function
    complaints = c.log.complaints(mark)
    instance.free()
    gc.collect()            # a double release inside the FMU shows up here, in this check
    fresh_run(fmu, grid(fmu, 2), label="after")
    if status is None:
        return False, "accepted without complaint" + (f" (it logged: {complaints[0]})" if complaints else "")
    accepted = status in (2, 3) or (status == 4 and fmu.pythonfmu)
    if not accepted:
        return False, f"{function} returned {_status_name(status)}; fmi2Error or fmi2Discard expected"
    named = [m for m in complaints if all(n in m for n in names)]
    if not named:
        return False, (f"{function} returned {_status_name(status)} but logged no message"
                       + (f" naming {', '.join(names)}" if names else "")
                       + (f" (it logged: {complaints[0]})" if complaints else ""))
    note = " (PythonFMU 0.7.0 reports every exception as fatal)" if status == 4 else ""
    return True, f"{function} → {_status_name(status)}{note}: {named[0]}; instance freed, host alive"


def _contract_inputs(c: Context):
    from cosim.interface import joint_counts, required_variables

    names = [v.name for v in c.fmu.inputs]
    if c.role is not None:
        required = {n for n, causality, _ in required_variables(c.role, *joint_counts(list(c.fmu.variables)))
                    if causality == "input"}
        names = [n for n in names if n in required] or names
    return names


def _bad_input(value, pick):
    def check(c: Context):
        names = _contract_inputs(c)
        if not names:
            return None, "the FMU has no Real input"
        name = pick(names)

        def action(instance):
            instance.initialise()
            instance.set({name: value})
            instance.slave.doStep(0.0, c.fmu.h)
        return _refusal(c, action, [name])
    return check


def _fixed_parameters(c: Context):
    return [v.name for v in c.fmu.md.modelVariables
            if v.causality == "parameter" and v.type == "Real" and v.variability == "fixed"]


def _bad_parameter(value, pick):
    def check(c: Context):
        names = _fixed_parameters(c)
        if not names:
            return None, "the FMU has no fixed Real parameter"
        name = pick(names)
        return _refusal(c, _initialise_with(c, name, value), [name])
    return check


def _initialise_with(c: Context, name, value):
    """Initialise with the parameter `name` = `value`, then step: refused by then at the latest."""
    def action(instance):
        instance.initialise({**c.fmu.parameters, name: value})
        instance.slave.doStep(0.0, c.fmu.h)
    return action


def check_negative_step(c: Context):
    return _refusal(c, lambda i: (i.initialise(), i.slave.doStep(0.0, -c.fmu.h)))


def check_step_before_initialisation(c: Context):
    def action(instance):
        instance.slave.setupExperiment(startTime=0.0)
        instance.slave.doStep(0.0, c.fmu.h)
    return _refusal(c, action)


def check_fixed_parameter_after_initialisation(c: Context):
    names = _fixed_parameters(c)
    if not names:
        return None, "the FMU has no fixed Real parameter"
    name = names[0]
    start = float(c.fmu.variables[name].start or 0.0)
    return _refusal(c, lambda i: (i.initialise(), i.set({name: start * 1.5 + 1.0})), [name])


def check_out_of_range_parameter(c: Context):
    """The role's bounded parameters, else the declared min/max of the first bounded one."""
    values = {n: v for n, v in OUT_OF_RANGE.get(c.role, {}).items() if n in c.fmu.variables}
    if not values:
        for v in c.fmu.md.modelVariables:
            if v.causality == "parameter" and v.type == "Real" and (v.min is not None or v.max is not None):
                values = {v.name: float(v.min) - 1.0 - abs(float(v.min)) if v.min is not None
                          else float(v.max) + 1.0 + abs(float(v.max))}
                break
    if not values:
        return None, "no --role and no parameter with a declared min or max"
    results = []
    for name, value in values.items():
        ok, message = _refusal(c, _initialise_with(c, name, value), [name])
        results.append((ok, f"{name} = {value:g}: {message}"))
    return all(ok for ok, _ in results), "; ".join(m for _, m in results)


def check_sampling(c: Context):
    """interface.md for a controller sampling at t = k·T: a step longer than T and a step that
    passes a sample instant are refused with a message; between samples the output holds."""
    if c.role != "controller":
        return None, "only for --role controller"
    fmu = c.fmu
    T = float(fmu.parameters.get("T", fmu.variables["T"].start))
    problems, notes = [], []

    instance = fmu.instance("hold").initialise()
    held = instance.step(0, 0.0, T / 2)
    between = instance.step(1, T / 2, T / 2)        # new inputs, no sample instant inside
    sampled = instance.step(2, T, T / 2)
    instance.free()
    # what holds is the control output, the contract's outputs; a diagnostic such as the
    # reference x_d(t) may follow the time between samples
    from cosim.interface import joint_counts, required_variables
    control = {n for n, causality, _ in required_variables(c.role, *joint_counts(list(fmu.variables)))
               if causality == "output"}
    is_control = np.array([v.name in control for v in fmu.outputs], dtype=bool)
    between, sampled = np.where(is_control, between, held), np.where(is_control, sampled, held)
    if difference(fmu, held[None], between[None]):
        problems.append(f"the output changed between samples: {difference(fmu, held[None], between[None])}")
    if not difference(fmu, held[None], sampled[None]):
        problems.append("the output did not change at the sample t = T after the inputs changed")
    for what, action in (("a step of 1.5 T", lambda i: (i.initialise(), i.slave.doStep(0.0, 1.5 * T))),
                         ("a step from T/2 past T", lambda i: (i.initialise(), i.slave.doStep(0.0, T / 2),
                                                              i.slave.doStep(T / 2, T)))):
        ok, message = _refusal(c, action)
        (notes if ok else problems).append(f"{what}: {message}")
    if problems:
        return False, "; ".join(problems)
    return True, f"T = {T:g} s: output held between samples; " + "; ".join(notes)


def _state_run(fmu: Fmu):
    """A run with the role's parameters, on varied steps where the FMU takes them, so that a
    state is saved between two sample instants of a sampled FMU."""
    return grid(fmu, STEPS, varied=fmu.variable_step)


def check_state_get_set(c: Context):
    fmu = c.fmu
    if not fmu.get_set_state:
        return None, "canGetAndSetFMUstate is false"
    points = _state_run(fmu)
    j1, j2 = len(points) // 3 + 1, 2 * len(points) // 3
    instance = fmu.instance("state").initialise()
    rows = [instance.outputs()]
    states = {}
    for k, t, h in points:
        if k in (j1, j2):
            states[k] = instance.slave.getFMUstate()
        rows.append(instance.step(k, t, h))
    rows = np.array(rows)
    problems = []
    for j in (j2, j1):                         # back to the later state first, then the earlier
        instance.slave.setFMUstate(states[j])
        again = run(instance, points[j:])
        diff = difference(fmu, rows[j:], again, first_row=j)
        if diff:
            problems.append(f"after setFMUstate to the state of step {j}: {diff}")
    for state in states.values():
        instance.slave.freeFMUstate(state)
    instance.free()
    if problems:
        return False, "; ".join(problems)
    return True, (f"states saved at steps {j1} and {j2} of {len(points)}, restored after the run "
                  f"(later one first): the replays equal the run bit for bit")


def check_state_serialize(c: Context):
    fmu = c.fmu
    if not fmu.serialize_state:
        return None, "canSerializeFMUstate is false"
    points = _state_run(fmu)
    j = len(points) // 2 + 1
    source = fmu.instance("source").initialise()
    rows = [source.outputs()]
    for k, t, h in points:
        if k == j:
            state = source.slave.getFMUstate()
            data = source.slave.serializeFMUstate(state)
            if source.slave.serializeFMUstate(state) != data:
                return False, "serialising the same state twice gives different bytes"
            source.slave.freeFMUstate(state)
        rows.append(source.step(k, t, h))
    source.free()
    rows = np.array(rows)
    problems = []
    for what, target in (("a fresh instance (only instantiated)", fmu.instance("target")),
                         ("an instance initialised with the default parameters and stepped",
                          fmu.instance("other").initialise({}))):
        if what.startswith("an instance"):
            run(target, grid(fmu, 3), offset=5)
        state = target.slave.deSerializeFMUstate(data)
        target.slave.setFMUstate(state)
        target.slave.freeFMUstate(state)
        diff = difference(fmu, rows[j:], run(target, points[j:]), first_row=j)
        target.free()
        if diff:
            problems.append(f"in {what}: {diff}")
    if problems:
        return False, f"a state of {len(data)} bytes, deserialised and set " + "; ".join(problems)
    return True, (f"the state at step {j} ({len(data)} bytes) set into a fresh instance and into a "
                  f"stepped one of other parameters continues the run bit for bit")


HOST_CHECKS = {
    "calling-sequence": check_calling_sequence,
    "reset": check_reset,
    "instances": check_instances,
    "instances-with-partner": check_instances_with_partner,
    "variable-step": check_variable_step,
    "sampling": check_sampling,
    "state-get-set": check_state_get_set,
    "state-serialize": check_state_serialize,
    "bad-input.nan-input": _bad_input(math.nan, lambda names: names[0]),
    "bad-input.inf-input": _bad_input(math.inf, lambda names: names[-1]),
    "bad-input.nan-parameter": _bad_parameter(math.nan, lambda names: names[0]),
    "bad-input.inf-parameter": _bad_parameter(-math.inf, lambda names: names[-1]),
    "bad-input.negative-step": check_negative_step,
    "bad-input.step-before-init": check_step_before_initialisation,
    "bad-input.fixed-parameter-after-init": check_fixed_parameter_after_initialisation,
    "bad-input.out-of-range-parameter": check_out_of_range_parameter,
}


def worker(args) -> None:
    from fmpy.fmi1 import FMICallException

    with tempfile.TemporaryDirectory(prefix="cosim-check-") as workdir, open(args.results, "a") as out:
        fmu = Fmu(args.fmu, workdir, dict(p.split("=", 1) for p in args.set), ROLE_PARAMETERS.get(args.role),
                  args.step)
        partner = Fmu(args.partner, workdir, {}) if args.partner else None
        for name in args.checks:
            out.write(json.dumps({"start": name}) + "\n")
            out.flush()
            log = Log()
            try:
                with contextlib.redirect_stdout(log.buffer):
                    passed, message = HOST_CHECKS[name](Context(fmu, args.role, partner, log))
                    gc.collect()
            except FMICallException as exc:
                complaints = log.complaints()
                passed, message = False, f"{exc}" + (f": {complaints[-1]}" if complaints else "")
            except Exception as exc:        # the check's own expectations about the FMU failed
                passed, message = False, f"{type(exc).__name__}: {exc}"
            status = "skip" if passed is None else ("pass" if passed else "fail")
            out.write(json.dumps({"check": name, "status": status, "message": message}) + "\n")
            out.flush()


# ------------------------------------------------------------------------------------ checker side

def run_host_checks(fmu, checks, role=None, partner=None, parameters=None, step=None) -> list[Outcome]:
    """Run `checks` in worker processes, restarting after a crash; outcomes in `checks` order."""
    done: dict[str, Outcome] = {}
    remaining = list(checks)
    with tempfile.TemporaryDirectory(prefix="cosim-check-") as tmp:
        while remaining:
            results = Path(tmp) / f"results{len(done)}.jsonl"
            command = [sys.executable, "-m", "cosim.compliance.host", str(fmu), "--results", str(results),
                       *(["--role", role] if role else []), *(["--with", str(partner)] if partner else []),
                       *(["--step", repr(step)] if step else []),
                       *[a for n, v in (parameters or {}).items() for a in ("--set", f"{n}={v}")], *remaining]
            try:
                proc = subprocess.run(command, capture_output=True, text=True, timeout=WORKER_TIMEOUT,
                                      cwd=Path(__file__).resolve().parents[2])
                failure = None if proc.returncode == 0 else _death(proc.returncode, proc.stderr)
            except subprocess.TimeoutExpired as exc:
                failure = f"the host process did not finish within {WORKER_TIMEOUT:g} s" + \
                          _tail(exc.stderr.decode() if isinstance(exc.stderr, bytes) else exc.stderr)
            started = None
            if results.exists():
                for line in results.read_text().splitlines():
                    record = json.loads(line)
                    if "start" in record:
                        started = record["start"]
                    else:
                        done[record["check"]] = Outcome(record["check"], record["status"], record["message"])
                        started = None
            if failure is None and started is None:
                break
            crashed = started or remaining[0]
            done[crashed] = Outcome(crashed, "fail", failure or "the host process stopped in this check")
            remaining = [c for c in remaining if c not in done]
    return [done[c] for c in checks]


def _tail(stderr) -> str:
    lines = [line for line in (stderr or "").splitlines() if line.strip()]
    return (": " + " | ".join(lines[-3:])) if lines else ""


def _death(code, stderr) -> str:
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"the host process died of {name} during this check" + _tail(stderr)
    return f"the host process exited with code {code} during this check" + _tail(stderr)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description="compliance-suite worker (see cosim.check)")
    parser.add_argument("fmu")
    parser.add_argument("checks", nargs="+", choices=list(HOST_CHECKS))
    parser.add_argument("--results", required=True)
    parser.add_argument("--role")
    parser.add_argument("--with", dest="partner")
    parser.add_argument("--set", action="append", default=[])
    parser.add_argument("--step", type=float)
    worker(parser.parse_args(argv))


if __name__ == "__main__":
    main()
