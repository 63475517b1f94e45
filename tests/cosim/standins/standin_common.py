"""Names, units and planar kinematics shared by the stand-in FMUs (bundled in each of them).

Written independently of `cosim.interface` on purpose: the stand-ins are a second reading of
interface.md, so a slip in the master's table shows up as a refused stand-in.
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Variability, Real
from facade import reports_errors  # noqa: F401  (bundled beside this module: see build.py)

N_JOINTS = 2                     # per arm, the paper robot
ARMS = ("arm_R", "arm_L")
MOUNT_OFFSET = 0.25              # m, half the base length: arm R at the front, arm L at the back
LINK_LENGTHS = (0.3, 0.3)        # m

BASE_STATE = (("base.position", "m", "base.velocity", "m/s"),
              ("base.rpy", "rad", "base.angular_velocity", "rad/s"))
INPUT_UNITS = {"base.force": "N", "base.torque": "N.m", "arm_R.tau": "N.m", "arm_L.tau": "N.m"}


def vector(prefix, size=3):
    return [f"{prefix}[{i}]" for i in range(1, size + 1)]


def sensor_names():
    names = []
    for position, _, velocity, _ in BASE_STATE:
        names += vector(position) + vector(velocity)
    for arm in ARMS:
        names += vector(f"{arm}.q", N_JOINTS) + vector(f"{arm}.qd", N_JOINTS)
    return names


def actuator_names():
    return (vector("base.force") + vector("base.torque")
            + sum((vector(f"{arm}.tau", N_JOINTS) for arm in ARMS), []))


def coordinates():
    """(position name, velocity name, input name) of every coordinate: base, then the joints."""
    pairs = []
    for (position, _, velocity, _), force in zip(BASE_STATE, ("base.force", "base.torque")):
        pairs += zip(vector(position), vector(velocity), vector(force))
    for arm in ARMS:
        pairs += zip(vector(f"{arm}.q", N_JOINTS), vector(f"{arm}.qd", N_JOINTS), vector(f"{arm}.tau", N_JOINTS))
    return pairs


def unit_of(name):
    """The unit of any stand-in variable, from its name (prefixes as interface.md)."""
    for prefix in ("init.", "ref.", "error.", "scenario.base."):
        if name.startswith(prefix):
            return unit_of(name[len(prefix):])
    stem = name.split("[")[0]
    table = {"base.position": "m", "base.rpy": "rad", "base.velocity": "m/s",
             "base.angular_velocity": "rad/s", "fluid.current": "m/s", "limit.speed": "m/s",
             "base.mass": "kg", "base.inertia": "kg.m2", "joint.inertia": "kg.m2",
             "hydro.damping": "N.s/m", "T": "s", "scenario.amplitude": "rad",
             "scenario.period": "s", "kp": "1", "kd": "1", "W.sigma_min": "m"}
    table.update(INPUT_UNITS)
    for arm in ARMS:
        table.update({f"{arm}.q": "rad", f"{arm}.qd": "rad/s", f"{arm}.tip.position": "m",
                      f"{arm}.tip.rpy": "rad"})
        table.update({f"{arm}.joint[{i}].position": "m" for i in range(1, N_JOINTS + 1)})
    return table.get(stem, "1")


def _direction(angle):
    # the x axis rotated by `angle` about y: planar motion in the x-z plane
    return math.cos(angle), -math.sin(angle)


def arm_points(arm, base_x, base_z, pitch, q):
    """[(x, z)] of the joints and the end tip of `arm`, and the tip's pitch."""
    side = 1.0 if arm == "arm_R" else -1.0
    dx, dz = _direction(pitch)
    points = [(base_x + side * MOUNT_OFFSET * dx, base_z + side * MOUNT_OFFSET * dz)]
    angle = pitch + (0.0 if side > 0 else math.pi)
    for length, qi in zip(LINK_LENGTHS, q):
        angle += qi
        dx, dz = _direction(angle)
        x, z = points[-1]
        points.append((x + length * dx, z + length * dz))
    return points, angle


def arm_sigma_min(q):
    """Smallest singular value of the planar 2-link arm's position Jacobian."""
    l1, l2 = LINK_LENGTHS
    a1, a12 = q[0], q[0] + q[1]
    jac = ((-l1 * math.sin(a1) - l2 * math.sin(a12), -l2 * math.sin(a12)),
           (l1 * math.cos(a1) + l2 * math.cos(a12), l2 * math.cos(a12)))
    frob = sum(x * x for row in jac for x in row)
    det = jac[0][0] * jac[1][1] - jac[0][1] * jac[1][0]
    return math.sqrt(max(0.0, (frob - math.sqrt(max(0.0, frob * frob - 4 * det * det))) / 2))


def damped_step(x, v, force, mass, damping, drift, h):
    """Exact solution of m·x'' = force − d·(x' − drift) over h."""
    rate = damping / mass
    v_end = drift + force / damping
    decay = math.exp(-rate * h)
    return (x + v_end * h + (v - v_end) * (1 - decay) / rate,
            v_end + (v - v_end) * decay)


def add_controller_signals(slave):
    """The controller role's signals: every measured state in, every generalised force out."""
    for name in sensor_names():
        add_real(slave, name, Fmi2Causality.input, 0.0, "measured state")
    for name in actuator_names():
        add_real(slave, name, Fmi2Causality.output, 0.0, "commanded generalised force")


def add_real(slave, name, causality, start, description):
    """Register the Real `name`, stored in `slave.values` (structured names are no attributes)."""
    slave.values[name] = start
    variability = Fmi2Variability.fixed if causality == Fmi2Causality.parameter else Fmi2Variability.continuous
    slave.register_variable(Real(name, causality=causality, variability=variability, description=description,
                                 getter=lambda: slave.values[name],
                                 setter=lambda value: slave.values.__setitem__(name, value)))
