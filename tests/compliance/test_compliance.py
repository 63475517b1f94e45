"""The compliance suite on our FMUs (everything passes) and on FMUs that must fail it."""
from __future__ import annotations

import json
import subprocess
import sys
import zipfile

import pytest
from lxml import etree

from cosim.compliance import run_checks
from cosim.compliance.host import HOST_CHECKS
from cosim.compliance.static import STATIC_CHECKS

from tests.conftest import ROOT

OTHER = {"plant": "controller", "controller": "plant"}
STATE_CHECKS = {"state-get-set", "state-serialize"}


def by_name(outcomes):
    return {o.check: o for o in outcomes}


# What cannot apply to our FMUs: they are Co-Simulation only and declare no min/max.
NOT_FOR_OURS = {"me-states", "bad-input.out-of-range-parameter"}


@pytest.mark.parametrize("role", ["plant", "controller"])
def test_our_fmus_pass_every_check(built, role):
    outcomes = run_checks(built[role], role=role, partner=built[OTHER[role]])
    assert [o.check for o in outcomes] == [*STATIC_CHECKS, *HOST_CHECKS]
    expected_skips = NOT_FOR_OURS | ({"sampling"} if role == "plant" else set())
    bad = [o.line() + " " + o.message for o in outcomes
           if o.status not in ("pass", "skip") or (o.status == "skip") != (o.check in expected_skips)]
    assert not bad, "\n".join(bad)
    # our refusals are checked before anything changes, and reported as such: fmi2Error
    refusals = [o for o in outcomes if o.check.startswith(("bad-input.", "role-parameter-range"))
                and o.status != "skip"]
    assert refusals and all("→ fmi2Error:" in o.message for o in refusals), [o.message for o in refusals]


@pytest.mark.parametrize("role", ["plant", "controller"])
def test_our_fmus_pass_without_a_role_too(built, role):
    """No warning either: our FMUs meet every recommendation, not only the rules."""
    outcomes = run_checks(built[role])
    bad = [o.line() for o in outcomes if o.status not in ("pass", "skip")]
    assert not bad, "\n".join(bad)
    needs_role = {o.check for o in outcomes if o.status == "skip"} - NOT_FOR_OURS
    assert needs_role == {"interface", "instances-with-partner", "sampling", "role-parameter-range"}


def test_plant_state_holds_the_adaptive_step_guess(built):
    """With a communication step longer than the adaptive integrator's step, the step guess
    decides the next step: a state without it would not replay bit for bit (tried: it fails)."""
    tight = {"solver.adaptive": "true", "solver.rtol": "1e-14", "solver.atol": "1e-14", "solver.max_step": "1"}
    outcomes = run_checks(built["plant"], role="plant", parameters=tight, step=0.05, only=STATE_CHECKS)
    assert all(o.status == "pass" for o in outcomes), [o.message for o in outcomes]


def test_state_of_registered_variables_only_fails_the_bit_for_bit_checks(standins):
    """PythonFMU's default FMU state misses the hidden state; with it added the same FMU passes."""
    dishonest = by_name(run_checks(standins["dishonest"], only=STATE_CHECKS))
    for name in STATE_CHECKS:
        assert dishonest[name].status == "fail"
        assert "rows differ" in dishonest[name].message and "y = " in dishonest[name].message
    honest = run_checks(standins["honest"], only=STATE_CHECKS)
    assert all(o.status == "pass" for o in honest), [o.message for o in honest]


def test_a_crash_fails_its_check_and_the_others_still_run(standins):
    outcomes = by_name(run_checks(standins["dishonest"], only={
        "calling-sequence", "bad-input.nan-input", "bad-input.negative-step", "bad-input.step-before-init"}))
    assert outcomes["calling-sequence"].status == "pass"
    assert outcomes["bad-input.nan-input"].status == "warn"        # a recommendation of ours
    assert "accepted without complaint" in outcomes["bad-input.nan-input"].message
    assert outcomes["bad-input.negative-step"].status == "fail"
    assert "SIGSEGV" in outcomes["bad-input.negative-step"].message
    assert outcomes["bad-input.step-before-init"].status in ("pass", "warn")    # ran after the crash


def test_wrong_role_and_damaged_description_fail_the_static_checks(built, tmp_path):
    assert by_name(run_checks(built["plant"], role="controller", only={"interface"}))["interface"].status == "fail"
    damaged = tmp_path / "damaged.fmu"
    with zipfile.ZipFile(built["plant"]) as src, zipfile.ZipFile(damaged, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                root = etree.fromstring(data)
                root.find(".//ScalarVariable[@name='base.mass']/Real").attrib.pop("unit")
                outputs = root.find("ModelStructure/Outputs")
                outputs.remove(outputs[0])
                data = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
            dst.writestr(item, data)
    outcomes = by_name(run_checks(damaged, only={"units", "units-declared", "model-structure", "validate"}))
    assert outcomes["units"].status == "pass"              # FMI 2.0 makes units optional
    assert outcomes["units-declared"].status == "warn" and "base.mass: no unit" in outcomes["units-declared"].message
    assert outcomes["model-structure"].status == "fail"
    assert "Outputs: 1 missing (base.position[1])" in outcomes["model-structure"].message
    assert outcomes["validate"].status == "fail"


def test_cli_exit_code_is_1_when_a_check_fails(standins):
    result = subprocess.run([sys.executable, "-m", "cosim.check", str(standins["dishonest"]), "--json",
                             *[a for name in sorted(STATE_CHECKS | {"reset"}) for a in ("--only", name)]],
                            cwd=ROOT, capture_output=True, text=True, timeout=120)
    outcomes = json.loads(result.stdout)
    assert [o["status"] for o in outcomes] == ["pass", "fail", "fail"]
    assert result.returncode == 1
