"""What ``manipctl view`` draws, computed from a saved run alone: the arm's bodies and
their poses over time, the tip's actual and desired paths, the target, the pose laws'
frames, the camera and its image plane, and the plots.

Nothing here compiles or simulates. The robot is rebuilt from the run's
``metrics.json`` (``info.plant``): a URDF arm by its ``example`` key (``panda``,
``ur5``, ``fr3``), never by the absolute ``source`` path a run may carry from the venv
that wrote it, with ``package://`` resolved against example-robot-data's share
folder; Pinocchio reads the URDF and gives every body's pose (a URDF without visual
meshes, as the FR3 shipped here, is drawn as cylinders between its joints); the
chapter's planar arm (and the visual scenarios' arm) is drawn from its link lengths.

Poses are ``(K, 7)`` arrays: position (m) then the unit quaternion ``wxyz``, one row
per drawn frame; ``K`` is at most :data:`FRAMES_MAX`, evenly over the run.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError

#: the most frames a view holds (evenly over the run, the last sample kept)
FRAMES_MAX = 400

#: the colour of a body without one of its own (RGB)
BODY_COLOR = (90, 150, 220)


@dataclass
class Body:
    """One drawn rigid piece: ``vertices (V, 3)`` m in its own frame, ``faces (F, 3)``,
    ``color`` RGB, ``poses (K, 7)`` its frame in the world at each view frame."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    color: tuple
    poses: np.ndarray


@dataclass
class Series:
    """One linked plot: ``data (K, s)`` against the view's ``t (K,)``, ``labels`` one per
    column, ``unit`` the y axis's, ``log`` for a log-scaled axis."""

    title: str
    unit: str
    labels: list
    data: np.ndarray
    log: bool = False

    def limits(self) -> tuple[float, float]:
        """An explicit y range (uPlot blanks a chart with NaN gaps on auto-ranged
        scales): the finite data's, padded by 5 %, positive on a log axis."""
        d = self.data[np.isfinite(self.data)]
        if self.log:
            d = d[d > 0]
            if d.size == 0:
                return 1e-12, 1.0
            lo, hi = float(d.min()), float(d.max())
            return lo / 1.5, hi * 1.5 if hi > lo else lo * 10
        if d.size == 0:
            return -1.0, 1.0
        lo, hi = float(d.min()), float(d.max())
        pad = 0.05 * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.05
        return lo - pad, hi + pad


@dataclass
class Scene:
    """A run ready to draw.

    t : (K,) s, the view's frames; index : (K,) the run's sample at each frame
    robot : a short description ("panda (7 joints)"); n_joints : int
    key : what identifies the robot (two runs are ghosts of each other only when equal)
    bodies : the arm's pieces with their poses
    tip, tip_desired : (K, 3) m, the tip's path and its reference (tip_desired None
        where the reference is not a place in space, as an image-plane one)
    target : (3,) m or None, the task-space target (the reference's last point)
    frames : name -> (K, 7), the pose laws' tool frame and its target frame
    camera : dict or None, the visual scenarios' camera ``position (3,)``, ``wxyz (4,)``,
        ``fov`` (rad), ``aspect`` and the image plane: ``corners (5, 3)`` its border,
        ``path (K, 3)`` and ``desired (K, 3)`` the feature's image and its reference
        drawn on the plane
    series : the linked plots
    """

    name: str
    t: np.ndarray
    index: np.ndarray
    robot: str
    n_joints: int
    key: tuple
    bodies: list
    tip: np.ndarray
    tip_desired: np.ndarray | None = None
    target: np.ndarray | None = None
    frames: dict = field(default_factory=dict)
    camera: dict | None = None
    series: list = field(default_factory=list)

    def frame_at(self, time: float) -> int:
        """The view frame nearest to ``time`` s (clipped to the run)."""
        k = int(np.searchsorted(self.t, time))
        if k <= 0:
            return 0
        if k >= self.t.size:
            return self.t.size - 1
        return k if self.t[k] - time < time - self.t[k - 1] else k - 1


# -- rotations and poses -------------------------------------------------------------
def wxyz_of(R: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions w, x, y, z of rotation matrices ``R (..., 3, 3)``."""
    from scipy.spatial.transform import Rotation

    xyzw = Rotation.from_matrix(np.asarray(R).reshape(-1, 3, 3)).as_quat()
    return xyzw[:, [3, 0, 1, 2]].reshape(*np.shape(R)[:-2], 4)


def _pose_rows(p: np.ndarray, R: np.ndarray) -> np.ndarray:
    return np.hstack([np.asarray(p).reshape(-1, 3), wxyz_of(R).reshape(-1, 4)])


def _rotvec_poses(pose: np.ndarray) -> np.ndarray:
    """(K, 7) from a pose law's records ``[p, r]`` (K, 6), r a rotation vector."""
    from scipy.spatial.transform import Rotation

    xyzw = Rotation.from_rotvec(pose[:, 3:6]).as_quat()
    return np.hstack([pose[:, :3], xyzw[:, [3, 0, 1, 2]]])


# -- primitives ----------------------------------------------------------------------
def cylinder(a, b, radius: float, sections: int = 14) -> tuple[np.ndarray, np.ndarray]:
    """A closed cylinder from ``a`` to ``b`` (m): ``vertices (2s + 2, 3)``, ``faces``."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    axis = b - a
    length = float(np.linalg.norm(axis))
    z = axis / length if length > 1e-9 else np.array([0.0, 0.0, 1.0])
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    ang = np.linspace(0.0, 2 * np.pi, sections, endpoint=False)
    ring = radius * (np.cos(ang)[:, None] * x + np.sin(ang)[:, None] * y)
    verts = np.vstack([a + ring, b + ring, a, b])
    s = sections
    faces = []
    for i in range(s):
        j = (i + 1) % s
        faces += [(i, j, s + j), (i, s + j, s + i), (2 * s, j, i), (2 * s + 1, s + i, s + j)]
    return verts.astype(np.float32), np.asarray(faces, dtype=np.uint32)


def sphere(center, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """An icosphere (two subdivisions) at ``center``: ``vertices``, ``faces``."""
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=2, radius=radius)
    return (m.vertices + np.asarray(center, float)).astype(np.float32), m.faces.astype(np.uint32)


def _joined(parts) -> tuple[np.ndarray, np.ndarray]:
    verts, faces, base = [], [], 0
    for v, f in parts:
        verts.append(v)
        faces.append(f + base)
        base += len(v)
    return np.vstack(verts).astype(np.float32), np.vstack(faces).astype(np.uint32)


# -- frames of the view --------------------------------------------------------------
def frame_indices(t: np.ndarray, most: int = FRAMES_MAX) -> np.ndarray:
    """Every k-th sample (k = ceil(N / most)) and the last one."""
    N = t.size
    if N <= most:
        return np.arange(N)
    return np.unique(np.concatenate([np.arange(0, N, -(-N // most)), [N - 1]]))


@dataclass
class Drawing:
    """A robot ready to draw at any q: ``shapes`` (name, vertices (V, 3), faces (F, 3),
    colour) fixed in their frames, and ``poses(q) -> (B, 7)`` those frames in the world,
    ``tip(q) -> (3,)`` the tip. ``robot`` describes it ("panda (7 joints)"), ``key``
    identifies it (runs with equal keys are ghosts of each other)."""

    robot: str
    n_joints: int
    key: tuple
    shapes: list
    poses: object
    tip: object

    def bodies(self, q: np.ndarray) -> tuple[list, np.ndarray]:
        """The :class:`Body` list along ``q (K, n)`` and the tip's path ``(K, 3)``."""
        P = np.stack([self.poses(qk) for qk in q], axis=1)  # (B, K, 7)
        tips = np.array([self.tip(qk) for qk in q]).reshape(len(q), 3)
        return [Body(nm, v, f, c, P[b]) for b, (nm, v, f, c) in enumerate(self.shapes)], tips


def drawing_of(plant: dict, name: str = "?") -> Drawing:
    """The :class:`Drawing` of a run's ``info.plant`` (module docstring)."""
    if not isinstance(plant, dict):
        raise InputError(f"view: run {name!r} has no info.plant in its metrics.json: its robot cannot be rebuilt")
    kind = plant.get("robot")
    if kind == "urdf":
        return _urdf_drawing(plant, name)
    if kind == "planar arm + camera" or ("l1" in plant and "l2" in plant):
        return _planar_drawing(plant, name)
    raise InputError(f"view: run {name!r}: info.plant.robot {kind!r} cannot be rebuilt "
                     "(expected a URDF example or the chapter's planar arm)")  # fmt: skip


def scene_of(res, frames_max: int = FRAMES_MAX) -> Scene:
    """The :class:`Scene` of a saved (or in-memory) run ``res`` (a SimResult): its robot
    from ``info.plant``, or for a run made in Python from the plant it carries."""
    name = res.name or "?"
    plant = (res.info or {}).get("plant")
    if not isinstance(plant, dict) and res.plant is not None:  # a run made in Python: its plant
        as_dict = getattr(type(res.plant), "as_dict", None)
        plant = as_dict(res.plant) if as_dict is not None else None
    drawing = drawing_of(plant, name)
    if res.q.shape[1] != drawing.n_joints:
        raise InputError(f"view: run {name!r}: its robot, {drawing.robot}, does not have the {res.q.shape[1]} "
                         "joints of its q: its robot cannot be rebuilt")  # fmt: skip
    idx = frame_indices(np.asarray(res.t), frames_max)
    bodies, tip = drawing.bodies(np.asarray(res.q)[idx])
    scene = Scene(name=res.name, t=np.asarray(res.t)[idx], index=idx, robot=drawing.robot,
                  n_joints=drawing.n_joints, key=drawing.key, bodies=bodies, tip=tip)  # fmt: skip
    pos_d = np.asarray(res.pos_d)[idx]
    camera = plant.get("camera")
    if isinstance(camera, dict):  # a visual scenario: the reference is in the image
        scene.camera = _camera(camera, res, idx)
    elif res.space == "joint":
        scene.tip_desired = np.array([drawing.tip(qd) for qd in pos_d])
        if np.ptp(pos_d, axis=0).max() == 0:  # a set-point: where the tip is to end
            scene.target = scene.tip_desired[-1]
    elif res.space == "pose":
        scene.tip_desired, scene.target = pos_d[:, :3], pos_d[-1, :3]
        scene.frames["target frame"] = _rotvec_poses(pos_d)
        if "pose" in res.extra:  # the law's frame (the tool), not the robot's tip
            scene.frames["tool frame"] = _rotvec_poses(np.asarray(res.extra["pose"])[idx])
            scene.tip = np.asarray(res.extra["pose"])[idx, :3]
    else:  # a task-space place: planar (2) or in space (3)
        scene.tip_desired = np.column_stack([pos_d[:, :3], np.zeros((len(idx), 3 - min(pos_d.shape[1], 3)))])
        scene.target = scene.tip_desired[-1]
    scene.series = series_of(res, idx)
    return scene


def _planar_drawing(plant, name) -> Drawing:
    lengths = []
    for k in range(1, 10):
        if f"l{k}" not in plant:
            break
        lengths.append(float(plant[f"l{k}"]))
    n = len(lengths)
    if n < 2:
        raise InputError(f"view: run {name!r}: info.plant has {n} link lengths: its robot cannot be rebuilt")
    L = np.asarray(lengths)
    r = 0.012
    shapes = [("base", *_joined([cylinder([0, 0, -0.03], [0, 0, 0], 2.5 * r)]), (120, 120, 120))]
    for i, length in enumerate(lengths):  # link i in its own frame: from its joint along x
        shapes.append((f"link{i + 1}", *_joined([cylinder([0, 0, 0], [length, 0, 0], r), sphere([0, 0, 0], 1.6 * r)]),
                       BODY_COLOR))  # fmt: skip

    def joints(q):
        sig = np.cumsum(q)
        pts = np.zeros((n + 1, 3))
        pts[1:, 0], pts[1:, 1] = np.cumsum(L * np.cos(sig)), np.cumsum(L * np.sin(sig))
        return sig, pts

    def poses(q):
        sig, pts = joints(np.asarray(q, float))
        out = np.zeros((n + 1, 7))
        out[0, 3] = 1.0
        out[1:, :3] = pts[:-1]
        out[1:, 3], out[1:, 6] = np.cos(sig / 2), np.sin(sig / 2)  # a turn about z
        return out

    label = "planar arm + camera" if isinstance(plant.get("camera"), dict) else "planar arm"
    return Drawing(robot=f"{label} ({n} joints)", n_joints=n, key=("planar", tuple(lengths)), shapes=shapes,
                   poses=poses, tip=lambda q: joints(np.asarray(q, float))[1][-1])  # fmt: skip


def _camera(cam: dict, res, idx) -> dict:
    """The camera (p_cam = R p + t) and its image plane, drawn 0.12 m in front of it."""
    try:
        R = np.asarray(cam["R"], float).reshape(3, 3)
        t = np.asarray(cam["t"], float).reshape(3)
        f, u0, v0 = float(cam["f"]), float(cam["u0"]), float(cam["v0"])
    except (KeyError, TypeError, ValueError):
        raise InputError("view: info.plant.camera: expected f, u0, v0, R (3 x 3) and t (3,)") from None
    centre = -R.T @ t
    depth = 0.12
    width, height = 2 * u0, 2 * v0

    def on_plane(uv):  # pixels -> the plane's points in the world
        uv = np.asarray(uv, float).reshape(-1, 2)
        pc = np.column_stack([(uv[:, 0] - u0) / f * depth, (uv[:, 1] - v0) / f * depth, np.full(len(uv), depth)])
        return pc @ R + centre  # R^T p_c + C, row-wise

    corners = on_plane([[0, 0], [width, 0], [width, height], [0, height], [0, 0]])
    return {
        "position": centre, "wxyz": wxyz_of(R.T), "fov": float(2 * np.arctan(height / 2 / f)),
        "aspect": width / height, "corners": corners, "path": on_plane(np.asarray(res.x)[idx, :2]),
        "desired": on_plane(np.asarray(res.pos_d)[idx, :2]),
    }  # fmt: skip


def _urdf_drawing(plant, name) -> Drawing:
    import pinocchio as pin

    from ..robots.urdf.examples import EXAMPLES, example_path, example_robot_data_dir

    example = plant.get("example")
    if example in EXAMPLES:
        path = example_path(EXAMPLES[example][0])
    elif isinstance(plant.get("source"), str) and Path(plant["source"]).is_file():
        path = Path(plant["source"])
    else:
        raise InputError(f"view: run {name!r}: info.plant names no example robot "
                         f"(got {example!r}) and its URDF {plant.get('source')!r} is not on this machine: "
                         "its robot cannot be rebuilt")  # fmt: skip
    try:
        share = [str(example_robot_data_dir().parent.parent)]
    except InputError:
        share = []
    try:
        full = pin.buildModelFromUrdf(str(path))
        geom = pin.buildGeomFromUrdf(full, str(path), pin.GeometryType.VISUAL, package_dirs=share)
    except (ValueError, RuntimeError) as exc:
        raise InputError(f"view: run {name!r}: {path.name} cannot be read: {exc}") from None
    lock = [full.getJointId(j) for j in plant.get("lock") or [] if full.existJointName(j)]
    model, geom = pin.buildReducedModel(full, geom, lock, pin.neutral(full)) if lock else (full, geom)
    data, gdata = model.createData(), pin.GeometryData(geom)
    tip_name = plant.get("tip")
    tip_id = model.getFrameId(tip_name) if tip_name and model.existFrame(tip_name) else None
    meshes = [g for g in geom.geometryObjects if g.meshPath and Path(g.meshPath).is_file()]
    if meshes:  # one shape per mesh and colour, each in its geometry's frame
        shapes, owner = _mesh_shapes(meshes)
        gids = [geom.getGeometryId(meshes[b].name) for b in owner]

        def poses(q):
            pin.forwardKinematics(model, data, np.asarray(q, float))
            pin.updateGeometryPlacements(model, data, geom, gdata)
            return np.array([_pose_rows(gdata.oMg[g].translation, gdata.oMg[g].rotation)[0] for g in gids])
    else:  # cylinders in the joints' frames
        shapes, joints = _skeleton_shapes(model, tip_id)

        def poses(q):
            pin.forwardKinematics(model, data, np.asarray(q, float))
            return np.array([_pose_rows(data.oMi[j].translation, data.oMi[j].rotation)[0] for j in joints])

    def tip(q):
        pin.framesForwardKinematics(model, data, np.asarray(q, float))
        return (data.oMf[tip_id] if tip_id is not None else data.oMi[model.njoints - 1]).translation.copy()

    label = example if example in EXAMPLES else path.stem
    n = model.nq
    return Drawing(robot=f"{label} ({n} joints)", n_joints=n, key=("urdf", label, n), shapes=shapes,
                   poses=poses, tip=tip)  # fmt: skip


def _mesh_shapes(meshes) -> tuple[list, list]:
    """One shape per mesh and colour (a COLLADA file holds parts of several colours),
    and the mesh each shape belongs to."""
    import trimesh

    shapes, owner = [], []
    for b, g in enumerate(meshes):
        loaded = trimesh.load(g.meshPath)
        parts = loaded.dump() if isinstance(loaded, trimesh.Scene) else [loaded]
        by_color: dict = {}
        for m in parts:
            try:
                color = tuple(int(c) for c in np.ravel(m.visual.material.main_color)[:3])
            except (AttributeError, TypeError, ValueError):  # no material: the default colour
                color = BODY_COLOR
            by_color.setdefault(color if len(color) == 3 else BODY_COLOR, []).append(m)
        for c, (color, group) in enumerate(by_color.items()):
            m = trimesh.util.concatenate(group) if len(group) > 1 else group[0]
            m.merge_vertices(merge_tex=True, merge_norm=True)
            verts = (np.asarray(m.vertices) * np.asarray(g.meshScale)).astype(np.float32)
            shapes.append((f"{g.name}_{c}", verts, np.asarray(m.faces, dtype=np.uint32), color))
            owner.append(b)
    return shapes, owner


def _skeleton_shapes(model, tip_id) -> tuple[list, list]:
    """A URDF without meshes: a cylinder from each joint to its child joints (and to the
    tip frame), in the parent joint's frame, with a sphere at the joint; and the joint
    each shape belongs to."""
    r = 0.035
    children = {j: [] for j in range(model.njoints)}
    for j in range(1, model.njoints):
        children[model.parents[j]].append(model.jointPlacements[j].translation)
    if tip_id is not None:
        fr = model.frames[tip_id]
        children[fr.parentJoint].append(fr.placement.translation)
    shapes, joints = [], []
    for j in range(model.njoints):
        parts = [cylinder([0, 0, 0], c, r if j else 1.6 * r) for c in children[j] if np.linalg.norm(c) > 1e-6]
        if j:
            parts.append(sphere([0, 0, 0], 1.25 * r))
        if not parts:
            continue
        shapes.append((model.names[j], *_joined(parts), (120, 120, 120) if j == 0 else BODY_COLOR))
        joints.append(j)
    return shapes, joints


# -- the plots -----------------------------------------------------------------------
def series_of(res, idx) -> list:
    """The linked plots, from the arrays the PNG figures draw (:mod:`manipctl.viz.plots`):
    the error (joint, task or pose), the torques, V, and every adaptive estimate with
    true values as its relative error."""
    from .plots import error_series, parameter_relative_error

    out = [Series(title, unit, labels, np.asarray(data)[idx]) for title, unit, labels, data in error_series(res)]
    out.append(Series("torques", "N m", [f"u{i + 1}" for i in range(res.u.shape[1])], np.asarray(res.u)[idx]))
    if res.V is not None:
        V = np.asarray(res.V)[idx]
        out.append(Series("Lyapunov function V", "", ["V"], V[:, None], log=bool(np.all(V[np.isfinite(V)] > 0))))
    for name in res.states:
        true = res.metrics.get(f"{name}_true")
        if true is None:
            continue
        rel = parameter_relative_error(res.states[name], true)[idx]
        worst = np.maximum(rel.max(axis=1), 1e-16)[:, None]
        out.append(Series(f"relative error of {name}", "", ["max"], worst, log=True))
    return out
