"""Privileged geometry of LIBERO scenes read from the MuJoCo model: an object's world
bounding box over its colliding geoms, and its free joint's place in qpos/qvel."""

from __future__ import annotations

import numpy as np

_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)


def body_aabb(sim_env, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(low (3,), high (3,)) world corners of the box around every colliding geom of
    object ``name`` (LIBERO's object name, e.g. ``akita_black_bowl_1``)."""
    m, d = sim_env.sim.model, sim_env.sim.data
    body = sim_env.obj_body_id[name]
    geoms = [g for g in range(m.ngeom)
             if _in_subtree(m, int(m.geom_bodyid[g]), body) and (m.geom_contype[g] or m.geom_conaffinity[g])]
    if not geoms:
        raise ValueError(f"object {name!r} has no colliding geom")
    pts = []
    for g in geoms:
        centre, half = m.geom_aabb[g][:3], m.geom_aabb[g][3:]
        local = centre + half * _CORNERS
        pts.append(d.geom_xpos[g] + local @ d.geom_xmat[g].reshape(3, 3).T)
    pts = np.concatenate(pts)
    return pts.min(0), pts.max(0)


def _in_subtree(model, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = int(model.body_parentid[body])
    return root == 0


def free_joint(sim_env, name: str) -> tuple[int, int]:
    """(qpos address, qvel address) of object ``name``'s free joint; ValueError if it has none."""
    m = sim_env.sim.model
    body = sim_env.obj_body_id[name]
    j = int(m.body_jntadr[body])
    if j < 0 or int(m.jnt_type[j]) != 0:  # mjJNT_FREE
        raise ValueError(f"object {name!r} has no free joint")
    return int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j])


def surface_height(sim_env, xy: np.ndarray, top: float, ignore: tuple[str, ...] = ()) -> float:
    """World height (m) of the first colliding surface straight below point ``xy`` (2,)
    from height ``top``, skipping the robot's geoms and those of the bodies named in
    ``ignore`` (LIBERO object names); ``-inf`` when nothing is below."""
    import mujoco

    m, d = sim_env.sim.model._model, sim_env.sim.data._data
    skip = {sim_env.obj_body_id[n] for n in ignore}
    pnt, down, gid = np.array([xy[0], xy[1], top], np.float64), np.array([0.0, 0.0, -1.0]), np.zeros(1, np.int32)
    for _ in range(32):
        dist = mujoco.mj_ray(m, d, pnt, down, None, 1, -1, gid)
        if dist < 0:
            return -np.inf
        g, z = int(gid[0]), float(pnt[2] - dist)
        body = int(m.geom_bodyid[g])
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, body) or ""
        robot = name.startswith(("robot", "gripper", "mount"))
        if (m.geom_contype[g] or m.geom_conaffinity[g]) and not robot and not any(_in_subtree(m, body, b) for b in skip):
            return z
        pnt[2] = z - 1e-4
    return -np.inf
