"""Identify a real arm's dynamic parameters from recorded data.

The pipeline engineers run before they trust a model (Swevers et al. 1997;
Gautier 1990; Wensing et al. 2017), on the same regressor the adaptive laws use
(Eq. 45: ``Y(q, dq, dq, ddq) theta = M ddq + C dq + D dq + g``):

1. **Excitation** (:func:`design_excitation`): a finite Fourier series per joint,
   ``q_i(t) = q0_i + sum_l a_il/(l w) sin(l w t) - b_il/(l w) cos(l w t)``, whose
   coefficients minimize the condition number of the stacked *base* regressor,
   scaled per joint into the position, velocity and acceleration limits.
2. **Data** (:class:`Recording`): t, q, u (dq optional), from a saved run, a CSV
   (header ``t, q1..qn, u1..un`` and optionally ``dq1..dqn``) or arrays.
   :func:`simulate_experiment` makes such data in simulation, with torque noise and
   encoder quantization.
3. **Estimation** (:func:`identify`): zero-phase low-pass filtering
   (``scipy.signal.sosfiltfilt``) of q (and u, the same filter), dq and ddq by
   central differences of the filtered signals, decimation to twice the cut-off,
   then the base parameters by weighted least squares (one weight per joint, from
   its residual) with their relative standard deviations and the regressor's
   condition number; and a **physically consistent** estimate: every link's
   pseudo-inertia ``J = [[Sigma, h], [h^T, m]]`` (``Sigma = tr(I)/2 1 - I``) is
   written as ``U U^T`` with U upper triangular and a positive (exponential)
   diagonal (the log-Cholesky parameterization, Rucker & Wensing 2022), so every
   mass is positive and every inertia satisfies the triangle inequalities; it is
   fitted with ``scipy.optimize.least_squares`` to the same weighted data, reduced
   exactly to p_b rows through the QR factor of the weighted base regressor.
4. **Use** (:meth:`Identification.robot`, :func:`load_identified`): a Robot that
   carries the consistent estimate, so any law can take it as its model.

5. **Friction** (``identify(..., friction="coulomb", armature=True)``): each joint's
   Coulomb column tanh(dq_j / v_s_j) and rotor column ddq_j beside the viscous one;
   each joint's width v_s_j fitted by a 1-D search on the residual
   (:func:`fit_coulomb_widths`), or fixed with ``coulomb_width``.
6. **Payload** (:func:`identify_payload`): on a known arm, only the 10 parameters
   of a rigid body at its tip frame, physically consistent, with their standard
   deviations (``payload.json``, and the vendors' forms by ``Payload.export``).

Units: t s, q rad, dq rad/s, ddq rad/s^2, u N m; the standard parameters per body
are Pinocchio's (m, m c (3), I about the joint origin (6)), then one viscous
coefficient per joint (N m s/rad), then (when identified) one Coulomb level (N m)
and one rotor inertia (kg m^2) per joint.
"""

from .consistent import physically_consistent
from .estimation import (
    STANDARD_NAMES,
    Identification,
    derivatives,
    fit_coulomb_widths,
    identify,
    load_identified,
    validate,
)
from .excitation import (
    Excitation,
    FourierTrajectory,
    Limits,
    design_excitation,
    random_excitation,
    shipped_excitation,
)
from .payload import Payload, identify_payload, load_payload
from .recording import Recording, simulate_experiment
from .regressor import stacked_regressor

__all__ = [
    "FourierTrajectory",
    "Limits",
    "Excitation",
    "design_excitation",
    "random_excitation",
    "shipped_excitation",
    "Recording",
    "simulate_experiment",
    "Identification",
    "identify",
    "fit_coulomb_widths",
    "validate",
    "derivatives",
    "load_identified",
    "physically_consistent",
    "stacked_regressor",
    "STANDARD_NAMES",
    "Payload",
    "identify_payload",
    "load_payload",
]
