"""The suite judges by the standard: FMUs of the shapes made elsewhere pass without a role, each
real defect fails on its own check, recommendations only warn, the checker's own failures are
its own, and the command line answers every kind of bad input with one line and an exit code."""
from __future__ import annotations

import json
import re
import subprocess
import sys
import zipfile

import pytest

from cosim import check as cli
from cosim.compliance import BASES, Outcome, run_checks, static
from cosim.compliance.host import HOST_CHECKS, Context, Log, _run_one, run_host_checks
from cosim.compliance.static import STATIC_CHECKS

from tests.conftest import ROOT

SHAPES = ("oscillator", "counter")


def by_name(outcomes):
    return {o.check: o for o in outcomes}


def checker(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "cosim.check", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def judged(c_fmus) -> dict:
    """Every check of every C test FMU, run once."""
    return {name: by_name(run_checks(path)) for name, path in c_fmus.items()}


def test_every_check_has_a_basis_and_the_docs_list_it():
    assert list(BASES) == [*STATIC_CHECKS, *HOST_CHECKS]
    docs = (ROOT / "docs" / "compliance.md").read_text().split("\n## The checks\n")[1].split("\n## ")[0]
    rows = dict(re.findall(r"^\| `([\w.-]+)` \| ([^|]+) \|", docs, flags=re.M))
    assert set(rows) == set(BASES), set(rows) ^ set(BASES)
    for name, basis in BASES.items():
        listed = rows[name].strip()
        if basis.kind == "fmi":
            assert basis.source.split(" ")[2] in listed, (name, listed)      # the section, e.g. §2.2.8
        else:
            assert basis.kind in listed, (name, listed)


@pytest.mark.parametrize("shape", SHAPES)
def test_shapes_made_elsewhere_pass_without_a_role(judged, shape):
    outcomes = judged[shape]
    assert not [o.line() for o in outcomes.values() if o.status in ("fail", "error")]
    for o in outcomes.values():
        assert o.basis == BASES[o.check].kind and o.source == BASES[o.check].source
        assert o.status != "warn" or o.basis == "recommendation"


def test_model_exchange_states_and_calculated_derivatives_are_structure_the_standard_wants(judged):
    outcomes = judged["oscillator"]
    assert "ModelExchange + CoSimulation: 3 Outputs, 2 states in Derivatives, 3 InitialUnknowns" in \
        outcomes["model-structure"].message
    assert outcomes["dependencies"].status == "pass"
    assert outcomes["me-states"].status == "pass" and "x, v and der(x), der(v)" in outcomes["me-states"].message


def test_no_units_is_fmi_compliant_and_only_short_of_our_recommendation(judged):
    outcomes = judged["oscillator"]
    assert outcomes["units"].status == "pass"
    assert outcomes["units-declared"].status == "warn" and "x: no unit" in outcomes["units-declared"].message


def test_a_parameter_whose_range_is_not_enforced_only_warns(judged):
    out_of_range = judged["oscillator"]["bad-input.out-of-range-parameter"]
    assert (out_of_range.status, out_of_range.basis) == ("warn", "recommendation")
    assert out_of_range.message.startswith("c = -1: accepted without complaint")


def test_integer_outputs_are_compared_like_reals(judged):
    outcomes = judged["counter"]
    for name in ("calling-sequence", "reset", "instances", "variable-step"):
        assert outcomes[name].status == "pass", outcomes[name].line()
    assert "1 outputs" in outcomes["calling-sequence"].message
    assert outcomes["bad-input.nan-input"].message == "the FMU has no Real input"
    assert outcomes["me-states"].message == "no ModelExchange interface"


# defect: (the FMU it is in, the checks it fails and what they say, other verdicts that follow)
DEFECTS = {
    "missing-output": ("oscillator", {"model-structure": "Outputs: 1 missing (energy)",
                                      "validate": "Outputs must have exactly one entry"}, {}),
    # without a valid state der(v) names no state: Knowns change, and Model Exchange cannot be run
    "wrong-derivative": ("oscillator", {"model-structure": "der(v): derivative = 5 names u (input"},
                         {"dependencies": "warn", "me-states": "skip"}),
    "swapped-derivatives": ("oscillator", {"me-states": "fmi2GetContinuousStates[0] = 1.0, but v = 0.0"}, {}),
    "negative-step": ("oscillator", {"bad-input.negative-step": "fmi2DoStep(0, -0.25) after initialisation: accepted without complaint"}, {}),
    "silent-refusal": ("oscillator", {"bad-input.negative-step": "fmi2DoStep returned fmi2Error without calling the logger",
                                      "bad-input.step-before-init": "fmi2DoStep returned fmi2Error without calling the logger"},
                       {}),
}


@pytest.mark.parametrize("defect", sorted(DEFECTS))
def test_each_defect_fails_on_its_check_and_changes_no_other_verdict(judged, defect):
    """(validate is FMPy's verdict on the whole description and sees a missing output too.)"""
    shape, failures, follows = DEFECTS[defect]
    broken, good = judged[f"{shape}-{defect}"], judged[shape]
    assert {o.check for o in broken.values() if o.status == "fail"} == set(failures)
    for name, fragment in failures.items():
        assert fragment in broken[name].message, broken[name].message
    expected = {name: follows.get(name, o.status) for name, o in good.items() if name not in failures}
    assert {name: broken[name].status for name in expected} == expected


def test_a_refusal_without_a_message_breaks_the_status_rule_whatever_the_check(judged):
    """step-before-init is our recommendation; an fmi2Error without a log message is FMI 2.0's
    §2.1.3 broken, and the outcome cites that."""
    outcome = judged["oscillator-silent-refusal"]["bad-input.step-before-init"]
    assert (outcome.status, outcome.basis) == ("fail", "fmi")
    assert "§2.1.3" in outcome.source


def test_the_negative_step_defect_in_an_integer_only_fmu(c_fmus):
    outcomes = by_name(run_checks(c_fmus["counter-negative-step"]))
    assert {o.check for o in outcomes.values() if o.status == "fail"} == {"bad-input.negative-step"}


def test_exit_codes_strict_and_json(c_fmus):
    assert checker(c_fmus["oscillator"], "--only", "units-declared").returncode == 0      # a warning
    assert checker(c_fmus["oscillator"], "--only", "units-declared", "--strict").returncode == 1
    assert checker(c_fmus["counter"], "--only", "units-declared", "--strict").returncode == 0
    result = checker(c_fmus["oscillator-wrong-derivative"], "--only", "model-structure",
                     "--only", "units-declared", "--json")
    assert result.returncode == 1
    outcomes = {o["check"]: o for o in json.loads(result.stdout)}
    assert outcomes["model-structure"]["status"] == "fail" and outcomes["model-structure"]["basis"] == "fmi"
    assert outcomes["model-structure"]["source"].startswith("FMI 2.0.5 §2.2.8")
    assert (outcomes["units-declared"]["status"], outcomes["units-declared"]["basis"]) == ("warn", "recommendation")
    line = checker(c_fmus["oscillator-wrong-derivative"], "--only", "model-structure").stdout.splitlines()[0]
    assert line.startswith("FAIL  model-structure") and "FMI §2.2.8" in line


def _not_fmus(tmp_path) -> dict:
    (tmp_path / "random.fmu").write_bytes(bytes(range(256)) * 4)
    (tmp_path / "notes.txt").write_text("not an FMU\n")
    with zipfile.ZipFile(tmp_path / "empty.fmu", "w") as zf:
        zf.writestr("readme.txt", "no model description")
    with zipfile.ZipFile(tmp_path / "fmi3.fmu", "w") as zf:
        zf.writestr("modelDescription.xml", '<fmiModelDescription fmiVersion="3.0" modelName="m"/>')
    with zipfile.ZipFile(tmp_path / "broken.fmu", "w") as zf:
        zf.writestr("modelDescription.xml", "<fmiModelDescription fmiVersion='2.0'")
    (tmp_path / "folder.fmu").mkdir()
    return {"random.fmu": "not a zip archive", "notes.txt": "not a zip archive",
            "empty.fmu": "no modelDescription.xml", "fmi3.fmu": "fmiVersion '3.0'",
            "broken.fmu": "not well-formed XML", "folder.fmu": "a directory", "missing.fmu": "no such file"}


def test_a_file_that_is_not_an_fmu_gets_one_line_and_exit_code_1(tmp_path):
    for name, reason in _not_fmus(tmp_path).items():
        result = checker(tmp_path / name)
        output = (result.stdout + result.stderr).strip().splitlines()
        assert result.returncode == 1, (name, output)
        assert len(output) == 1 and str(tmp_path / name) in output[0] and reason in output[0], output
        assert "Traceback" not in result.stderr


def test_bad_usage_is_exit_code_2(c_fmus, tmp_path):
    fmu = c_fmus["counter"]
    for args, says in (([fmu, "--with", tmp_path / "nope.fmu"], "no such file"),
                       ([fmu, "--set", "gain=2"], "has no variable gain"),
                       ([fmu, "--set", "increment"], "expected NAME=VALUE"),
                       ([fmu, "--step", "-1"], "must be > 0"),
                       ([fmu, "--only", "no-such-check"], "invalid choice")):
        result = checker(*args)
        assert result.returncode == 2 and says in result.stderr, (args, result.stderr)
        assert "Traceback" not in result.stderr


def test_a_wrong_role_reports_mismatches(c_fmus):
    result = checker(c_fmus["oscillator"], "--role", "controller", "--only", "interface", "--only", "sampling",
                     "--only", "role-parameter-range", "--only", "bad-input.nan-input")
    assert result.returncode == 1 and "Traceback" not in result.stderr and "KeyError" not in result.stdout
    lines = {line.split()[1]: line for line in result.stdout.splitlines()[:-1]}
    assert lines["interface"].startswith("FAIL") and "missing" in lines["interface"]
    assert lines["sampling"].startswith("SKIP") and "no Real parameter T" in lines["sampling"]
    assert lines["role-parameter-range"].startswith("SKIP")
    assert not lines["bad-input.nan-input"].startswith(("FAIL", "ERROR"))


def test_an_exception_in_a_static_check_is_a_checker_error(c_fmus, monkeypatch, capsys):
    def broken(fmu, role):
        raise ZeroDivisionError("a bug of the checker")
    monkeypatch.setitem(static.STATIC_CHECKS, "units", broken)
    outcome = by_name(run_checks(c_fmus["counter"], only={"units"}))["units"]
    assert (outcome.status, outcome.message) == ("error", "checker error: ZeroDivisionError: a bug of the checker")
    assert cli.main([str(c_fmus["counter"]), "--only", "units"]) == 2
    assert "ERROR units" in capsys.readouterr().out


def test_an_exception_in_a_host_check_is_a_checker_error(monkeypatch):
    def broken(context):
        return {}["missing"]
    monkeypatch.setitem(HOST_CHECKS, "reset", broken)
    record = _run_one("reset", Context(None, None, None, Log()))
    assert record == {"check": "reset", "status": "error", "message": "checker error: KeyError: 'missing'"}


def test_a_worker_that_cannot_start_is_a_checker_error(c_fmus, monkeypatch):
    monkeypatch.setattr(sys, "executable", "/bin/false")
    outcomes = run_host_checks(c_fmus["counter"], ["reset", "instances"])
    assert [o.status for o in outcomes] == ["error", "error"]
    assert outcomes[0].message == ("checker error: the worker process failed before its first check: "
                                   "the host process exited with code 1")


def test_exit_code_puts_checker_errors_before_failures_and_warnings():
    def outcomes(*statuses):
        return [Outcome(f"c{i}", s, "") for i, s in enumerate(statuses)]
    assert cli.exit_code(outcomes("pass", "skip", "warn")) == 0
    assert cli.exit_code(outcomes("pass", "warn"), strict=True) == 1
    assert cli.exit_code(outcomes("fail", "warn")) == 1
    assert cli.exit_code(outcomes("fail", "error")) == 2


def edited(fmu, tmp_path, old: bytes, new: bytes):
    """A copy of `fmu` whose modelDescription.xml has `old` replaced by `new`."""
    damaged = tmp_path / "damaged.fmu"
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(damaged, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            dst.writestr(item, data.replace(old, new) if item.filename == "modelDescription.xml" else data)
    return damaged


def test_a_description_fmpy_cannot_read_skips_the_host_checks(c_fmus, tmp_path):
    """A derivative index past the last variable: FMPy refuses to read the description, so the
    FMU cannot run; the static checks say why."""
    damaged = edited(c_fmus["oscillator"], tmp_path, b'derivative="3"', b'derivative="42"')
    outcomes = by_name(run_checks(damaged, only={"model-structure", "calling-sequence", "me-states"}))
    assert outcomes["model-structure"].status == "fail"
    assert "der(v): derivative = 42 is no variable (there are 8)" in outcomes["model-structure"].message
    assert outcomes["calling-sequence"].status == "skip" and "FMPy cannot read" in outcomes["calling-sequence"].message
    assert "index 42 which does not exist" in outcomes["calling-sequence"].message


def test_a_description_the_schema_rejects_skips_the_structure_checks(c_fmus, tmp_path):
    damaged = edited(c_fmus["oscillator"], tmp_path, b'<Unknown index="8" dependencies="1 3"/>',
                     b'<Unknown index="x8"/>')
    outcomes = by_name(run_checks(damaged, role="plant", only={"schema", "model-structure", "dependencies",
                                                               "interface"}))
    assert outcomes["schema"].status == "fail" and "'x8' is not a valid value" in outcomes["schema"].message
    for name in ("model-structure", "dependencies", "interface"):
        assert outcomes[name].status == "skip", outcomes[name].line()

