import numpy as np
import pytest

import uvms
from uvms.rotations import quaternion_from_rpy

from tests.backends import backend  # noqa: F401  (every physics test runs on both backends)

ROBOTS = ("paper", "dual_6dof")


def random_state(model, rng, speed=0.5):
    q = np.concatenate([rng.normal(size=3) * 0.3, quaternion_from_rpy(rng.normal(size=3) * 0.6),
                        rng.normal(size=model.n_joints)])
    return q, rng.normal(size=model.nv) * speed


def make(robot, **environment):
    model = uvms.Model(uvms.load_robot(robot), uvms.Environment(**environment))
    return model, uvms.Data(model)


@pytest.fixture
def rng():
    return np.random.default_rng(20261212)
