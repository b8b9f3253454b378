"""A contact plant's environment in a MuJoCo model (issue 44; docs/contact.md), once
for both places that build one: :class:`~manipctl.simulate.mujoco_plant.MujocoPlant`
and the scene that franka-sim serves (:func:`manipctl.hardware.franka_sim.write_fr3_mjcf`).

This module imports only numpy and mujoco, so that franka-sim's own environment (its
MuJoCo, its numpy) runs it from its path: it takes the environment as the plain dict
that ``ContactRobot.as_dict()["environment"]`` holds.

- The environment: a plane geom (unbounded), a box 1 m deep under a bounded plane's
  surface (the prism the compiled contact calls inside), or a box; moved in by the
  sphere's radius, so that the sphere touches where the contact point does.
- The contact point: a sphere of :data:`RADIUS` on the body of the point's joint.
- One contact pair between them, and no other collision of the arm's geoms; elliptic
  friction cones.
- The pair's solref from the stiffness k and damping c (:func:`solref`).
"""

import math

import numpy as np

#: the contact point's sphere (m)
RADIUS = 1e-3
#: the soft constraint's impedance d (solimp's dmin = dmax), small: its regularizer
#: R = (1 - d) / d A^ is then much larger than the contact's inverse inertia A, and the
#: constraint is the spring and damper it is given (:func:`solref`)
IMPEDANCE = 0.01
ENVIRONMENT, POINT = "manipctl_environment", "manipctl_contact_point"


def _half(env) -> list:
    return [math.inf if h == "inf" else float(h) for h in env["half"]]


def solref(env, a_hat: float, d: float = IMPEDANCE) -> list:
    """(solref, solimp) of the pair for the environment ``env`` on a body whose
    translational invweight0 is ``a_hat``. MuJoCo's soft constraint with solref = (-k',
    -b') and a constant impedance d has the reference acceleration a_ref = -(b' / d) v -
    (k' / d) r and the regularizer R = (1 - d) / d A^; at rest its force is -a_ref / R,
    so k' = k (1 - d) A^ and b' = c (1 - d) A^ make it f = k |r| - c v. In motion its
    dynamics are the spring's scaled by R / (A + R)."""
    k, c = float(env["stiffness"]), float(env["damping"])
    return [-k * (1 - d) * a_hat, -c * (1 - d) * a_hat], [d, d, 0.001, 0.5, 2.0]


def _body_of_joint(spec, compiled, joint: int):
    name = compiled.body(int(compiled.jnt_bodyid[joint])).name
    find = getattr(spec, "find_body", None) or spec.body  # MuJoCo 3.2 / 4.x
    return find(name)


def add_environment(spec, env) -> None:
    """Add the environment, the contact point's sphere and their pair to ``spec``
    (module docstring); the pair's solref is set from the compiled model's invweight0
    of the point's body."""
    import mujoco

    first = spec.compile()
    point = np.asarray(env["spec"], dtype=float)
    body = _body_of_joint(spec, first, int(point[0]))
    for g in spec.geoms:  # MuJoCo's own collisions of the arm stay off: the pair is the contact
        g.contype, g.conaffinity = 0, 0
    sphere = body.add_geom()
    sphere.name, sphere.type, sphere.size = POINT, mujoco.mjtGeom.mjGEOM_SPHERE, [RADIUS, 0, 0]
    sphere.pos, sphere.contype, sphere.conaffinity = point[10:13], 0, 0
    sphere.mass, sphere.density = 0.0, 0.0
    R = np.asarray(env["R"], dtype=float)
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, R.ravel())
    o, normal, half = np.asarray(env["origin"], dtype=float), R[:, 2], _half(env)
    geom = spec.worldbody.add_geom()
    geom.name, geom.quat, geom.contype, geom.conaffinity = ENVIRONMENT, quat, 0, 0
    if env["shape"] == "plane" and not all(math.isfinite(h) for h in half):
        geom.type, geom.size, geom.pos = mujoco.mjtGeom.mjGEOM_PLANE, [0, 0, 1], o - RADIUS * normal
    elif env["shape"] == "plane":  # with edges: the prism under it, 1 m deep
        geom.type, geom.size, geom.pos = mujoco.mjtGeom.mjGEOM_BOX, [*half, 1.0], o - (RADIUS + 1.0) * normal
    else:
        geom.type, geom.size, geom.pos = mujoco.mjtGeom.mjGEOM_BOX, [h - RADIUS for h in half], o
    mu = float(env["friction"])
    pair = spec.add_pair()
    pair.geomname1, pair.geomname2, pair.condim = ENVIRONMENT, POINT, 3 if mu > 0 else 1
    pair.friction = [mu, mu, 0.0, 0.0, 0.0]
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    compiled = spec.compile()
    ref, imp = solref(env, float(compiled.body_invweight0[body_id(compiled), 0]))
    pair.solref[:], pair.solimp[:] = ref, imp
    spec.compile()  # MuJoCo 3.2's to_xml writes what was compiled last


def body_id(model) -> int:
    """The body that carries the contact point's sphere in a compiled model."""
    import mujoco

    return int(model.geom_bodyid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, POINT)])


def contact_ids(model) -> tuple[int, int]:
    """(the environment's geom, the point's geom) in a compiled model."""
    import mujoco

    return tuple(int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g)) for g in (ENVIRONMENT, POINT))
