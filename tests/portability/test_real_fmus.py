"""Our real FMUs, not a test model: each alone and the SSP closed loop in the `ecos` program (a
C++ host) from a clean environment, with FMPy's and our master's results; each alone in a
Python that cannot import this project; the requirements file `pythonfmu deploy` installs."""
from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from fmus.common.build import RUNTIME_REQUIREMENTS

from .portability_support import ecos_columns, run_ecos, run_isolated_fmpy

ROOT = Path(__file__).resolve().parents[2]
STEP = 0.01
STEPS = 200
ECOS_PRECISION = 1e-6       # ecos logs six decimals
FMUS = {"plant": "uvms_plant", "controller": "rac_controller"}


def largest_difference(ecos_log: dict, component: str, reference: np.ndarray, first_row=0) -> float:
    """Largest |ecos − reference| over every Real output of `component` that both recorded,
    from row `first_row` on."""
    names = [n for n in reference.dtype.names[1:] if f"{component}::{n}" in ecos_log]
    assert len(names) > 5, names
    rows = len(reference)
    assert len(ecos_log["time"]) == rows
    np.testing.assert_allclose(ecos_log["time"], reference["time"], atol=1e-9)
    return max(float(np.max(np.abs(ecos_log[f"{component}::{n}"][first_row:] - reference[n][first_row:])))
               for n in names)


@pytest.fixture(scope="session", params=sorted(FMUS))
def isolated(request, real_build, tmp_path_factory):
    """(component, FMU, its run in FMPy where `uvms` is not importable)."""
    fmu = real_build / f"{FMUS[request.param]}.fmu"
    run = run_isolated_fmpy(fmu, STEP * STEPS, STEP, tmp_path_factory.mktemp(request.param))
    return request.param, fmu, run


def test_robot_file_reads_in_an_ascii_locale():
    """A C host started with no LANG runs the FMU's interpreter with ASCII as the locale's
    encoding (an embedded Python does not switch to UTF-8 mode); the robot file is UTF-8."""
    ascii_env = {**os.environ, "LC_ALL": "C", "PYTHONUTF8": "0", "PYTHONCOERCECLOCALE": "0"}
    probe = ("import locale, sys, uvms; assert locale.getpreferredencoding(False) == "
             "'ANSI_X3.4-1968', locale.getpreferredencoding(False); uvms.load_robot('paper')")
    result = subprocess.run([sys.executable, "-c", probe], env=ascii_env, cwd=ROOT,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert any(b >= 0x80 for b in (ROOT / "uvms" / "robots" / "paper.toml").read_bytes())


def test_fmu_runs_where_the_project_is_not_importable(isolated):
    component, fmu, run = isolated
    assert not run.report["uvms_importable"] and not run.report["fmus_importable"]
    # the FMU's own copy, extracted by FMPy into a temporary directory
    assert "/resources/uvms/" in run.report["uvms_file"]
    assert not run.report["uvms_file"].startswith(str(ROOT))
    assert len(run.result) == STEPS + 1


def test_fmu_alone_in_ecos_equals_fmpy(ecos, isolated, tmp_path):
    """No inputs: the plant drifts under its zero-force inputs, the controller answers
    measurements that are all zero."""
    component, fmu, run = isolated
    result = run_ecos(ecos, fmu, tmp_path, STEP, STEPS)
    assert result.returncode == 0, result.stdout + result.stderr
    ecos_log = ecos_columns(tmp_path / f"{fmu.stem}.csv")
    assert np.ptp(np.column_stack([run.result[n] for n in run.result.dtype.names[1:]]), axis=0).max() > 1e-3
    assert largest_difference(ecos_log, "instance", run.result) <= ECOS_PRECISION


def master_run(ssp: Path, coupling: str, out: Path) -> np.ndarray:
    result = subprocess.run(
        [sys.executable, "-m", "cosim.run", str(ssp), "--coupling", coupling,
         "--stop-time", str(STEP * STEPS), "--out", str(out), "--no-plots", "--quiet"],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return read_csv(out / "results.csv")


def test_ssp_closed_loop_in_ecos_equals_our_jacobi_master(ecos, real_build, tmp_path):
    """ecos's fixed-step algorithm is Jacobi, as libcosim's: every FMU steps from the same
    communication point, then all connections are transferred. Our Gauss–Seidel run differs
    by far more than ecos's precision, so the comparison tells the couplings apart."""
    ssp = real_build / "uvms_rac.ssp"
    result = run_ecos(ecos, ssp, tmp_path, STEP, STEPS, "--parameterSet", "paper")
    assert result.returncode == 0, result.stdout + result.stderr
    ecos_log = ecos_columns(tmp_path / "uvms_rac.csv")
    jacobi = master_run(ssp, "jacobi", tmp_path / "jacobi")
    gauss_seidel = master_run(ssp, "gauss-seidel", tmp_path / "gauss-seidel")
    assert largest_difference(ecos_log, "plant", jacobi) <= ECOS_PRECISION
    assert largest_difference(ecos_log, "controller", jacobi, first_row=1) <= ECOS_PRECISION
    # Row 0: ecos leaves initialisation mode in every FMU before it passes the plant's initial
    # outputs on, so the controller's start-time diagnostics (ref.*, task.*: cosim/master.py,
    # initialisation) come from its inputs' start values there; its command u is the same.
    command = [n for n in jacobi.dtype.names if n.startswith(("base.force", "base.torque")) or ".tau[" in n]
    assert max(abs(ecos_log[f"controller::{n}"][0] - jacobi[n][0]) for n in command) <= ECOS_PRECISION
    assert largest_difference(ecos_log, "plant", gauss_seidel) > 1e3 * ECOS_PRECISION


def test_fmu_ships_requirements_that_pythonfmu_deploy_installs(real_build):
    from importlib.metadata import version

    for name in FMUS.values():
        fmu = real_build / f"{name}.fmu"
        with zipfile.ZipFile(fmu) as archive:
            pins = archive.read("resources/requirements.txt").decode().split()
        assert pins == [f"{p}=={version(p)}" for p in RUNTIME_REQUIREMENTS]
    # Everything pinned is installed here, so pip has nothing to fetch; no index keeps it so.
    result = subprocess.run([sys.executable, "-m", "pythonfmu", "deploy", "-f", str(fmu)],
                            env={**os.environ, "PIP_NO_INDEX": "1"},
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "numpy" in result.stdout
