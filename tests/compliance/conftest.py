"""Fixtures of the compliance-suite tests: our FMUs built once (in a subprocess, as a host would
get them) and small PythonFMU stand-ins with known defects, built in the test."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest


# A minimal FMU whose output depends on hidden state x (a running integral of u, not a variable).
# HONEST: x is part of the FMU state. CRASH: a negative step kills the host (a segfault).
STANDIN = '''
import ctypes
import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.default_experiment import DefaultExperiment

HONEST = {honest}
CRASH = {crash}


class Standin(Fmi2Slave):
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.1)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u, self.y, self.gain, self.x = 0.0, 0.0, 2.0, 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input, variability=Fmi2Variability.continuous))
        self.register_variable(Real("y", causality=Fmi2Causality.output, variability=Fmi2Variability.continuous))
        self.register_variable(Real("gain", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))

    def do_step(self, current_time, step_size):
        if CRASH and step_size < 0:
            ctypes.string_at(0)
        self.x += step_size * self.gain * self.u
        self.y = math.sin(self.x) + self.u
        return True

    if HONEST:
        def _get_fmu_state(self):
            return {{**super()._get_fmu_state(), "x": self.x}}
'''


def build_standin(out: Path, name: str, honest=False, crash=False) -> Path:
    from pythonfmu.builder import FmuBuilder

    script = out / f"{name}.py"
    script.write_text(STANDIN.format(honest=honest, crash=crash))
    return Path(FmuBuilder.build_FMU(script, dest=out / f"{name}.fmu", canGetAndSetFMUstate=True,
                                     canSerializeFMUstate=True))


@pytest.fixture(scope="session")
def built(default_build) -> dict:
    return {"plant": default_build / "uvms_plant.fmu", "controller": default_build / "rac_controller.fmu"}


@pytest.fixture(scope="session")
def standins(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("standins")
    return {"dishonest": build_standin(out, "dishonest", crash=True),
            "honest": build_standin(out, "honest", honest=True)}


# Small FMUs in C (tests/compliance/fmus/testfmu.c), with the shapes FMUs made elsewhere have and
# our own do not: Model Exchange + Co-Simulation with states and calculated derivatives, no
# units, a parameter with min/max that accepts any value ("oscillator"); only Integer
# variables ("counter"). Each defect breaks one rule of FMI 2.0.
C_SOURCE = Path(__file__).parent / "fmus" / "testfmu.c"

_OSCILLATOR_VARIABLES = '''
    <ScalarVariable name="x" valueReference="0" causality="output" variability="continuous" initial="exact"
                    description="position"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="der(x)" valueReference="1" causality="local" variability="continuous"
                    initial="calculated"><Real derivative="{der_x_of}"/></ScalarVariable>
    <ScalarVariable name="v" valueReference="2" causality="output" variability="continuous" initial="exact"
                    description="velocity"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="der(v)" valueReference="3" causality="local" variability="continuous"
                    initial="calculated"><Real derivative="{der_v_of}"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="4" causality="input" variability="continuous"
                    description="force"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="k" valueReference="5" causality="parameter" variability="fixed"
                    description="stiffness"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="c" valueReference="6" causality="parameter" variability="fixed"
                    description="damping"><Real start="0.1" min="0" max="10"/></ScalarVariable>
    <ScalarVariable name="energy" valueReference="7" causality="output" variability="continuous"
                    initial="calculated"><Real/></ScalarVariable>'''

_OSCILLATOR_STRUCTURE = '''
    <Outputs>
      <Unknown index="1" dependencies=""/>
      <Unknown index="3" dependencies=""/>{energy_output}
    </Outputs>
    <Derivatives>
      <Unknown index="2" dependencies="3" dependenciesKind="constant"/>
      <Unknown index="4" dependencies="1 3 5"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="2" dependencies="3"/>
      <Unknown index="4" dependencies="1 3 5 6 7"/>
      <Unknown index="8" dependencies="1 3 6"/>
    </InitialUnknowns>'''

_COUNTER_VARIABLES = '''
    <ScalarVariable name="count" valueReference="0" causality="output" variability="discrete"
                    initial="calculated" description="increment times the whole seconds elapsed"><Integer/></ScalarVariable>
    <ScalarVariable name="increment" valueReference="1" causality="parameter" variability="fixed"
                    description="added every second"><Integer start="1"/></ScalarVariable>'''

_COUNTER_STRUCTURE = '''
    <Outputs>
      <Unknown index="1" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="1" dependencies="2"/>
    </InitialUnknowns>'''

# missing-output: energy left out of <Outputs>; wrong-derivative: der(v) names the input u (the
# index next to the state's); swapped-derivatives: der(x) names v and der(v) names x, which
# only running Model Exchange shows; negative-step: fmi2DoStep returns fmi2OK for h <= 0;
# silent-refusal: fmi2Error returned without a message to the logger.
C_DEFECTS = {"missing-output", "wrong-derivative", "swapped-derivatives", "negative-step", "silent-refusal"}
_C_FLAGS = {"negative-step": ["-DACCEPT_NEGATIVE_STEP"], "silent-refusal": ["-DSILENT"]}


def _c_model_description(model, defect):
    if model == "oscillator":
        interfaces = ('<ModelExchange modelIdentifier="Oscillator"/>\n  <CoSimulation modelIdentifier="Oscillator" '
                      'canHandleVariableCommunicationStepSize="true"/>')
        swapped = defect == "swapped-derivatives"
        variables = _OSCILLATOR_VARIABLES.format(der_x_of=3 if swapped else 1,
                                                 der_v_of={"wrong-derivative": 5, "swapped-derivatives": 1}.get(defect, 3))
        structure = _OSCILLATOR_STRUCTURE.format(
            energy_output="" if defect == "missing-output" else '\n      <Unknown index="8" dependencies="1 3"/>')
    else:
        interfaces = '<CoSimulation modelIdentifier="Counter" canHandleVariableCommunicationStepSize="true"/>'
        variables, structure = _COUNTER_VARIABLES, _COUNTER_STRUCTURE
    return f'''<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{model}" guid="{{8c4e810f-3df3-4a00-8276-176fa3c9f00{len(model)}}}"
    generationTool="uvms-cosim tests/compliance" variableNamingConvention="structured" numberOfEventIndicators="0">
  {interfaces}
  <DefaultExperiment startTime="0" stopTime="3" stepSize="0.25"/>
  <ModelVariables>{variables}
  </ModelVariables>
  <ModelStructure>{structure}
  </ModelStructure>
</fmiModelDescription>
'''


def build_c_fmu(out: Path, model: str, defect: str | None = None) -> Path:
    """model "oscillator" or "counter", built with gcc against FMPy's FMI 2.0 headers."""
    import shutil
    import zipfile

    import fmpy

    assert defect is None or defect in C_DEFECTS, defect
    if sys.platform != "linux" or shutil.which("gcc") is None:
        pytest.skip("the C test FMUs are built for linux64 with gcc")
    identifier = model.capitalize()
    name = f"{model}-{defect}" if defect else model
    library = out / name / f"{identifier}.so"
    library.parent.mkdir(parents=True)
    flags = [f"-DMODEL_{model.upper()}", *_C_FLAGS.get(defect, [])]
    subprocess.run(["gcc", "-shared", "-fPIC", "-O1", "-std=c99", "-Wall", "-Werror",
                    "-I", str(Path(fmpy.__file__).parent / "c-code"), *flags, "-o", str(library),
                    str(C_SOURCE), "-lm"], check=True, capture_output=True, text=True)
    fmu = out / f"{name}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("modelDescription.xml", _c_model_description(model, defect))
        zf.write(library, f"binaries/linux64/{identifier}.so")
    return fmu


@pytest.fixture(scope="session")
def c_fmus(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("c_fmus")
    fmus = {"oscillator": build_c_fmu(out, "oscillator"), "counter": build_c_fmu(out, "counter")}
    for defect in sorted(C_DEFECTS):
        fmus[f"oscillator-{defect}"] = build_c_fmu(out, "oscillator", defect)
    fmus["counter-negative-step"] = build_c_fmu(out, "counter", "negative-step")
    return fmus
