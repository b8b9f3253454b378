"""Work-precision (issue 28): wall time against the error from a tight reference,
over a range of tolerances, for manipctl's methods, SciPy's and Drake's.

Tasks (the Panda of example-robot-data, fingers locked, 5 s from the ready pose;
the same definitions as benchmarks/drake_peer.py, which runs Drake's side):

- ``pd``: PD plus gravity to q0 + 0.2 rad, Kp = 100, Kd = 20, continuous.
- ``ct``: computed torque tracking, Kp = 100, Kd = 20 (manipctl: a plain-Python law
  compiled with ``compile=True``, calling ``model.inverse_dynamics``; Drake: its C++
  InverseDynamicsController).
- ``sl``: Slotine-Li tracking (manipctl: the adaptive law, L = 1e-12; Drake: a Python
  LeafSystem, the same torque with its bias term).
- ``pd1k``: PD plus gravity at 1 kHz. manipctl ``mode="zoh"``: Kd = 10 with the
  torque held (RK4 or symplectic Euler sub-steps, the latter Drake's own step), Kd = 20
  with ``plant_scheme="implicit"`` or ``"semi-implicit"``; Drake's
  discrete plant (1 ms): Kd = 10 explicit (a PidController sampled by the plant's
  step), Kd = 20 as the actuators' implicit PD gains. The error is against each
  tool's continuous loop with the same gains.
- ``adaptive-tracking``: the chapter's scenario (Figs. 14-17), manipctl (``mc.simulate``, the
  scenario's plant, law and reference built once, as SciPy's right-hand side is) against
  SciPy's RK45, LSODA, BDF and Radau with a NumPy right-hand side (benchmarks/run.py).

The error of a run is max |q - q_ref| (rad) over the 0.01 s grid, q_ref the same
tool's run at its tightest setting (manipctl: rtol = atol = 1e-12; Drake: accuracy
1e-10, RK5, or RK3 on the PD task where RK5 stops with NaN torques), so each tool
is measured on its own system; SciPy's right-hand side is the same equations as
manipctl's two-link arm in NumPy (benchmarks/run.py checks that they agree), so its
reference is manipctl's. At each point of a peer, the ratio is the peer's time over
the fastest manipctl run at least as accurate (error no larger, to ``SAME_ERROR``);
the tables give the smallest such ratio per method. Each point is the best of
``REPEAT`` rounds, and the two sides alternate round by round (a round: every point
of one side once), so both are sampled across the same minutes: this VM's speed
drifts by up to 1.5x from one minute to the next, and best-of-3 runs in a row did
not average that out.

Drake runs in its own virtual environment, ``make bench-peers`` (build/drake-venv),
one process per task and round, right after manipctl's round of that task (its
reference runs in the first); without it the Drake columns are left out, and the
report says so. Writes
results/bench/work_precision.png and results/bench/work_precision.md.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import manipctl as mc
from manipctl.robots.urdf import UrdfRobot

ROOT = Path(__file__).resolve().parents[1]
DRAKE_PY = ROOT / "build" / "drake-venv" / "bin" / "python"
OUT = ROOT / "results" / "bench"
Q0 = np.array([0, -0.785, 0, -2.356, 0, 1.571, 0.785])
T_FINAL, DT = 5.0, 0.01
TOLS = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-10)
#: manipctl's tolerances: quarter decades from 1e-3, the loosest the peers are run at,
#: to 1e-10. The ratio takes the fastest manipctl run at least as accurate as the
#: peer's point, so it measures manipctl's cost at the peer's error only as finely as
#: this grid: between two points of a half-decade grid an order-5 method's cost
#: changes by 10^(1/10) = 1.26x, of a quarter-decade one by 1.12x. (LSODA at 1e-4 is
#: some ten times less accurate than manipctl at 1e-4: its like is a looser run.)
OUR_TOLS = tuple(float(f"{10.0 ** (-3 - k / 4):.3g}") for k in range(29))
#: "at least as accurate": an error no larger than the peer's by more than this share
#: of it. Each tool's error is measured against its own reference, and the two
#: references differ (on pd1k by 1.4e-11 rad, 1e-8 of the errors compared there): two
#: errors closer than that are the same error (manipctl's euler scheme and Drake's
#: discrete plant are one step: their trajectories agree to 4e-16 rad)
SAME_ERROR = 1e-6
DRAKE_ACC = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7)
DRAKE_METHODS = ("runge_kutta3", "runge_kutta5", "implicit_euler", "radau3")
SCIPY_METHODS = ("RK45", "LSODA", "BDF", "Radau")
#: Drake's reference runs (accuracy 1e-10): RK5 on the PD task stops with NaN torques
#: (its first steps blow up), so that one is RK3
REF_METHOD = {"pd": "runge_kutta3", "ct": "runge_kutta5", "sl": "runge_kutta5"}
#: every point is the best wall time of this many rounds, on all sides, the sides
#: alternating round by round (this VM's timings drift by up to 1.5x between minutes,
#: in slow phases that last a round or more: the best of a few rounds is the stable part)
REPEAT = 5


def _best(fn, repeat):
    """(the smallest wall time of ``repeat`` calls, the last result)."""
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def panda_tasks():
    """name -> (controller, reference, kw) for manipctl's continuous Panda tasks."""
    panda = UrdfRobot.from_example("panda")

    def computed_torque(t, q, dq, ref, model, z):
        a = ref[2] - 100.0 * (q - ref[0]) - 20.0 * (dq - ref[1])
        return model.inverse_dynamics(q, dq, a), np.zeros(0)

    Ks = 100 * np.diag(panda.inertia(Q0))
    sl_ref = mc.Reference(Q0, terms=[(0.3 * np.ones(7), np.linspace(0.8, 1.6, 7), np.zeros(7))])
    ct_ref = mc.Reference(Q0, terms=[(0.1 * np.ones(7), np.linspace(0.8, 1.4, 7), np.zeros(7))])
    return panda, {
        "pd": (mc.PDGravity(panda, Kp=100.0, Kv=20.0), mc.Reference.setpoint(Q0 + 0.2)),
        "ct": (mc.PythonController(computed_torque, panda, compile=True), ct_ref),
        "sl": (mc.SlotineLi(panda, Ks=Ks, lam=5, L=1e-12, theta_hat0=panda.dynamic_params), sl_ref),
    }


def _err(q, q_ref) -> float:
    return float(np.abs(np.asarray(q) - q_ref).max())


#: manipctl's continuous methods: the label and the mode
MODES = (("manipctl DP5(4)", "adaptive"), ("manipctl auto", "auto"), ("manipctl stiff", "stiff"))


def _sweep(run, q_ref, settings, repeat) -> list:
    """[(error, time, label)] of ``run(setting)`` over ``settings``."""
    pts = []
    for label, setting in settings:
        t, r = _best(lambda setting=setting: run(setting), repeat)
        pts.append((_err(r.q, q_ref) if r.status == "ok" else np.inf, t, label))
    return pts


#: the Panda tasks, in the order they are measured
PANDA_TASKS = ("pd", "ct", "sl", "pd1k")


def manipctl_curves(repeat: int, only=PANDA_TASKS, built=None, refs=None) -> dict:
    """task -> {method: [(error, time, setting), ...]} for manipctl, for the tasks
    in ``only``; ``built``: what :func:`panda_tasks` returns (default: built here);
    ``refs``: a dict that keeps the tight reference runs between calls."""
    panda, tasks = built or panda_tasks()
    refs = {} if refs is None else refs
    curves = {}
    kw = dict(q0=Q0, t_final=T_FINAL, dt_out=DT)
    tols = [(f"rtol {tol:g}", tol) for tol in OUR_TOLS]

    def tight_run(key, ctl, ref):
        if key not in refs:
            refs[key] = mc.simulate(panda, ctl, ref, rtol=1e-12, atol=1e-12, **kw)
        return refs[key]

    for name, (ctl, ref) in tasks.items():
        if name not in only:
            continue
        tight = tight_run(name, ctl, ref)

        def run(tol, ctl=ctl, ref=ref, mode="adaptive"):
            return mc.simulate(panda, ctl, ref, mode=mode, rtol=tol, atol=tol, **kw)

        curves[name] = {label: _sweep(lambda tol, m=mode, run=run: run(tol, mode=m), tight.q, tols, repeat)
                        for label, mode in MODES}  # fmt: skip
    # 1 kHz: each plant scheme, Kd = 10 (the torque held is stable) and Kd = 20 (it is not)
    if "pd1k" not in only:
        return curves
    curves["pd1k"] = {}
    for kd in (10.0, 20.0):
        ctl = mc.PDGravity(panda, Kp=100.0, Kv=kd)
        ref = mc.Reference.setpoint(Q0 + 0.2)
        cont = tight_run(f"pd1k-{kd:g}", ctl, ref)
        for scheme in ("rk4", "euler", "semi-implicit", "implicit") if kd == 10.0 else ("semi-implicit", "implicit"):

            def held(sub, ctl=ctl, ref=ref, scheme=scheme):
                return mc.simulate(panda, ctl, ref, mode="zoh", plant_scheme=scheme, substeps=sub, **kw)

            label = f"manipctl zoh {scheme}, Kd {kd:g}"
            curves["pd1k"][label] = _sweep(held, cont.q, [(f"substeps {k}", k) for k in (1, 2, 4)], repeat)
    return curves


def scipy_adaptive_tracking(repeat: int) -> dict:
    """{method: [(error, time)]} on adaptive-tracking: manipctl and SciPy's four."""
    sys.path.insert(0, str(Path(__file__).parent))
    from baseline import baseline
    from manipctl.scenarios import load_scenario
    from manipctl.scenarios.runner import simulate_scenario

    sc = load_scenario("adaptive-tracking")
    tight = simulate_scenario(sc, rtol=1e-12, atol=1e-12)
    tols = [(f"rtol {tol:g}", tol) for tol in OUR_TOLS]
    # the loop's pieces built once, as SciPy's right-hand side is (run.baseline builds
    # it, and the law's gains, outside its timing) and as the Panda tasks' are: each
    # run times mc.simulate, its output pass included (SciPy's times the states only)
    ctrl = sc.controller()

    def ours(tol, mode):
        return mc.simulate(sc.plant, ctrl, sc.reference, q0=sc.q0, dq0=sc.dq0, name=sc.name,
                           **{**sc.sim, "mode": mode, "rtol": tol, "atol": tol})  # fmt: skip

    check = ours(1e-6, "auto")  # the same run as the scenario's
    assert np.array_equal(check.q, simulate_scenario(sc, mode="auto", rtol=1e-6, atol=1e-6).q)
    # ``repeat`` rounds, each every manipctl point then every SciPy point once, and the
    # best of the rounds per point: both sides sampled across the same minutes (this
    # VM's speed drifts by up to 1.5x between minutes)
    rounds = []
    for _ in range(repeat):
        out = {label: _sweep(lambda tol, m=mode: ours(tol, m), tight.q, tols, 1) for label, mode in MODES}
        for method in SCIPY_METHODS:
            pts = []
            for tol in TOLS[:-1]:
                t, sol = _best(baseline(sc, method, tol, tol), 1)
                q = sol.y[:2].T
                pts.append((_err(q, tight.q) if q.shape == tight.q.shape else np.inf, t, f"rtol {tol:g}"))
            out[f"SciPy {method}"] = pts
        rounds.append({"adaptive-tracking": out})
    return best_of_rounds(rounds)["adaptive-tracking"]


def drake_runs(task: str, quick: bool, refs: bool = True) -> list:
    """The runs drake_peer.py makes for one task in one round (each once; its
    reference runs first, where ``refs``)."""
    accs = DRAKE_ACC[1:5] if quick else DRAKE_ACC
    if task == "pd1k":  # each gain's continuous loop, then the discrete plant
        runs = [{"task": "pd", "method": REF_METHOD["pd"], "accuracy": 1e-10, "kd": kd, "ref": "pd1k"}
                for kd in (10.0, 20.0)] if refs else []  # fmt: skip
        return runs + [{"task": "pd1k", "method": "discrete", "kd": 10.0},
                       {"task": "pd1k", "method": "discrete_implicit_pd", "kd": 20.0}]  # fmt: skip
    runs = [{"task": task, "method": REF_METHOD[task], "accuracy": 1e-10, "ref": True}] if refs else []
    for m in DRAKE_METHODS:
        for a in accs:
            if m == "implicit_euler" and a < 1e-5:  # first order: minutes per run below
                continue
            runs.append({"task": task, "method": m, "accuracy": a})
    return runs


def drake_measure(task: str, quick: bool, refs: bool = True) -> str | None:
    """drake_peer.py's output lines for one task in one round (its own process,
    right after manipctl's round of the task), or None without build/drake-venv or
    when it failed."""
    if not DRAKE_PY.is_file():
        return None
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    peer = str(Path(__file__).parent / "drake_peer.py")
    runs = drake_runs(task, quick, refs)
    proc = subprocess.run([str(DRAKE_PY), peer], input=json.dumps(runs), capture_output=True,
                          text=True, env=env, timeout=3000)  # fmt: skip
    if proc.returncode != 0:
        print(f"drake_peer.py failed on {task} ({proc.returncode}): {proc.stderr.strip().splitlines()[-1:]}")
        return None
    return proc.stdout


def best_of_rounds(rounds: list) -> dict:
    """Curves (task -> method -> points) of several rounds as one: each point's
    smallest time (its error is the same in every round: the runs are deterministic)."""
    out = {}
    for task, methods in rounds[0].items():
        out[task] = {m: [(e, min(r[task][m][i][1] for r in rounds), lab) for i, (e, _, lab) in enumerate(pts)]
                     for m, pts in methods.items()}  # fmt: skip
    return out


def best_drake_lines(texts: list) -> str:
    """drake_peer.py's lines of several rounds as one set: each run's line with its
    smallest wall time (a failed run's NaN never wins)."""
    best: dict = {}
    for text in texts:
        for line in (text or "").splitlines():
            if not line.startswith("{"):
                continue
            r = json.loads(line)
            key = json.dumps({k: r.get(k) for k in ("task", "method", "accuracy", "kd", "ref")}, sort_keys=True)
            if key not in best or r["wall_s"] < best[key]["wall_s"]:
                best[key] = r
    return "".join(json.dumps(r) + "\n" for r in best.values())


def drake_curves(text: str | None) -> dict | None:
    """{task: {method: [(error, time)]}} from drake_peer.py's output lines (every
    task's), or None without them."""
    if not text:
        return None
    res = [json.loads(line) for line in text.splitlines() if line.startswith("{")]
    refs = {}
    for r in res:
        if r.get("q") is None:
            continue
        if r.get("ref") is True:
            refs[r["task"]] = np.array(r["q"])
        elif r.get("ref") == "pd1k":
            refs[f"pd1k-{r['kd']:g}"] = np.array(r["q"])
    out: dict = {}
    for r in res:
        if r.get("ref"):
            continue
        if r.get("q") is None or (r["task"] != "pd1k" and r["task"] not in refs):  # blew up: no point
            why = r.get("failed", "its reference run failed")
            out.setdefault("failed", []).append(f"{r['task']} {r['method']} {r.get('accuracy', '')}: {why}")
            continue
        q = np.array(r["q"])
        if r["task"] == "pd1k":
            kind = "explicit" if r["method"] == "discrete" else "implicit PD"
            label, ref = f"Drake discrete, Kd {r['kd']:g} {kind}", refs[f"pd1k-{r['kd']:g}"]
        else:
            label, ref = f"Drake {r['method']}", refs[r["task"]]
        e = _err(q, ref) if np.all(np.isfinite(q)) else np.inf
        out.setdefault(r["task"], {}).setdefault(label, []).append(
            (e, r["wall_s"], f"accuracy {r.get('accuracy', 0):g}"))  # fmt: skip
    return out


def ratios(ours: list, theirs: list) -> list:
    """For each point of ``theirs``: (its error, its time / the fastest of ``ours``
    at least as accurate, to ``SAME_ERROR``), or None where none of ours is."""
    out = []
    for e, t, _ in theirs:
        if not np.isfinite(e):
            continue
        fast = [tt for ee, tt, _ in ours if ee <= e * (1.0 + SAME_ERROR)]
        out.append((e, t / min(fast) if fast else None))
    return out


def _fmt(v, unit=""):
    return "-" if v is None else f"{v:.3g}{unit}"


def report(curves: dict, drake: dict | None, quick: bool) -> str:
    lines = ["# Work-precision (issue 28)", "",
             "Wall time (s) against the error (max |q - q_ref| in rad on the 0.01 s grid, q_ref the "
             "same tool's tightest run) on this machine. Ratio: the peer's time over the fastest "
             "manipctl run at least as accurate (to a millionth of the error: the two tools' references "
             "differ by more), the smallest over the peer's points (None: no manipctl run was as "
             "accurate).", ""]  # fmt: skip
    if drake is None:
        lines += ["Drake: not measured (no build/drake-venv: `make bench-peers`, or its run failed).", ""]
    elif drake.get("failed"):
        lines += ["Drake runs that blew up (no point): " + "; ".join(drake["failed"]), ""]
    for task, methods in curves.items():
        ours = {k: v for k, v in methods.items() if k.startswith("manipctl")}
        peers = {k: v for k, v in methods.items() if not k.startswith("manipctl") and isinstance(v, list)}
        if drake and task in drake:
            peers.update(drake[task])
        lines += [f"## {task}", "", "| method | setting | error (rad) | time (s) |", "|---|---|---|---|"]
        for k, pts in {**ours, **peers}.items():
            for e, t, setting in pts:
                lines.append(f"| {k} | {setting} | {_fmt(e)} | {t:.4f} |")
        lines.append("")
        base = [p for pts in ours.values() for p in pts]
        if task == "pd1k":  # like with like: each gain against manipctl's runs of that gain
            lines += ["| Drake | manipctl (any plant scheme, the same Kd) | ratio |", "|---|---|---|"]
            for b, pts in peers.items():
                kd = b.split("Kd ")[1].split()[0]
                mine = [p for k, v in ours.items() if k.endswith(f"Kd {kd}") for p in v]
                rs = [r for _, r in ratios(mine, pts) if r is not None]
                lines.append(f"| {b} | {len(mine)} runs | {_fmt(min(rs) if rs else None, 'x')} |")
            lines.append("")
            continue
        lines += ["| peer | smallest ratio | at error | points compared |", "|---|---|---|---|"]
        for k, pts in peers.items():
            rs = [(e, r) for e, r in ratios(base, pts) if r is not None]
            if rs:
                e, r = min(rs, key=lambda x: x[1])
                lines.append(f"| {k} | {r:.3g}x | {e:.2g} | {len(rs)} of {len(pts)} |")
            else:
                lines.append(f"| {k} | - | - | 0 of {len(pts)} |")
        lines.append("")
    return "\n".join(lines)


def plot(curves: dict, drake: dict | None, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(curves)
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.2 * len(tasks), 4.0), squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=True):
        methods = {k: v for k, v in curves[task].items() if isinstance(v, list)}
        if drake and task in drake:
            methods.update(drake[task])
        for k, pts in methods.items():
            pts = [(e, t) for e, t, _ in pts if np.isfinite(e) and e > 0]
            if not pts:
                continue
            e, t = zip(*sorted(pts), strict=True)
            style = "-o" if k.startswith("manipctl") else "--s"
            ax.loglog(e, t, style, ms=3, label=k)
        ax.set_title(task)
        ax.set_xlabel("error (rad)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6)
    axes[0][0].set_ylabel("wall time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    quick = "--quick" in (argv if argv is not None else sys.argv[1:])
    repeat = 1 if quick else REPEAT
    OUT.mkdir(parents=True, exist_ok=True)
    cache = OUT / "manipctl_raw.json"
    raw = OUT / "drake_raw.jsonl"
    reuse, reuse_drake = "--reuse" in sys.argv and cache.is_file(), "--reuse-drake" in sys.argv and raw.is_file()
    if reuse:  # re-report the last measurements
        curves = {k: {m: [tuple(p) for p in v] for m, v in d.items()} for k, d in json.loads(cache.read_text()).items()}
    else:
        curves = {}
    peer_text = raw.read_text() if reuse_drake else ""
    if not DRAKE_PY.is_file() and not reuse_drake:
        print("work-precision: no Drake venv (make bench-peers)", flush=True)
    built = None if reuse else panda_tasks()  # the Panda and its laws, once
    refs: dict = {}  # manipctl's tight runs, once
    for task in PANDA_TASKS:  # rounds of each task's manipctl runs, then Drake's
        ours, theirs = [], []
        for r in range(repeat):
            if not reuse:
                print(f"work-precision: manipctl {task}, round {r + 1} of {repeat} ...", flush=True)
                ours.append(manipctl_curves(1, only=(task,), built=built, refs=refs))
            if not reuse_drake and DRAKE_PY.is_file():
                print(f"work-precision: Drake {task}, round {r + 1} of {repeat} ...", flush=True)
                theirs.append(drake_measure(task, quick, refs=r == 0) or "")
        if ours:
            curves.update(best_of_rounds(ours))
        peer_text += best_drake_lines(theirs)
    if not reuse:
        print("work-precision: SciPy on adaptive-tracking ...", flush=True)
        curves["adaptive-tracking"] = scipy_adaptive_tracking(repeat)
        cache.write_text(json.dumps(curves, default=float))
    if not reuse_drake and peer_text:
        raw.write_text(peer_text)  # the runs as they came, for --reuse-drake
    drake = drake_curves(peer_text)
    text = report(curves, drake, quick)
    (OUT / "work_precision.md").write_text(text)
    plot(curves, drake, OUT / "work_precision.png")
    print(text)
    print(f"wrote {OUT / 'work_precision.md'} and {OUT / 'work_precision.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
