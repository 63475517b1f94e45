"""The master imports nothing that the FMUs bundle: Python FMUs share the host's sys.modules, so a
master that imported `uvms` or `fmus.common` from a checkout would make every FMU run that copy
(and refuse FMUs built from other sources) instead of the one it carries."""
import subprocess
import sys

MODULES = ("cosim", "cosim.master", "cosim.run", "cosim.ssd", "cosim.ssd_write", "cosim.ssp_pack",
           "cosim.results", "cosim.plots", "cosim.interface", "cosim.check", "cosim.crosscheck", "cosim.build",
           "cosim.paths")


def test_master_modules_import_no_bundled_package():
    script = ("import importlib, sys\n"
              f"for name in {MODULES!r}:\n"
              "    importlib.import_module(name)\n"
              "print(sorted(m for m in sys.modules if m.split('.')[0] in ('uvms', 'fmus')))\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"
