"""The FMU compliance suite: static checks of the archive and its modelDescription, and host
checks that run the FMU in FMPy, each in a worker process that may crash without taking the
checker down. `run_checks` runs them all; `python -m cosim.check` is the command line.

Every check has a basis (`BASES`): a rule of the FMI 2.0 standard (cited by section of FMI
2.0.5, the current edition of 2.0), a rule of our interface contract (checked only with a role),
or a robustness recommendation of ours. A check finds the rule met ("pass"), not met, or not
applicable ("skip", with the reason); a rule not met is "fail" where the basis is a rule and
"warn" where it is a recommendation. An exception inside the checker is "error": the checker's
fault, never the FMU's verdict.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from pathlib import Path

ROLES = ("plant", "controller")
STATUSES = ("pass", "fail", "warn", "skip", "error")
FMI = "FMI 2.0.5"


@dataclass(frozen=True)
class Basis:
    kind: str        # "fmi" | "contract" | "recommendation"
    source: str      # where the rule is written, e.g. "FMI 2.0.5 §2.2.8 ModelStructure"

    @property
    def binding(self) -> bool:
        """Whether a breach is a failure (a rule) or a warning (a recommendation)."""
        return self.kind != "recommendation"


def fmi(section: str, title: str) -> Basis:
    return Basis("fmi", f"{FMI} §{section} {title}")


CONTRACT = Basis("contract", "docs/interface.md (with --role)")


def recommended(what: str) -> Basis:
    return Basis("recommendation", what)


# The basis of every check, in the order they run (static first: see static.STATIC_CHECKS and
# host.HOST_CHECKS, which must name the same checks). docs/compliance.md lists the same table.
BASES = {
    "validate": fmi("2.2", "FMI Description Schema, as fmpy validate checks it"),
    "zip-layout": fmi("2.3", "FMU Distribution"),
    "schema": fmi("2.2", "fmi2ModelDescription.xsd"),
    "units": fmi("2.2.7", "unit and displayUnit of Real, defined in UnitDefinitions (§2.2.2)"),
    "units-declared": recommended("every Real declares a unit, every displayUnit is one of its unit's"),
    "model-structure": fmi("2.2.8", "ModelStructure: Outputs, Derivatives, InitialUnknowns"),
    "dependencies": recommended(f"dependencies name only the Knowns {FMI} §2.2.8 defines"),
    "interface": CONTRACT,
    "calling-sequence": fmi("4.2.4", "State Machine of Calling Sequence from Master to Slave"),
    "clean-run": recommended("a run from the start values gives finite outputs and logs no error"),
    "reset": fmi("2.1.6", "fmi2Reset: the same state as after fmi2Instantiate"),
    "instances": fmi("4.3.1", "canBeInstantiatedOnlyOncePerProcess = false: independent instances"),
    "instances-with-partner": fmi("2.1", "functions of different FMUs can be called in any order"),
    "variable-step": recommended("with canHandleVariableCommunicationStepSize, half steps end where whole steps end"),
    "sampling": CONTRACT,
    "state-get-set": fmi("2.1.8", "Getting and Setting the Complete FMU State"),
    "state-serialize": fmi("2.1.8", "Getting and Setting the Complete FMU State (serialisation)"),
    "me-states": fmi("2.2.8", "Derivatives: the states their derivative attributes name, in that order (§3.2.2)"),
    "bad-input.nan-input": recommended("a non-finite input is refused with a message naming it"),
    "bad-input.inf-input": recommended("a non-finite input is refused with a message naming it"),
    "bad-input.nan-parameter": recommended("a non-finite parameter is refused with a message naming it"),
    "bad-input.inf-parameter": recommended("a non-finite parameter is refused with a message naming it"),
    "bad-input.negative-step": fmi("4.2.2", "fmi2DoStep: communicationStepSize > 0; fmi2OK only for a step computed to its end"),
    "bad-input.step-before-init": recommended("a call the state machine does not allow is refused"),
    "bad-input.fixed-parameter-after-init": recommended("a call the state machine does not allow is refused"),
    "bad-input.out-of-range-parameter": recommended("a parameter outside its declared min/max is refused (§2.2.7 suggests fmi2Discard)"),
    "role-parameter-range": CONTRACT,
}
# A refusal that the FMU reports without calling the logger, or after which it cannot be freed
# and run again, breaks this rule whatever the basis of the check that provoked it.
STATUS_RULE = fmi("2.1.3", "Status Returned by Functions")


@dataclass(frozen=True)
class Outcome:
    check: str
    status: str      # one of STATUSES
    message: str
    basis: str = ""  # "fmi" | "contract" | "recommendation"
    source: str = ""

    def line(self) -> str:
        first = self.message.splitlines()[0] if self.message else ""
        return f"{self.status.upper():5} {self.check:37} {self.label():22} {first}"

    def label(self) -> str:
        if self.basis == "fmi":
            return "FMI " + self.source.split(" ")[2]
        return {"contract": "contract", "recommendation": "recommendation"}.get(self.basis, "")

    def as_dict(self) -> dict:
        return asdict(self)


def judged(outcome: Outcome, basis: Basis | None = None) -> Outcome:
    """`outcome` as a check reported it ("fail" meaning only: not met) with its basis attached
    and the verdict the basis gives: a recommendation not met is a warning."""
    if basis is None:
        if outcome.basis:                  # the check cited another rule for this finding
            basis = Basis(outcome.basis, outcome.source)
        else:
            basis = BASES[outcome.check]
    status = outcome.status
    if status == "fail" and not basis.binding:
        status = "warn"
    return replace(outcome, status=status, basis=basis.kind, source=basis.source)


def checker_error(check: str, exc: BaseException) -> Outcome:
    return Outcome(check, "error", f"checker error: {type(exc).__name__}: {exc}")


def unreadable(exc: Exception) -> str:
    """Why FMPy refuses to read a modelDescription, on one line."""
    problems = getattr(exc, "problems", None) or [str(exc)]
    return "FMPy cannot read the modelDescription (" + "; ".join(" ".join(p.split()) for p in problems) + \
        "): the static checks say why"


def run_checks(fmu, role=None, partner=None, parameters=None, step=None, only=None) -> list[Outcome]:
    """Every check of `fmu` (a path), in the order of docs/compliance.md.

    role        "plant" | "controller": also check the interface contract and the role's rules
    partner     a second FMU (e.g. the other role) for the mixed-instances check
    parameters  {name: text} set before initialisation in every host run
    step        communication step of the host runs [s] (default: the DefaultExperiment's)
    only        names of the checks to run (default: all)

    Raises static.NotAnFmu (with a one-line reason) for a file that is no FMI 2.0 FMU.
    """
    from . import static
    from .host import HOST_CHECKS, run_host_checks

    if role is not None and role not in ROLES:
        raise ValueError(f"role {role!r}: choose one of {', '.join(ROLES)}")
    fmu = Path(fmu)
    static.open_fmu(fmu)
    wanted = (lambda name: True) if only is None else (lambda name: name in only)
    from fmpy.model_description import ValidationError

    outcomes = []
    for name, check in static.STATIC_CHECKS.items():
        if wanted(name):
            try:
                outcomes.append(judged(check(fmu, role)))
            except ValidationError as exc:      # a check that reads through FMPy cannot apply
                outcomes.append(judged(Outcome(name, "skip", unreadable(exc))))
            except Exception as exc:            # noqa: BLE001 - the checker's own failure
                outcomes.append(judged(checker_error(name, exc)))
    host = [name for name in HOST_CHECKS if wanted(name)]
    if host:
        outcomes += [judged(o) for o in run_host_checks(fmu, host, role=role, partner=partner,
                                                        parameters=parameters or {}, step=step)]
    return outcomes
