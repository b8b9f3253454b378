"""Kernels compile on first use, once each (kernel_types.kernel)."""

import importlib
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from numba import types

import manipctl as mc
from manipctl import kernel_types as kt
from manipctl.cli.warmup import KERNEL_MODULES


def _python(code: str, cache_dir, **env) -> subprocess.CompletedProcess:
    """``code`` in a fresh interpreter with NUMBA_CACHE_DIR = cache_dir."""
    full = {**os.environ, "NUMBA_CACHE_DIR": str(cache_dir), **env}
    full.pop("MANIPCTL_QUIET_COMPILE", None)
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=full,
                          capture_output=True, text=True, timeout=600)  # fmt: skip


def test_import_compiles_nothing(tmp_path):
    """``import manipctl`` (and its CLI) writes nothing into an empty cache and
    compiles nothing: numba's compile event never fires."""
    out = _python(
        """
        from numba.core import event
        fired = []
        class L(event.Listener):
            def on_start(self, ev): fired.append(ev.data["dispatcher"].py_func.__name__)
            def on_end(self, ev): pass
        event.register("numba:compile", L())
        import manipctl, manipctl.cli
        print(len(fired), fired[:5])
        """,
        tmp_path,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[0] == "0", out.stdout
    assert list(tmp_path.iterdir()) == []


def test_a_warm_run_leaves_scipy_linalg_unimported():
    """numba's first target refresh asks for ``scipy.linalg.cython_blas``; kernel_types
    loads that extension alone, not the 0.5 s package. BLAS in compiled code still
    works, and a later ``import scipy.linalg`` is the whole package with that module."""
    out = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(
            """
            import sys
            import numpy as np
            from numba import njit
            import manipctl as mc
            arm = mc.TwoLinkArm()
            mc.simulate(arm, mc.PDGravity(arm, 10, 5), mc.Reference.setpoint([0.5, 0.2]),
                        q0=[0, 0], t_final=0.01)
            print("linalg" if "scipy.linalg" in sys.modules else "no-linalg")
            blas = njit(lambda a, b: (a @ b, np.linalg.solve(a, b)))
            y, x = blas(2.0 * np.eye(3), np.ones(3))
            print(float(y.sum()), float(x.sum()))
            import scipy.linalg
            print(scipy.linalg.cython_blas is sys.modules["scipy.linalg.cython_blas"],
                  float(scipy.linalg.solve(2.0 * np.eye(2), np.ones(2)).sum()))
            """)],
        capture_output=True, text=True, timeout=600, env={**os.environ, "MANIPCTL_QUIET_COMPILE": "1"},
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["no-linalg", "6.0", "1.5", "True", "1.0"], out.stdout


@pytest.mark.slow
def test_the_first_run_says_it_compiles(tmp_path):
    """A cold run prints one line naming the law; a second process finds the kernels
    in the cache and prints nothing; the results are the same."""
    code = """
        import manipctl as mc
        arm = mc.TwoLinkArm()
        res = mc.simulate(arm, mc.PDGravity(arm, 10, 5), mc.Reference.setpoint([0.5, 0.2]),
                          q0=[0, 0], t_final=0.05)
        print(repr(float(res.q[-1, 0])))
        """
    cold = _python(code, tmp_path)
    assert cold.returncode == 0, cold.stderr
    notices = [line for line in cold.stderr.splitlines() if "compiling" in line]
    assert len(notices) == 1 and "pd-gravity" in notices[0], cold.stderr
    warm = _python(code, tmp_path)
    assert warm.returncode == 0 and "compiling" not in warm.stderr, warm.stderr
    assert warm.stdout == cold.stdout


def test_every_declared_kernel_compiles_once():
    """Every kernel of every law, robot, reference and integrator compiles (an error
    in a kernel that no other test calls still fails the suite), each for its one
    declared signature; helpers called with literal flags compile once too."""
    for module in (*KERNEL_MODULES, "chain_oracle"):
        importlib.import_module(module)
    seen = []
    count = kt.compile_all(lambda i, total, name: seen.append((i, total)))
    assert count == len(kt.DECLARED) >= 60
    assert seen[-1] == (count, count) and [i for i, _ in seen] == sorted(i for i, _ in seen)
    for disp in kt.DECLARED:
        assert len(disp.overloads) == 1, disp
        assert not disp._can_compile, disp
    # the helpers that take flags: one compilation each, whatever literals the callers pass
    from manipctl.control import joint_space, visual
    from manipctl.robots import chain

    for helper in (chain._forces, chain._motion, chain._rows_by_transpose, joint_space._pid,
                   visual._visual_core):  # fmt: skip
        assert len(helper.overloads) <= 1, helper


def test_a_declared_kernel_refuses_other_types():
    """A declared kernel behaves as @njit(SIG): the declared types only, no new
    specialization from a Python call with other types."""

    @kt.kernel(types.void(kt.vec, kt.vec), cache=False)
    def double(a, out):
        for i in range(a.shape[0]):
            out[i] = 2.0 * a[i]

    out = np.empty(3)
    double(np.arange(3.0), out)
    assert np.array_equal(out, [0.0, 2.0, 4.0])
    with pytest.raises(TypeError):
        double(np.arange(3), np.empty(3, dtype=np.int64))
    assert len(double.overloads) == 1


def test_kernel_slots_come_from_the_declarations():
    arm = mc.TwoLinkArm()
    plant_slots, model_slots = mc.SlotineLi(arm, 5.0, 2.0, 1.0).kernel_slots()
    assert model_slots == kt.slots("regressor_products")
    assert plant_slots == kt.slots("inertia")
    with pytest.raises(ValueError):
        kt.slots("no such kernel")


def test_a_helper_process_fills_the_cache(tmp_path):
    """kernel_types.prepare's helper: manipctl.compile_worker compiles the kernels it
    is given into numba's on-disk cache, where another process finds them without
    compiling."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    done = subprocess.run(
        [sys.executable, "-m", "manipctl.compile_worker", "manipctl.references:trig_reference"],
        env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert any(p.suffix == ".nbc" for p in tmp_path.rglob("*"))
    found = _python(
        """
        from manipctl import kernel_types as kt, references
        print(kt._from_cache(references.trig_reference), references.trig_reference._can_compile)
        """,
        tmp_path,
    )
    assert found.stdout.split() == ["True", "False"], found.stderr
