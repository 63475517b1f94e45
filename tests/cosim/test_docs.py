"""The docs stand alone: nothing in the project points outside it, and the README lists every
option of every command."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
OUTSIDE = "/".join(("shared", ""))      # the internal notes' folder, not part of the repository


def project_files():
    listed = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    return [ROOT / name for name in listed.split()]


def test_no_file_refers_outside_the_repository():
    offenders = [str(p.relative_to(ROOT)) for p in project_files()
                 if p.is_file() and p.suffix in (".py", ".md", ".toml", ".ssd", ".ssv", ".c", "")
                 and OUTSIDE in p.read_text(errors="replace")]
    assert offenders == []


def test_interface_doc_states_the_contract_before_the_tables():
    text = (ROOT / "docs" / "interface.md").read_text()
    contract, generated = text.split("## The variables of our FMUs (generated)")
    for rule in ("**Required of each role: the signals.**", "**Optional: used when present.**",
                 "**Timing.**", "**Units, frames, conventions.**", "**Errors.**"):
        assert rule in contract
    assert "| `base.force[1..3]` | input |" in generated


@pytest.mark.parametrize("module", ["cosim.run", "cosim.build", "cosim.check", "cosim.crosscheck",
                                    "cosim.interface_doc", "cosim.ssd_write"])
def test_readme_lists_every_option(module):
    readme = (ROOT / "README.md").read_text()
    row = next((line for line in readme.splitlines() if line.startswith(f"| `python -m {module}")), None)
    assert row is not None, f"no README row for python -m {module}"
    shown = subprocess.run([sys.executable, "-m", module, "--help"], cwd=ROOT, capture_output=True,
                           text=True, check=True).stdout
    options = set(re.findall(r"(--[a-z][a-z-]*)", shown)) - {"--help"}
    assert options and not [o for o in options if f"`{o}" not in row]
