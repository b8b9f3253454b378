"""Physically consistent parameters: the pseudo-inertia and its log-Cholesky
parameterization (Rucker & Wensing 2022)."""

from __future__ import annotations

import numpy as np


# --- estimation -----------------------------------------------------------------------
def _pseudo_inertia(phi10: np.ndarray) -> np.ndarray:
    m, h = phi10[0], phi10[1:4]
    xx, xy, yy, xz, yz, zz = phi10[4:10]
    inertia = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    J = np.empty((4, 4))
    J[:3, :3] = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    J[:3, 3] = J[3, :3] = h
    J[3, 3] = m
    return J


def _from_pseudo_inertia(J: np.ndarray) -> np.ndarray:
    sigma = J[:3, :3]
    inertia = np.trace(sigma) * np.eye(3) - sigma
    return np.array([J[3, 3], *J[:3, 3], inertia[0, 0], inertia[0, 1], inertia[1, 1],
                     inertia[0, 2], inertia[1, 2], inertia[2, 2]])  # fmt: skip


_UPPER = np.triu_indices(4, 1)


def _chol_params(J: np.ndarray) -> np.ndarray:
    """xi (10,) with J = U U^T, U upper triangular, diag(U) = exp(xi[:4])."""
    P = np.eye(4)[::-1]
    L = np.linalg.cholesky(P @ J @ P)
    U = P @ L @ P
    return np.concatenate([np.log(np.diag(U)), U[_UPPER]])


def _phi_link(xi: np.ndarray) -> np.ndarray:
    U = np.zeros((4, 4))
    U[np.diag_indices(4)] = np.exp(xi[:4])
    U[_UPPER] = xi[4:]
    return _from_pseudo_inertia(U @ U.T)


def _phi_link_jacobian(xi: np.ndarray) -> np.ndarray:
    """d phi / d xi (10, 10): J = U U^T, so dJ = dU U^T + U dU^T, and phi is linear in J."""
    U = np.zeros((4, 4))
    U[np.diag_indices(4)] = np.exp(xi[:4])
    U[_UPPER] = xi[4:]
    out = np.empty((10, 10))
    cells = [(i, i) for i in range(4)] + list(zip(*_UPPER, strict=True))
    for k, (a, b) in enumerate(cells):
        dU = np.zeros((4, 4))
        dU[a, b] = U[a, b] if k < 4 else 1.0  # d exp(x) / dx = exp(x)
        dJ = dU @ U.T + U @ dU.T
        out[:, k] = _from_pseudo_inertia(dJ)
    return out


def physically_consistent(phi: np.ndarray, n: int, tol: float = 0.0) -> bool:
    """Every body's pseudo-inertia positive definite (mass > 0, inertia about the
    centre of mass positive definite: the triangle inequalities)."""
    return all(np.linalg.eigvalsh(_pseudo_inertia(phi[10 * j : 10 * j + 10])).min() > tol
               for j in range(n))  # fmt: skip
