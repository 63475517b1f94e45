"""Fixtures for the sweep tests: the real FMUs and SSP, built once per session in a subprocess,
and study files written next to it."""

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def system(tmp_path_factory):
    out = tmp_path_factory.mktemp("build")
    done = subprocess.run([sys.executable, "-m", "cosim.build", "--out", str(out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return out / "uvms_rac.ssp"


@pytest.fixture
def write_study(system, tmp_path):
    """write_study(text, name) -> path of a study file on the session's system."""
    def write(text, name="study"):
        path = tmp_path / f"{name}.toml"
        path.write_text(f'system = "{system}"\n' + textwrap.dedent(text))
        return path
    return write
