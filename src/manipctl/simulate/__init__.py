"""The closed loop: a plant, a controller and a reference, integrated as one ODE.

``simulate`` checks its inputs, hands the compiled kernels to one of the
integrators of :mod:`manipctl.simulate.integrators`, and returns a :class:`SimResult`. It
never raises on a diverging run: the result carries ``status`` and keeps every
sample computed before the state stopped being finite or left its bound.

The package: :mod:`.setup` (what a run is made of), :mod:`.run` (``simulate``) and
:mod:`.outputs` (the output pass and the result); every name is also here.
"""

from __future__ import annotations

from .outputs import (  # noqa: F401
    _OUTPUT_POOL,
    OUTPUT_CHUNK,
    SPLIT_OUTPUTS,
    _cores,
    _message,
    _OutputPass,
    _pool,
    _split_outputs,
    lyapunov_of,
    output_arrays,
    record,
)
from .run import (  # noqa: F401
    _check_sensor,
    _explain_divergence,
    _raise_law_error,
    _result,
    _run_adaptive,
    _run_fixed,
    _watched,
    law_error,
    simulate,
)
from .setup import (  # noqa: F401
    MODES,
    PLANT_SCHEMES,
    _state,
    check_run,
    integrator_for,
    loop_models,
    loop_pieces,
    loop_slots,
    recorded_floats,
    run_kernels,
)
