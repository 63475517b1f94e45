"""Run a test directory on both backends of uvms (the compiled kernel and the numpy reference).

Import `backend` into a conftest.py: every test there then runs once per backend. The compiled
backend must be available (gcc is part of the set-up): a missing kernel fails, it does not skip.
"""
import pytest

from uvms import kernel


@pytest.fixture(params=("numpy", "compiled"), autouse=True)
def backend(request):
    previous = kernel.set_backend(request.param)
    if request.param == "compiled" and kernel.library() is None:
        pytest.fail(f"the compiled kernel is unavailable: {kernel.unavailable_reason()}")
    yield request.param
    kernel.set_backend(previous)
