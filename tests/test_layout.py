"""Every law's buffers come from its one declaration (layout.py).

The gains and the scratch space are padded with NaN beyond the declared blocks: a
kernel that read past them would put NaN into u or dz, and one that wrote past its
declared scratch would overwrite the padding. The checker is shown to catch a law
whose declaration is one block too small.
"""

import numpy as np
import pytest
from numba import njit

import manipctl as mc
from manipctl import kernel_types as kt
from manipctl.control.joint_space import PD_LAYOUT, PID_LAYOUT
from manipctl.control.task_space import TASK_PD_LAYOUT
from manipctl.errors import InputError
from manipctl.layout import Block, LawLayout
from manipctl.scenarios import builtin_names, load_scenario
from manipctl.simulate import integrators as ig

PAD = 64


def _extra_controllers():
    arm = mc.TwoLinkArm()
    return [
        ("pid", mc.PID(arm, 10, 2, 5)),
        ("saturated-pid", mc.SaturatedPID(arm, 10, 2, 5)),
        ("pd-desired-gravity", mc.PDDesiredGravity(arm, 10, 5)),
        ("adaptive-gravity-kelly", mc.AdaptiveGravity(arm, 10, 5, 1.0, desired=True)),
        ("desired-regressor", mc.DesiredRegressor(arm, 10, 5, 1.0)),
    ]


def _cases():
    out = []
    for name in builtin_names():
        sc = load_scenario(name)
        out.append((name, sc.controller(), sc))
    for name, ctrl in _extra_controllers():
        out.append((name, ctrl, None))
    return out


CASES = _cases()


def _state(ctrl, sc, seed=0):
    rng = np.random.default_rng(seed)
    model = ctrl.model
    n = model.n
    q = (sc.q0 if sc is not None else np.zeros(n)) + 0.05 * rng.standard_normal(n)
    dq = 0.1 * rng.standard_normal(n)
    sensed = sc.plant if ctrl.measures_pose else model  # the tool's pose is the plant's measurement
    x = sensed.fkine(q)
    dx = sensed.jacobian(q) @ dq
    if sc is not None:
        ref = sc.reference(0.3)
    else:
        ref = np.concatenate([q + 0.1, np.zeros(2 * n)])
    z = np.array(ctrl.z0, dtype=float) * (1 + 0.01 * rng.standard_normal(ctrl.nz))
    return 0.3, q, dq, x, dx, z, ref


@njit
def _law(law, model, t, q, dq, x, dx, z, ref, gains, mp, work, u, dz):
    # one compiled caller for every law: they share one signature (kt.LAW_SIG)
    law(t, q, dq, x, dx, z, ref, gains, model, mp, work, u, dz)


def _call(ctrl, state, gains, work, slots=kt.ALL_SLOTS):
    n = ctrl.model.n
    u, dz = np.empty(n), np.empty(ctrl.nz)
    law = kt.pointer(ctrl.law_kernel, kt.LAW_SIG)
    model = kt.model_pointers(ctrl.model.kernels, slots)
    _law(law, model, *state, gains, ctrl.model.make_data(), work, u, dz)
    return u, dz


def layout_violations(ctrl, state) -> list[str]:
    """What a law does beyond its declared buffers (empty when it keeps to them)."""
    bad = []
    gains = ctrl.gains
    if gains.size != ctrl.layout.gains_size(ctrl.dims):
        bad.append(f"gains has {gains.size} floats, the layout declares {ctrl.layout.gains_size(ctrl.dims)}")
    # the scratch is always padded (a kernel that reshapes past a short buffer cannot
    # raise through a function pointer); the gains once exact, once padded
    works = [np.full(ctrl.work_size + PAD, np.nan) for _ in range(2)]
    exact_u, exact_dz = _call(ctrl, state, gains, works[0])
    u, dz = _call(ctrl, state, np.concatenate([gains, np.full(PAD, np.nan)]), works[1])
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(dz))):
        bad.append("NaN reached u or dz: the kernel reads past its declared blocks")
    if not all(np.all(np.isnan(w[ctrl.work_size :])) for w in works):
        bad.append("the kernel wrote past its declared scratch space")
    if not (np.array_equal(u, exact_u) and np.array_equal(dz, exact_dz)):
        bad.append("padding changed the result")
    return bad


@pytest.mark.parametrize("name,ctrl,sc", CASES, ids=[c[0] for c in CASES])
def test_every_law_keeps_to_its_declaration(name, ctrl, sc):
    state = _state(ctrl, sc)
    u, dz = _call(ctrl, state, ctrl.gains, np.full(ctrl.work_size, np.nan))
    assert np.all(np.isfinite(u)) and np.all(np.isfinite(dz)), "the test state itself is bad"
    assert layout_violations(ctrl, state) == []
    # and its V reads only declared gains too
    if ctrl.lyapunov_kernel is not None and sc is not None:
        truth = ctrl.lyapunov_truth(sc.plant)
        if truth is not None:
            padded = np.concatenate([ctrl.gains, np.full(PAD, np.nan)])
            pp = kt.model_pointers(sc.plant.kernels)
            args = (*state, None, pp, sc.plant.make_data(), np.ascontiguousarray(truth, float))
            v_exact = ctrl.lyapunov_kernel(*args[:7], ctrl.gains, *args[8:])
            v_pad = ctrl.lyapunov_kernel(*args[:7], padded, *args[8:])
            assert np.isfinite(v_exact) and v_pad == v_exact


@pytest.mark.parametrize("name,ctrl,sc", CASES, ids=[c[0] for c in CASES])
def test_every_law_declares_the_model_kernels_it_calls(name, ctrl, sc):
    """A run compiles only the model kernels a law and its V declare (kernel(uses=));
    the other slots hold stand-ins that write NaN. With only the declared slots,
    the law and V give exactly what they give with the whole model."""
    state = _state(ctrl, sc)
    work = [np.full(ctrl.work_size, np.nan) for _ in range(2)]
    plant_slots, model_slots = ctrl.kernel_slots()
    assert model_slots != kt.ALL_SLOTS, "a built-in law declares what it calls"
    full = _call(ctrl, state, ctrl.gains, work[0])
    declared = _call(ctrl, state, ctrl.gains, work[1], model_slots)
    for a, b in zip(full, declared, strict=True):
        assert np.all(np.isfinite(b)) and np.array_equal(a, b)
    if ctrl.lyapunov_kernel is not None and sc is not None:
        truth = ctrl.lyapunov_truth(sc.plant)
        if truth is not None:
            truth = np.ascontiguousarray(truth, float)
            v = [ctrl.lyapunov_kernel(*state, ctrl.gains, kt.model_pointers(sc.plant.kernels, s),
                                      sc.plant.make_data(), truth)
                 for s in (kt.ALL_SLOTS, ig.PLANT_SLOTS | plant_slots)]  # fmt: skip
            assert np.isfinite(v[1]) and v[0] == v[1]


def test_an_undeclared_model_kernel_gives_nan():
    """The check above can fail: PD + gravity with its gravity slot left out."""
    arm = mc.TwoLinkArm()
    ctrl = mc.PDGravity(arm, 10, 5)
    state = (0.0, np.array([0.3, 0.2]), np.array([0.1, -0.1]), arm.fkine([0.3, 0.2]),
             np.zeros(2), np.zeros(0), np.array([1.0, 0.5, 0, 0, 0, 0]))  # fmt: skip
    u, _ = _call(ctrl, state, ctrl.gains, np.zeros(0), kt.slots("inertia"))
    assert np.all(np.isnan(u))
    u, _ = _call(ctrl, state, ctrl.gains, np.zeros(0), kt.slots("gravity"))
    assert np.all(np.isfinite(u))


def test_every_builtin_law_has_a_declaration():
    kinds = {type(c) for _, c, _ in CASES}
    assert len(kinds) >= 14
    for _, ctrl, _ in CASES:
        assert ctrl.layout.gains, f"{type(ctrl).__name__} declares no gains"
        names = [b.name for b in ctrl.layout.gains]
        # the packed values are where the layout says
        blocks = ctrl.layout.unpack(ctrl.gains, ctrl.dims)
        assert set(blocks) == set(names)
    pd = mc.PDGravity(mc.TwoLinkArm(), [10, 20], 5)
    b = PD_LAYOUT.unpack(pd.gains, pd.dims)
    assert np.array_equal(b["Kp"], np.diag([10.0, 20.0])) and np.array_equal(b["Kv"], 5 * np.eye(2))
    pid = mc.SaturatedPID(mc.TwoLinkArm(), 10, 2, 5, saturation="flat", level=0.2)
    b = PID_LAYOUT.unpack(pid.gains, pid.dims)
    assert b["level"] == 0.2 and b["saturation"] == mc.Saturation("flat", 0.2).code


class _ShortScratch(mc.TaskPDGravity):
    """A deliberately wrong declaration: J declared as m floats, the kernel uses m n."""

    layout = LawLayout(gains=TASK_PD_LAYOUT.gains, work=[Block("J", ("m",))])


class _ShortGains(mc.PDGravity):
    """A deliberately wrong declaration: the kernel reads Kv (n n) from a 1-float block
    (the packed Kv is cut short, so the kernel runs into the padding)."""

    layout = LawLayout(gains=[Block("Kp", ("n", "n")), Block("Kv", (1,))])

    def __init__(self, model, Kp, Kv):
        super().__init__(model, Kp, Kv)

    def _pack(self, dims, **blocks):
        blocks["Kv"] = blocks["Kv"][0, 0]
        super()._pack(dims, **blocks)


def test_the_checker_catches_a_short_declaration():
    arm = mc.TwoLinkArm()
    state = (0.0, np.array([0.3, 0.2]), np.array([0.1, -0.1]), arm.fkine([0.3, 0.2]),
             np.zeros(2), np.zeros(0), np.array([1.0, 0.5, 0, 0, 0, 0]))  # fmt: skip
    bad = layout_violations(_ShortScratch(arm, 10, 5), state)
    assert any("wrote past" in b for b in bad), bad
    bad = layout_violations(_ShortGains(arm, 10, 5), state)
    assert any("NaN reached" in b for b in bad), bad
    assert layout_violations(mc.PDGravity(arm, 10, 5), state) == []


def test_pack_checks_shapes_and_kinds():
    lay = LawLayout(gains=[Block("K", ("n", "n")), Block("on", (), "flag"), Block("code", (), "int")])
    g = lay.pack({"n": 2}, K=np.eye(2), on=True, code=3)
    assert g.size == lay.gains_size({"n": 2}) == lay.header_size + 6
    with pytest.raises(InputError, match="^K: expected shape"):
        lay.pack({"n": 2}, K=np.eye(3), on=True, code=3)
    with pytest.raises(InputError, match="^code: expected whole numbers"):
        lay.pack({"n": 2}, K=np.eye(2), on=True, code=1.5)
    with pytest.raises(ValueError, match="kind must be one of"):
        Block("x", (), "bool")


def test_robots_state_their_capabilities():
    from manipctl.robots.visual_arm import Camera, VisualArm

    arm = mc.TwoLinkArm()
    assert arm.has("inverse_kinematics") and arm.has("planar_links") and not arm.has("depth")
    panda = mc.UrdfRobot.from_example("panda")
    assert panda.has("joint_limits") and not panda.has("inverse_kinematics")
    cam = Camera.looking_at((0.2, 0.15, 0.0), 0.55, np.radians(55.0))
    vis = VisualArm(arm, cam)
    assert vis.has("depth") and vis.has("back_project") and not vis.has("planar_links")
    with pytest.raises(InputError, match="^capability: expected one of"):
        arm.has("fly")


def test_no_capability_probes_in_the_source():
    """Robots are asked (robot.has), never probed: no hasattr on a robot in src/."""
    import re
    from pathlib import Path

    src = Path(mc.__file__).parent
    probes = [
        f"{p.relative_to(src)}:{i}"
        for p in src.rglob("*.py")
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if re.search(r"hasattr\((plant|robot|model|arm|jh|self\.model)\b", line)
    ]
    assert probes == []
