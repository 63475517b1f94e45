"""Robots for the benchmarks: the paper's arms lengthened to n joints, and a MuJoCo model of a
robot file (MJCF written from the same masses, lengths and diameters)."""
from __future__ import annotations

import dataclasses

import uvms


def arm_robot(n: int) -> uvms.RobotDescription:
    """The paper robot with n equal links per arm (cost against the number of joints)."""
    paper = uvms.load_robot("paper")
    arms = tuple(dataclasses.replace(arm, links=(arm.links[-1],) * n, home=(0.3,) * n) for arm in paper.arms)
    return dataclasses.replace(paper, name=f"paper_{n}", arms=arms)


def _cylinder(body, start, mass):
    return (f'<geom type="cylinder" fromto="{start} 0 0 {start + body.length} 0 0" size="{body.diameter / 2}" '
            f'mass="{mass}" fluidshape="ellipsoid"/>')


def mujoco_model(robot: uvms.RobotDescription):
    """The robot in MuJoCo: free base, hinge joints, cylinders with the ellipsoid fluid model
    (added mass, viscous and quadratic drag), water density, RK4 with 5 ms steps."""
    import mujoco

    def chain(links, mount, rpy):
        if not links:
            return ""
        link, rest = links[0], links[1:]
        axis = " ".join(map(str, link.joint_axis))
        euler = " ".join(map(str, rpy))
        pos = " ".join(map(str, mount))
        return (f'<body pos="{pos}" euler="{euler}"><joint type="hinge" axis="{axis}"/>'
                f'{_cylinder(link, 0.0, link.mass)}{chain(rest, (link.length, 0, 0), (0, 0, 0))}</body>')

    base = robot.base
    arms = "".join(chain(arm.links, arm.mount_position, arm.mount_rpy) for arm in robot.arms)
    xml = f"""<mujoco>
  <option timestep="0.005" integrator="RK4" density="1000" viscosity="0.0009" gravity="0 0 -9.81"/>
  <compiler angle="radian"/>
  <worldbody><body><freejoint/>{_cylinder(base, -base.length / 2, base.mass)}{arms}</body></worldbody>
</mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)
