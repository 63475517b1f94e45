"""A direct Python closed loop: plant = `uvms.Integrator` over a plant model, controller = the
RAC law over its own nominal model, coupled exactly as the co-simulation master does."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import uvms
from uvms.integrate import Integrator
from uvms.rac import Rac, RacState, rac_step
from uvms.trajectory import scenario_trajectory

def paper_model(**environment) -> uvms.Model:
    return uvms.Model(uvms.load_robot("paper"), uvms.Environment(**environment))


def home_joints(model: uvms.Model) -> np.ndarray:
    """The robot file's home pose: the plant FMU's default initial joint angles."""
    return np.concatenate([arm.home for arm in model.robot.arms])


def initial_state(model: uvms.Model, joints=None) -> np.ndarray:
    y = np.zeros(model.nq + model.nv)
    y[3] = 1.0
    y[7:model.nq] = home_joints(model) if joints is None else joints
    return y


@dataclass
class Run:
    e_x: np.ndarray        # samples × m
    e_nu: np.ndarray
    u: np.ndarray          # samples × nv
    sigma_min: np.ndarray  # samples
    task: uvms.TaskSpace

    def max_error(self, kind):
        """Largest |e_x| over the run among the position (kind "m") or angle ("rad") components."""
        columns = [i for i, unit in enumerate(self.task.units) if unit == kind]
        return float(np.abs(self.e_x[:, columns]).max())

    def rms_error(self, columns):
        return float(np.sqrt(np.mean(self.e_x[:, columns] ** 2)))

    def columns(self, owner_prefix, unit):
        return [i for i, (name, u) in enumerate(zip(self.task.names, self.task.units))
                if name.startswith(owner_prefix) and u == unit]


def simulate(plant: uvms.Model, rac: Rac, scenario: str, seconds: float, *, jacobi: bool = False,
             joints=None, kick=None, duration: float = 10.0, thrusters=None, log=None) -> Run:
    """Run `seconds` of the loop. Gauss–Seidel: u(k) acts on [t_k, t_k + T]; Jacobi: one sample
    later (the plant holds u(k − 1), u(−1) = 0). `kick` = (k, Δq̇2) adds Δq̇2 to the plant's
    velocity just before sample k (a step disturbance). `thrusters` (a ThrusterSet) makes the
    plant's base wrench that of its thrusters; `log(k, y)` sees the plant state after each step."""
    T = rac.T
    steps = int(round(seconds / T))
    integrator = Integrator(plant, method="rk4", max_step=min(T, 0.0025))
    y = initial_state(plant, joints)
    nq = plant.nq
    state = RacState(rac)
    trajectory = scenario_trajectory(rac, state, scenario, y[:nq], duration=duration)
    m = rac.task.m
    e_x, e_nu = np.zeros((steps, m)), np.zeros((steps, m))
    u_log, sigma = np.zeros((steps, plant.nv)), np.zeros(steps)
    held = np.zeros(plant.nv)
    for k in range(steps):
        if kick is not None and k == kick[0]:
            y[nq:] += kick[1]
        u = rac_step(rac, state, y[:nq], y[nq:], trajectory.samples(k))
        e_x[k], e_nu[k], u_log[k], sigma[k] = state.e_x, state.e_nu, u, state.sigma_min
        applied = held if jacobi else u
        if thrusters is None:
            integrator.advance(y, applied, T)
        else:
            thrusters.advance(integrator, y, applied, T)
        if jacobi:
            held[:] = u
        if log is not None:
            log(k, y)
    return Run(e_x, e_nu, u_log, sigma, rac.task)
