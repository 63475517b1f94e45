"""Fixtures for the sweep tests: the real FMUs and SSP, built once per session in a subprocess,
and study files written next to it."""

import textwrap

import pytest



@pytest.fixture(scope="session")
def system(default_build):
    return default_build / "uvms_rac.ssp"


@pytest.fixture
def write_study(system, tmp_path):
    """write_study(text, name) -> path of a study file on the session's system."""
    def write(text, name="study"):
        path = tmp_path / f"{name}.toml"
        path.write_text(f'system = "{system}"\n' + textwrap.dedent(text))
        return path
    return write


from ..cosim.conftest import standins  # noqa: E402,F401  (the stand-in FMUs, as third-party halves)
