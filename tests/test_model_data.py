"""Model and data apart (as Pinocchio's Model and Data): a robot's ``params`` are
read-only, and every loop or thread computes in its own ``robot.make_data()``."""

import threading

import numpy as np
import pytest
from numba import njit

import manipctl as mc
from manipctl import kernel_types as kt


@njit(nogil=True, cache=True)
def _drive(kernel, qs, p, out):
    """M(q) at every row of qs into out, without the GIL: two threads run at once."""
    for i in range(qs.shape[0]):
        kernel(qs[i], p, out[i])


def _robots():
    return {"panda": mc.UrdfRobot.from_example("panda"), "two-link": mc.TwoLinkArm()}


def _in_two_threads(robot, data_for):
    """M over two sets of joint angles, each set in its own thread at the same time,
    with ``data_for(i)`` as that thread's p; and the same computed in one thread."""
    rng = np.random.default_rng(7)
    qs = [np.ascontiguousarray(rng.uniform(-2, 2, (4000, robot.n))) for _ in range(2)]
    inertia = kt.pointer(robot.kernels[kt.INERTIA], kt.Q_P_MAT)
    alone = []
    for q in qs:
        out = np.empty((q.shape[0], robot.n, robot.n))
        _drive(inertia, q, robot.make_data(), out)
        alone.append(out)
    outs = [np.empty_like(a) for a in alone]
    datas = [data_for(0), data_for(1)]
    start = threading.Barrier(2)

    def work(i):
        start.wait()
        for _ in range(5):  # long enough for the two to overlap many times
            _drive(inertia, qs[i], datas[i], outs[i])

    threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return alone, outs


@pytest.mark.parametrize("name", ["panda", "two-link"])
def test_two_threads_on_one_robot_get_the_single_thread_results(name):
    robot = _robots()[name]
    alone, outs = _in_two_threads(robot, lambda i: robot.make_data())
    for a, b in zip(alone, outs, strict=True):
        assert np.array_equal(a, b)


def test_two_threads_sharing_one_buffer_do_not():
    """The control: a robot that computed in its own parameters (one buffer for all
    callers, as before make_data) gives wrong inertia matrices under two threads."""
    robot = _robots()["panda"]
    shared = robot.make_data()
    wrong = 0
    # the race needs the two threads on two cores at once; beside another test worker on
    # a 2-core machine one attempt may run them one after the other (CI saw wrong = 0
    # once), so up to ten attempts, stopping at the first that shows it
    for _ in range(10):
        alone, outs = _in_two_threads(robot, lambda i: shared)
        wrong = sum(int(np.sum(np.any(a != b, axis=(1, 2)))) for a, b in zip(alone, outs, strict=True))
        if wrong:
            break
    assert wrong > 0


@pytest.mark.parametrize("name", ["panda", "two-link", "ur5"])
def test_the_model_is_read_only_and_never_written(name):
    robot = mc.UrdfRobot.from_example("ur5") if name == "ur5" else _robots()[name]
    before = np.array(robot.params)
    assert not robot.params.flags.writeable
    with pytest.raises(ValueError):
        robot.params[0] = 1.0
    q = np.linspace(0.1, 0.7, robot.n)
    for call in (robot.inertia, robot.gravity, robot.fkine, robot.jacobian,
                 lambda q: robot.regressor(q, q, q, q), lambda q: robot.coriolis(q, q)):  # fmt: skip
        call(q)
    assert np.array_equal(robot.params, before)  # the chain's scratch went to thread_data


def test_numpy_methods_from_two_threads_match_one_thread():
    robot = _robots()["panda"]
    rng = np.random.default_rng(3)
    qs = rng.uniform(-2, 2, (2, 300, 7))
    alone = [[robot.jacobian(q) for q in qs[i]] for i in range(2)]
    got = [None, None]

    def work(i):
        got[i] = [robot.jacobian(q) for q in qs[i]]

    threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for i in range(2):
        assert all(np.array_equal(a, b) for a, b in zip(alone[i], got[i], strict=True))


def test_each_thread_has_its_own_data():
    robot = _robots()["panda"]
    mine = robot.thread_data()
    other = []
    t = threading.Thread(target=lambda: other.append(robot.thread_data()))
    t.start()
    t.join()
    assert mine is robot.thread_data() and other[0] is not mine
    assert mine.flags.writeable and mine.shape == robot.params.shape
