"""Fixtures for the FMU tests: the plant FMU is built once per session, in a subprocess, so this
process imports nothing from the build and each FMU test sees the FMU as a host would."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

ROOT = Path(__file__).resolve().parents[2]


def build(out: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim.build", "--out", str(out), *args],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="session")
def plant_fmu(default_build) -> Path:
    return default_build / "uvms_plant.fmu"


@pytest.fixture(scope="session")
def plant_dir(plant_fmu, tmp_path_factory) -> Path:
    return Path(extract(plant_fmu, unzipdir=tmp_path_factory.mktemp("plant")))


class Plant:
    """One FMPy instance of the plant, addressed by variable names."""

    def __init__(self, unzip_dir: Path, instance_name: str):
        self.md = read_model_description(str(unzip_dir))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=str(unzip_dir),
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        self.fmu.instantiate(loggingOn=True)

    def initialise(self, parameters=None) -> None:
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.set(parameters or {})
        self.fmu.exitInitializationMode()

    def set(self, values: dict) -> None:
        if values:
            self.fmu.setReal([self.vr[k] for k in values], [float(v) for v in values.values()])

    def get(self, *names) -> list[float]:
        return self.fmu.getReal([self.vr[n] for n in names])

    def names(self, causality) -> list[str]:
        return [v.name for v in self.md.modelVariables if v.causality == causality and v.type == "Real"]

    def close(self) -> None:
        self.fmu.freeInstance()


@pytest.fixture
def plant(plant_dir, request):
    instance = Plant(plant_dir, request.node.name)
    yield instance
    instance.close()
