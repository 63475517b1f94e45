"""Where the commands read their shipped files and write what they make.

Shipped files are found next to the imported packages (a checkout, an editable install or
site-packages alike). What the commands make never goes there: builds they need for themselves
go to a per-user cache, results under the current directory.
"""
from __future__ import annotations

import importlib.metadata
import importlib.util
import os
from pathlib import Path

DISTRIBUTION = "uvms-cosim"
CACHE_ENV = "UVMS_COSIM_CACHE"
SSP_DIR = Path(__file__).parent / "ssp"  # SSD template and parameter sets (a link to ssp/ in a checkout)


def cache_root() -> Path:
    """$UVMS_COSIM_CACHE, else $XDG_CACHE_HOME/uvms-cosim, else ~/.cache/uvms-cosim."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV]).expanduser().absolute()
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    # the XDG specification says to ignore a relative path
    base = Path(xdg) if os.path.isabs(xdg) else Path.home() / ".cache"
    return base / DISTRIBUTION


def results_dir(name: str) -> Path:
    """The default output directory of a run: results/<name> under the current directory."""
    return Path.cwd() / "results" / name


def package_dir(name: str) -> Path:
    """The directory of package `name` as this process would import it, found without importing
    it (the master must not import what the FMUs bundle: tests/cosim/test_isolation.py). For a
    namespace package (fmus) the first of its directories, where its subpackages are found."""
    spec = importlib.util.find_spec(name)
    dirs = [Path(p) for p in (spec.submodule_search_locations or []) if Path(p).is_dir()] if spec else []
    if not dirs:
        raise ModuleNotFoundError(f"package {name} is not installed")
    return dirs[0]


def version() -> str:
    """The installed distribution's version ("unknown" when the sources run uninstalled)."""
    try:
        return importlib.metadata.version(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"
