"""Every control test runs on both backends (the compiled kernel and the numpy reference)."""
from tests.backends import backend  # noqa: F401
