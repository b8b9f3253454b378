"""Compiled closed-loop integrators: adaptive-step and fixed-step schemes.

The state is ``y = [q (n), dq (n), z (nz)]``: the plant and the controller's own
state integrated as one ODE. The right-hand side is composed here from the plant's
model kernels (forward dynamics, Eq. 3), the controller's law and the reference,
all passed as function pointers, so each integrator below is compiled once and
cached for every plant, law and reference.

Every integrator takes two bundles: a :class:`Loop` (the compiled pieces of the
closed loop: the plant's and the controller's model kernels with their parameters,
the law with its gains, the reference with its parameters, and n) and a
:class:`Work` (every buffer, allocated once in Python by :func:`workspace`).

Schemes
-------
``integrate_adaptive``
    Dormand-Prince 5(4) with error control on every component of y and Shampine's
    4th-order dense output onto the output grid (the scheme of MATLAB's ode45 and
    SciPy's RK45). The stages are driven by the tableau ``DP_A``, ``DP_C``,
    ``DP_E``, ``DENSE_P``; a new explicit scheme is a new table.
``integrate_rk4``
    Classic fixed-step RK4 (the tableau ``RK4_A``, ``RK4_B``, ``RK4_C``), the law
    evaluated at every stage.
``integrate_zoh``
    A digital controller: at each sample :func:`controller_period` evaluates the
    law once and advances the controller state by forward Euler,
    ``z_{k+1} = z_k + T dz_k`` (what a controller running at that rate computes),
    and u is held for the sample period while the plant is integrated with RK4
    sub-steps. :class:`~manipctl.simulate.realtime.StepController` (and through it the
    MuJoCo loop) calls the same :func:`controller_period`, so the three agree by
    construction.

``integrate_stiff``
    The Rosenbrock method Rodas5P (order 5, L-stable, linearly implicit, a new
    Jacobian every step) with error control and a forward-difference Jacobian of
    the compiled right-hand side (only its q and dq columns where the law's state z
    is by far the larger part: :func:`jacobian_columns`; while z's coupling is then
    not small, the Rosenbrock-W method ROS34PW2, of order 3 with any Jacobian)
    (``mode="stiff"``); with ``auto`` (``mode="auto"``), Dormand-Prince 5(4) that
    switches to it where Hairer's stiffness test finds its steps limited by
    stability, and back, as LSODA does. The adaptive laws' parameters are in y, in
    the same integration.
``integrate_zoh_scheme``
    A digital controller whose plant between samples is integrated by error-
    controlled Dormand-Prince steps (u held) or, ``plant_scheme="implicit"``, by
    ROS2 (or linearly implicit Euler, ``"semi-implicit"``) with the law linearized
    at the sample (see :data:`PLANT_SCHEMES`).

Every integrator stops when the state stops being finite or leaves ``|y_i| <=
bound``, and returns the samples computed so far plus the last state reached.

Return value: ``(status, count, n_steps, n_rejected)`` where the first ``count``
rows of ``T_out``/``Y_out`` are valid.

The package: :mod:`.loop` (the bundles, the right-hand side, the controller period,
the record), :mod:`.dormand_prince`, :mod:`.fixed` (RK4, the digital controller),
:mod:`.schemes` (the plant between samples), :mod:`.stiff` and :mod:`.outputs`. Every
name is also here, where the rest of manipctl reads it (``integrators.X``).
"""

from __future__ import annotations

from .dormand_prince import (  # noqa: F401
    _SIM_RET,
    ADAPTIVE_SIG,
    DENSE_P,
    DP_A,
    DP_C,
    DP_E,
    _dp_dense,
    _dp_error,
    _dp_factor,
    integrate_adaptive,
)
from .fixed import (  # noqa: F401
    _NO_SENSOR,
    FIXED_SIG,
    RK4_A,
    RK4_B,
    RK4_C,
    SENSOR_SIG,
    _digital_sample,
    _fixed,
    _held,
    _rk4_step,
    _sense,
    integrate_rk4,
    integrate_zoh,
    integrate_zoh_sensor,
)
from .loop import (  # noqa: F401
    _ENTRY,
    _FAST,
    DIVERGED,
    LOOP,
    MAX_STEPS,
    MODES,
    OK,
    PLANT_SLOTS,
    STATUS,
    STEP_UNDERFLOW,
    WORK,
    Loop,
    Work,
    _closed_loop,
    _closed_loop_once,
    _copy,
    _forward_dynamics,
    _held_plant,
    _law_at,
    _measure,
    _observe,
    _out_of_bounds,
    _publish,
    _record,
    _rms_norm,
    _stages,
    _task_velocity,
    _typeof_loop,
    _typeof_work,
    _unpack,
    controller_period,
    loop_starts,
    loop_state,
    ready_samples,
    workspace,
)
from .outputs import (  # noqa: F401
    MAX_FIXED_STEPS,
    MAX_RECORD_BYTES,
    OUTPUTS_SIG,
    controller_rate,
    evaluate_outputs,
    no_lyapunov,
    output_grid,
)
from .schemes import (  # noqa: F401
    CUBE,
    FD_STEP,
    IMPLICIT_SLOTS,
    LINEARIZE_EVERY,
    MAX_PERIOD_STEPS,
    PLANT_SCHEMES,
    ROS2_GAMMA,
    SCHEME_ADAPTIVE,
    SCHEME_EULER,
    SCHEME_IMPLICIT,
    SCHEME_SEMI_IMPLICIT,
    SCHEME_SENSOR_SIG,
    SCHEME_SIG,
    _dp_period,
    _euler_w_step,
    _implicit_matrix,
    _linearize_law,
    _linearized_plant,
    _lu_apply,
    _lu_factor,
    _ros2_step,
    _scheme_held,
    _scheme_rows,
    _w_solve,
    integrate_zoh_scheme,
    integrate_zoh_scheme_sensor,
    scheme_scratch,
)
from .stiff import (  # noqa: F401
    _RA,
    _RC,
    JAC_EVERY,
    NONSTIFF_HRHO,
    NONSTIFF_STEPS,
    RODAS_A,
    RODAS_B,
    RODAS_C,
    RODAS_CC,
    RODAS_D,
    RODAS_GAMMA,
    RODAS_H,
    RODAS_STAGES,
    ROSW_A,
    ROSW_B,
    ROSW_BHAT,
    ROSW_C,
    ROSW_G,
    ROSW_GAMMA,
    ROSW_GSUM,
    ROSW_TOL,
    STIFF_CLEAR,
    STIFF_COUNTS,
    STIFF_HLAMBDA,
    STIFF_NJ,
    STIFF_RODAS,
    STIFF_SIG,
    STIFF_STEPS,
    Z_COUPLING,
    _factor_w,
    _hermite,
    _jacobian_fd,
    _lower,
    _rodas_dense,
    _rodas_step,
    _rosw_step,
    _spectral_radius,
    _stage_state,
    _stiff_rows,
    _w_block_solve,
    _z_coupling,
    integrate_stiff,
    jacobian_columns,
    stiff_scratch,
)
