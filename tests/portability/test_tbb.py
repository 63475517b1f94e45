"""The `ecos` host runs wherever pip works: on a machine without Debian's libtbb12 it takes the
libtbb.so.12 of the PyPI `tbb` wheel; where neither is there, its tests skip saying why."""
from __future__ import annotations

import builtins
import shutil
import stat
import subprocess
import sys

import pytest

from .conftest import _import_ecospy, _wheel_tbb
from .portability_support import CLEAN_ENV


def test_ecos_starts_on_the_tbb_wheels_library(tmp_path):
    tbb_dir = _wheel_tbb(tmp_path / "tbb")
    if tbb_dir is None:
        pytest.skip("the tbb wheel is not installed (pip install tbb)")
    assert [p.name for p in tbb_dir.iterdir()] == ["libtbb.so.12"]     # nothing else on that path
    ecospy, reason = _import_ecospy(tbb_dir)
    if ecospy is None:
        pytest.skip(reason)
    from pathlib import Path
    program = tmp_path / "ecos"
    shutil.copy(Path(ecospy.__file__).parent / "binaries" / "ecos", program)
    program.chmod(program.stat().st_mode | stat.S_IXUSR)
    env = dict(CLEAN_ENV, LD_LIBRARY_PATH=str(tbb_dir))
    linked = subprocess.run(["ldd", program], env=env, capture_output=True, text=True).stdout
    assert f"libtbb.so.12 => {tbb_dir}/libtbb.so.12" in linked, linked
    assert subprocess.run([program, "--version"], env=env, capture_output=True).returncode == 0


def test_missing_libtbb_skips_with_the_reason(monkeypatch):
    real_import = builtins.__import__

    def without_libtbb(name, *args, **kwargs):
        if name == "ecospy":
            raise OSError("libtbb.so.12: cannot open shared object file: No such file or directory")
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "ecospy", raising=False)
    monkeypatch.setattr(builtins, "__import__", without_libtbb)
    ecospy, reason = _import_ecospy(None)
    assert ecospy is None
    assert reason.startswith("import ecospy: libtbb.so.12: cannot open shared object file")
    assert "apt-get install libtbb12, or pip install tbb" in reason
