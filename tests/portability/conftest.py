"""Fixtures for the portability tests: a numpy-importing PythonFMU test FMU, its portable copy,
and the non-Python hosts that run them (skipped, with the reason, when they are missing)."""
from __future__ import annotations

import ctypes
import importlib.metadata
import shutil
import stat
import subprocess
from pathlib import Path

import pytest
from pythonfmu.builder import FmuBuilder

from fmus.common.portable import make_portable
from .portability_support import CLEAN_ENV

HERE = Path(__file__).parent


def build(model: str, dest: Path) -> Path:
    return Path(FmuBuilder.build_FMU(HERE / "models" / f"{model}.py", dest=dest))


@pytest.fixture(scope="session")
def built_fmu(tmp_path_factory) -> Path:
    """The FMU exactly as PythonFMU builds it."""
    return build("portability_integrator", tmp_path_factory.mktemp("built"))


@pytest.fixture(scope="session")
def portable_fmu(built_fmu, tmp_path_factory) -> Path:
    fmu = tmp_path_factory.mktemp("portable") / built_fmu.name
    shutil.copy(built_fmu, fmu)
    make_portable(fmu)
    return fmu


@pytest.fixture(scope="session")
def portable_source_fmu(tmp_path_factory) -> Path:
    """A second Python FMU, to drive the integrator's input."""
    fmu = build("portability_source", tmp_path_factory.mktemp("source"))
    make_portable(fmu)
    return fmu


@pytest.fixture(scope="session")
def real_build(default_build) -> Path:
    """Our two FMUs and the closed-loop SSP, built by `python -m cosim.build` from this tree."""
    return default_build


def _wheel_tbb(private_dir: Path) -> Path | None:
    """A folder holding only the libtbb.so.12 of the PyPI `tbb` wheel (installed under
    sys.prefix/lib, beside what may be libpython: a folder of its own keeps the clean-environment
    hosts from finding anything else there), or None without the wheel."""
    try:
        wheel = importlib.metadata.distribution("tbb")
    except importlib.metadata.PackageNotFoundError:
        return None
    library = next((f for f in wheel.files or [] if f.name == "libtbb.so.12"), None)
    if library is None:
        return None
    private_dir.mkdir(parents=True, exist_ok=True)
    link = private_dir / "libtbb.so.12"
    if not link.exists():
        link.symlink_to(Path(wheel.locate_file(library)).resolve())
    return private_dir


def _import_ecospy(tbb_dir: Path | None):
    """(ecospy, None) or (None, why not). Its extension links libtbb.so.12: without the system's
    libtbb12 the import fails (ImportError or OSError) unless the wheel's copy is loaded first."""
    try:
        import ecospy
        return ecospy, None
    except ModuleNotFoundError:
        return None, "ecospy is not installed (pip install ecospy)"
    except (ImportError, OSError) as exc:
        failure = exc
    if tbb_dir is None:
        return None, f"import ecospy: {failure} (apt-get install libtbb12, or pip install tbb)"
    ctypes.CDLL(str(tbb_dir / "libtbb.so.12"), mode=ctypes.RTLD_GLOBAL)
    try:
        import ecospy
        return ecospy, None
    except (ImportError, OSError) as exc:
        return None, f"import ecospy, with the tbb wheel's libtbb.so.12 loaded: {exc}"


@pytest.fixture(scope="session")
def ecos(tmp_path_factory) -> Path:
    """The `ecos` command-line program of the ecospy wheel, a C++ FMI host. It links
    libtbb.so.12: the system's (Debian's libtbb12) where there is one, else the PyPI `tbb`
    wheel's, found through a wrapper that sets only the program's own library path."""
    tbb_dir = _wheel_tbb(tmp_path_factory.mktemp("tbb"))
    ecospy, reason = _import_ecospy(tbb_dir)
    if ecospy is None:
        pytest.skip(reason)
    shipped = Path(ecospy.__file__).parent / "binaries" / "ecos"
    if not shipped.is_file():
        pytest.skip(f"the ecospy wheel has no {shipped}")
    # The wheel may ship it without its execute bit; a copy avoids changing the installation.
    program = tmp_path_factory.mktemp("ecos") / "ecos"
    shutil.copy(shipped, program)
    program.chmod(program.stat().st_mode | stat.S_IXUSR)
    probe = subprocess.run([program, "--version"], env=CLEAN_ENV, capture_output=True, text=True)
    if probe.returncode != 0 and tbb_dir is not None:
        wrapper = program.with_name("ecos-with-tbb")
        wrapper.write_text(f'#!/bin/sh\nLD_LIBRARY_PATH="{tbb_dir}" exec "{program}" "$@"\n')
        wrapper.chmod(0o755)
        program, probe = wrapper, subprocess.run([wrapper, "--version"], env=CLEAN_ENV, capture_output=True,
                                                 text=True)
    if probe.returncode != 0:
        pytest.skip(f"ecos does not start (apt-get install libtbb12, or pip install tbb): {probe.stderr.strip()}")
    return program


@pytest.fixture(scope="session")
def fmihost(tmp_path_factory) -> Path:
    """tests/portability/fmihost.c, a minimal C host, compiled."""
    if shutil.which("gcc") is None:
        pytest.skip("gcc is not installed")
    program = tmp_path_factory.mktemp("fmihost") / "fmihost"
    subprocess.run(
        ["gcc", "-O2", "-Wall", "-o", program, HERE / "fmihost.c", "-ldl"], check=True
    )
    return program


@pytest.fixture(scope="session")
def valgrind() -> str:
    found = shutil.which("valgrind")
    if found is None:
        pytest.skip("valgrind is not installed (apt-get install valgrind)")
    return found
