"""MJCF of a Galaxea-A1-like arm built from primitives.

Joint frames, limits, efforts and link masses follow Galaxea's published A1 URDF: six
revolute joints about their local z axes,
and a parallel gripper of two mirrored slide joints, 0-30 mm travel each.
The arm is driven by position actuators whose force ranges are the URDF efforts.
"""

from __future__ import annotations

import numpy as np

# (name, parent-frame origin xyz, origin rpy, limit, effort, max vel, child mass)
_JOINTS: tuple[tuple[str, tuple[float, float, float], tuple[float, float, float],
                     tuple[float, float], float, float, float], ...] = (
    ("arm_joint1", (-0.0011147, 0.0, 0.0892), (0.0, 0.0, 3.1416), (-2.8798, 2.8798), 40.0, 20.9, 1.391),
    ("arm_joint2", (0.0, -4e-5, 0.0615), (1.5708, 0.0, 0.0), (0.0, 3.1415), 40.0, 20.9, 1.3),
    ("arm_joint3", (0.34928, 0.02, 0.0), (0.0, 0.0, 1.5708), (-3.3161, 0.0), 27.0, 7.54, 0.818),
    ("arm_joint4", (0.07, -0.00395, -4e-5), (-1.5708, 1.5708, 0.0), (-2.8798, 2.8798), 7.0, 25.1, 0.816),
    ("arm_joint5", (0.0, 0.0, 0.2776), (-1.5708, 0.0, 3.1416), (-1.6581, 1.6581), 7.0, 25.1, 0.801),
    ("arm_joint6", (0.0, -0.1575, -0.00023), (1.5708, 0.0, 0.0), (-2.8798, 2.8798), 7.0, 25.1, 0.465),
)

ARM_JOINT_NAMES: tuple[str, ...] = tuple(j[0] for j in _JOINTS)
ARM_JOINT_LIMITS: np.ndarray = np.array([j[3] for j in _JOINTS], dtype=np.float64)  # (6, 2)
FINGER_TRAVEL: float = 0.03  # metres per finger, the commanded range
# The joint range reaches a little past the open command, so an open finger rests at its
# servo target (the same value after reset and after a release), never on the limit.
FINGER_JOINT_MAX: float = 0.032
FINGER_MASS: float = 0.057
BASE_MASS: float = 1.0


def rpy_to_quat(rpy: tuple[float, float, float]) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed-axis XYZ) to a MuJoCo (w, x, y, z) quaternion."""
    r, p, y = (0.5 * a for a in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ])


def _fmt(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in v)


# Link visual/collision capsules, expressed in each link's own frame: (from, to, radius).
# They connect a link's joint origin to its child's joint origin so the arm looks and
# collides like a chain of limbs.
def _link_capsule(i: int) -> tuple[np.ndarray, np.ndarray, float]:
    nxt = np.array(_JOINTS[i + 1][1]) if i + 1 < len(_JOINTS) else np.zeros(3)
    radius = (0.045, 0.04, 0.035, 0.032, 0.03, 0.03)[i]
    return np.zeros(3), nxt, radius


def _wrist_camera_xyaxes() -> str:
    """Wrist camera axes in the seg6 frame: behind the palm, offset along seg6 x, looking
    along the approach axis (+z) tilted towards the fingertips."""
    look = np.array([-0.45, 0.0, 1.0])
    look /= np.linalg.norm(look)
    up = np.array([1.0, 0.0, 0.0]) - look[0] * look
    up /= np.linalg.norm(up)
    right = np.cross(look, up)
    return _fmt(np.concatenate([right, up]))


def arm_mjcf(base_pos: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> str:
    """The arm as an MJCF ``<body>`` tree, to be placed inside a ``<worldbody>``.

    Sites: ``tcp`` between the fingertips (the grasp point). Cameras: ``wrist``
    (wide-angle, on the last link, looking along the gripper).
    """
    lines = [f'<body name="base_link" pos="{_fmt(base_pos)}">',
             f'  <inertial pos="0 0 0.04" mass="{BASE_MASS}" diaginertia="0.003 0.003 0.003"/>',
             '  <geom name="base_geom" type="cylinder" size="0.06 0.045" pos="0 0 0.045" class="arm"/>']
    closes = ["</body>"]
    for i, (name, xyz, rpy, lim, effort, _vel, mass) in enumerate(_JOINTS):
        seg = f"seg{i + 1}"
        q = rpy_to_quat(rpy)
        a, b, rad = _link_capsule(i)
        length = float(np.linalg.norm(b - a))
        com = 0.5 * (a + b)
        inertia = max(mass * (3 * rad**2 + length**2) / 12.0, 1e-4)
        lines.append(f'<body name="{seg}" pos="{_fmt(xyz)}" quat="{_fmt(q)}">')
        lines.append(f'  <joint name="{name}" axis="0 0 1" range="{_fmt(lim)}" class="arm_joint"/>')
        lines.append(f'  <inertial pos="{_fmt(com)}" mass="{mass}" '
                     f'diaginertia="{inertia:.5g} {inertia:.5g} {max(mass * rad**2 / 2, 1e-4):.5g}"/>')
        if length > 1e-3:
            lines.append(f'  <geom name="{seg}_geom" type="capsule" fromto="{_fmt(a)} {_fmt(b)}" '
                         f'size="{rad}" class="arm"/>')
        else:
            lines.append(f'  <geom name="{seg}_geom" type="sphere" size="{rad}" class="arm"/>')
        closes.append("</body>")
    # Gripper on seg6: its z axis is the approach axis, fingers open along y.
    lines += [
        '<geom name="palm" type="box" size="0.02 0.045 0.015" pos="0 0 0.015" class="arm"/>',
        '<site name="tcp" pos="0 0 0.105" size="0.005" rgba="1 0 1 0.3" group="4"/>',
        f'<camera name="wrist" pos="0.06 0 0.0" xyaxes="{_wrist_camera_xyaxes()}" fovy="100"/>',
        '<body name="finger_left" pos="0 0 0.03">',
        f'  <joint name="finger_left_joint" type="slide" axis="0 1 0" range="0 {FINGER_JOINT_MAX}" class="finger"/>',
        f'  <inertial pos="0 0.006 0.04" mass="{FINGER_MASS}" diaginertia="3e-5 3e-5 1e-5"/>',
        '  <geom name="finger_left_link" type="box" size="0.008 0.004 0.03" pos="0 0.008 0.03" class="arm"/>',
        '  <geom name="finger_left_pad" type="box" size="0.009 0.003 0.016" pos="0 0.003 0.072" class="pad"/>',
        '</body>',
        '<body name="finger_right" pos="0 0 0.03">',
        f'  <joint name="finger_right_joint" type="slide" axis="0 -1 0" range="0 {FINGER_JOINT_MAX}" class="finger"/>',
        f'  <inertial pos="0 -0.006 0.04" mass="{FINGER_MASS}" diaginertia="3e-5 3e-5 1e-5"/>',
        '  <geom name="finger_right_link" type="box" size="0.008 0.004 0.03" pos="0 -0.008 0.03" class="arm"/>',
        '  <geom name="finger_right_pad" type="box" size="0.009 0.003 0.016" pos="0 -0.003 0.072" class="pad"/>',
        '</body>',
    ]
    return "\n".join(lines + closes[::-1])


ARM_DEFAULTS = """
<default class="arm_joint">
  <joint damping="2.0" armature="0.05" frictionloss="0.1"/>
</default>
<default class="finger">
  <joint damping="1.0" armature="0.01"/>
</default>
<default class="arm">
  <geom rgba="0.82 0.82 0.85 1" contype="2" conaffinity="0" group="1" friction="1 0.01 0.001"/>
</default>
<default class="pad">
  <geom rgba="0.15 0.15 0.15 1" contype="2" conaffinity="0" group="1" friction="1.5 0.02 0.002"
        condim="4" solref="0.005 1" solimp="0.95 0.99 0.001"/>
</default>
"""


def arm_actuators_mjcf() -> str:
    """Position actuators: one per arm joint (force-limited to the URDF effort) and one
    per finger, both fingers driven by the same gripper command."""
    kp = (400, 400, 300, 80, 60, 40)
    kv = (40, 40, 30, 6, 4, 3)
    out = []
    for (name, *_rest), p, v in zip(_JOINTS, kp, kv):
        lim, effort = _rest[2], _rest[3]
        out.append(f'<position name="act_{name}" joint="{name}" kp="{p}" kv="{v}" '
                   f'ctrlrange="{_fmt(lim)}" forcerange="{-effort} {effort}"/>')
    for f in ("finger_left", "finger_right"):
        out.append(f'<position name="act_{f}" joint="{f}_joint" kp="600" kv="8" '
                   f'ctrlrange="0 {FINGER_TRAVEL}" forcerange="-15 15"/>')
    return "\n".join(out)
