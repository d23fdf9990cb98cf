"""An upside-down mug built from primitives: a wall of boxes around a circle, a closed
end on top, a handle on one side. Identical for the three mugs; nothing is downloaded.

The actor's origin is the centre of the mug's bounding cylinder, so a mug standing on its
rim on the table has its origin at ``HEIGHT / 2`` (0.04 m, the height MIKASA's mug origin
has). The inner cavity (radius ``INNER_RADIUS``, height ``HEIGHT - BASE``) holds the
0.02 m ball.
"""

from __future__ import annotations

import numpy as np

RADIUS = 0.042      # outer radius (m)
HEIGHT = 0.08       # rim to closed end (m)
WALL = 0.006        # wall thickness (m)
BASE = 0.008        # thickness of the closed end (m)
INNER_RADIUS = RADIUS - WALL
N_SEGMENTS = 16     # boxes around the circle
MUG_COLOR = (0.85, 0.85, 0.82, 1.0)


def _yaw_quat(theta: float) -> list[float]:
    """(w, x, y, z) of a rotation by ``theta`` about +z."""
    return [float(np.cos(theta / 2)), 0.0, 0.0, float(np.sin(theta / 2))]


def mug_builder(scene, name: str):
    """A ManiSkill ``ActorBuilder`` for one mug (call ``build_kinematic(name)`` on it)."""
    import sapien

    builder = scene.create_actor_builder()
    material = sapien.render.RenderMaterial(base_color=list(MUG_COLOR), roughness=0.6)
    mid_r = RADIUS - WALL / 2
    seg_half_len = mid_r * np.tan(np.pi / N_SEGMENTS) + 1e-3   # segments overlap slightly: no gaps
    wall_half = [WALL / 2, seg_half_len, HEIGHT / 2]
    for i in range(N_SEGMENTS):
        theta = 2 * np.pi * i / N_SEGMENTS
        pose = sapien.Pose(p=[mid_r * np.cos(theta), mid_r * np.sin(theta), 0.0], q=_yaw_quat(theta))
        builder.add_box_collision(pose=pose, half_size=wall_half)
        builder.add_box_visual(pose=pose, half_size=wall_half, material=material)
    # closed end on top (the mug is upside down); SAPIEN cylinders run along x: turn to z
    top = sapien.Pose(p=[0.0, 0.0, HEIGHT / 2 - BASE / 2], q=[np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0])
    builder.add_cylinder_collision(pose=top, radius=RADIUS, half_length=BASE / 2)
    builder.add_cylinder_visual(pose=top, radius=RADIUS, half_length=BASE / 2, material=material)
    # handle: two struts and a grip on the +x side
    for z in (HEIGHT * 0.3, -HEIGHT * 0.3):
        strut = sapien.Pose(p=[RADIUS + 0.012, 0.0, z])
        builder.add_box_collision(pose=strut, half_size=[0.012, 0.006, 0.005])
        builder.add_box_visual(pose=strut, half_size=[0.012, 0.006, 0.005], material=material)
    grip = sapien.Pose(p=[RADIUS + 0.021, 0.0, 0.0])
    builder.add_box_collision(pose=grip, half_size=[0.004, 0.006, HEIGHT * 0.3])
    builder.add_box_visual(pose=grip, half_size=[0.004, 0.006, HEIGHT * 0.3], material=material)
    return builder
