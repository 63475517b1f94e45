"""Fixtures shared by every test directory."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def default_build(tmp_path_factory) -> Path:
    """Our two FMUs and the closed-loop SSP of the paper robot, built once per session by
    `python -m cosim.build` in a subprocess (so that this process imports nothing from the build
    and the FMUs meet it as a host would). Tests read these files; none may change them."""
    out = tmp_path_factory.mktemp("default_build")
    result = subprocess.run([sys.executable, "-m", "cosim.build", "--out", str(out)], cwd=ROOT,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return out
