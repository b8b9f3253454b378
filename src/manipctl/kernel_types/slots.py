"""The model tuple's slots, by name and number, and the scalar and array types the
kernels' signatures are written in."""

from __future__ import annotations

from numba import types

f8 = types.float64


i8 = types.int64


vec = types.float64[::1]


mat = types.float64[:, ::1]

# --- robot model -------------------------------------------------------------
INERTIA = 0


CORIOLIS = 1


DAMPING = 2


GRAVITY = 3


FKINE = 4


JACOBIAN = 5


REGRESSOR = 6


KINEMATIC_REGRESSOR = 7


GRAVITY_REGRESSOR = 8


KINEMATIC_REGRESSOR_DOT = 9


FORWARD_DYNAMICS = 10


BIAS = 11


REGRESSOR_PRODUCTS = 12


ESTIMATED_JACOBIAN = 13


INVERSE_DYNAMICS = 14


#: the model kernels' names in slot order (a robot module names its kernels
#: PREFIX + name: see ``model_kernels``)
MODEL_KERNELS = (
    "inertia", "coriolis", "damping", "gravity", "fkine", "jacobian", "regressor",
    "kinematic_regressor", "gravity_regressor", "kinematic_regressor_dot",
    "forward_dynamics", "bias", "regressor_products", "estimated_jacobian",
    "inverse_dynamics",
)  # fmt: skip


assert all(globals()[name.upper()] == slot for slot, name in enumerate(MODEL_KERNELS))


def model_kernels(namespace: dict, prefix: str, count: int = len(MODEL_KERNELS)) -> tuple:
    """A robot's kernel tuple in slot order: ``namespace[prefix + name]`` for the
    first ``count`` names of MODEL_KERNELS (e.g. ``model_kernels(globals(), "chain_")``)."""
    return tuple(namespace[prefix + name] for name in MODEL_KERNELS[:count])

#: every slot of the model tuple
ALL_SLOTS = frozenset(range(len(MODEL_KERNELS)))


def slots(*names: str) -> frozenset:
    """The slots of the model kernels named (names of ``MODEL_KERNELS``)."""
    return frozenset(MODEL_KERNELS.index(name) for name in names)
