"""Iterative LQG (Todorov & Li 2005), with the regularisation and line search of Tassa, Erez & Todorov (2012).

Minimises ``sum_t l(x_t, u_t) + l_f(x_T)`` over a horizon of controls from a fixed ``x_0``, for dynamics
that give their Jacobians (:class:`~ddpg_trl.baselines.dynamics.MujocoDynamics`) and a cost that is evaluated
on batches of states and controls (:mod:`ddpg_trl.baselines.costs`); the cost's derivatives are central
finite differences, computed for every time step in one batched call.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LINE_SEARCH = (1.0, 0.5, 0.25, 0.1, 0.03, 0.01)


@dataclass
class ILQGResult:
    """What :func:`ilqg` found.

    Attributes:
        controls: the optimised controls, ``[T, nu]``.
        states: the states they lead to from ``x_0``, ``[T + 1, nx]``.
        gains: the feedback gains ``K_t`` of the last backward pass, ``[T, nu, nx]``.
        cost: the total cost of ``controls``.
        iterations: backward passes made.
    """

    controls: np.ndarray
    states: np.ndarray
    gains: np.ndarray
    cost: float
    iterations: int


def finite_difference_derivatives(f, z: np.ndarray, eps: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    """Gradient and Hessian of ``f`` at each row of ``z`` by central differences, in one call of ``f``.

    Args:
        f: maps ``[..., n]`` to ``[...]`` (batched over leading dimensions).
        z: points ``[T, n]``.
        eps: the difference step.

    Returns:
        ``(gradients [T, n], hessians [T, n, n])``.

    Example:
        >>> g, h = finite_difference_derivatives(lambda z: (z ** 2).sum(-1), np.ones((1, 2)))
        >>> np.round(g, 4).tolist(), np.round(h, 3).tolist()
        ([[2.0, 2.0]], [[[2.0, 0.0], [0.0, 2.0]]])
    """
    T, n = z.shape
    e = np.eye(n) * eps
    # Points z +- e_i (gradient) and z + s_i e_i + s_j e_j for the four sign pairs (Hessian).
    plus_minus = np.concatenate([z[:, None] + e, z[:, None] - e], axis=1)  # [T, 2n, n]
    signs = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]])
    pairs = z[:, None, None, None] + signs[:, 0, None, None, None] * e[:, None] + signs[:, 1, None, None, None] * e
    values = f(np.concatenate([plus_minus, pairs.reshape(T, 4 * n * n, n)], axis=1))
    gradient = (values[:, :n] - values[:, n:2 * n]) / (2 * eps)
    quad = values[:, 2 * n:].reshape(T, 4, n, n)
    hessian = (quad[:, 0] - quad[:, 1] - quad[:, 2] + quad[:, 3]) / (4 * eps * eps)
    return gradient, 0.5 * (hessian + hessian.transpose(0, 2, 1))


def rollout(dynamics, x0: np.ndarray, controls: np.ndarray) -> np.ndarray:
    """The states ``[T + 1, nx]`` that ``controls`` lead to from ``x0``."""
    states = [np.asarray(x0, dtype=float)]
    for u in controls:
        states.append(dynamics.step(states[-1], u))
    return np.stack(states)


def total_cost(cost, states: np.ndarray, controls: np.ndarray) -> float:
    return float(cost.running(states[:-1], controls).sum() + cost.final(states[-1:]).sum())


def ilqg(dynamics, cost, x0: np.ndarray, controls: np.ndarray, iterations: int = 10, tolerance: float = 1e-4,
         regularization: float = 0.0, fd_eps: float = 1e-4) -> ILQGResult:
    """Optimise ``controls`` (the initial guess, ``[T, nu]``) from state ``x0``.

    Args:
        dynamics: has ``step(x, u)``, ``linearize(x, u) -> (x', A, B)``, ``nx``, ``nu``, ``control_low`` and
            ``control_high`` (controls are clipped into them).
        cost: has ``running(X [..., nx], U [..., nu]) -> [...]`` and ``final(X [..., nx]) -> [...]``.
        x0: the start state.
        controls: initial controls.
        iterations: the most backward passes.
        tolerance: stop when an accepted step improves the cost by less than this fraction of it.
        regularization: the initial Levenberg-Marquardt term added to the value function's Hessian
            (grown when a backward pass fails or a line search finds no improvement).
        fd_eps: finite-difference step of the cost's derivatives.

    Example:
        >>> result = ilqg(dynamics, cost, x0, np.zeros((50, dynamics.nu)))  # doctest: +SKIP
        >>> result.controls[0]                                                # doctest: +SKIP
    """
    nx, nu = dynamics.nx, dynamics.nu
    U = np.clip(np.array(controls, dtype=float), dynamics.control_low, dynamics.control_high)
    X = rollout(dynamics, x0, U)
    J = total_cost(cost, X, U)
    T = len(U)
    mu, mu_min, factor = regularization, 1e-6, 2.0
    K = np.zeros((T, nu, nx))
    done = 0
    for done in range(1, iterations + 1):
        A, B = np.zeros((T, nx, nx)), np.zeros((T, nx, nu))
        for t in range(T):
            _, A[t], B[t] = dynamics.linearize(X[t], U[t])
        g, H = finite_difference_derivatives(lambda z: cost.running(z[..., :nx], z[..., nx:]),
                                             np.concatenate([X[:-1], U], axis=1), fd_eps)
        gf, Hf = finite_difference_derivatives(cost.final, X[-1:], fd_eps)
        while True:  # backward pass, regularised until every Q_uu is positive definite
            backward = _backward(A, B, g, H, gf[0], Hf[0], nx, mu)
            if backward is not None:
                break
            mu = max(mu * factor, mu_min) if mu > 0 else mu_min
            if mu > 1e10:
                return ILQGResult(U, X, K, J, done)
        k, K_new, dV = backward
        accepted = False
        for alpha in LINE_SEARCH:
            X_new, U_new = _forward(dynamics, x0, X, U, k, K_new, alpha)
            J_new = total_cost(cost, X_new, U_new)
            expected = -(alpha * dV[0] + alpha ** 2 * dV[1])
            if J_new < J and (expected <= 0 or (J - J_new) / expected > 1e-4):
                accepted = True
                break
        if not accepted:
            mu = max(mu * factor, mu_min) if mu > 0 else mu_min
            if mu > 1e10:
                break
            continue
        improvement = J - J_new
        X, U, J, K = X_new, U_new, J_new, K_new
        mu = mu / factor if mu > mu_min else 0.0
        if improvement < tolerance * abs(J):
            break
    return ILQGResult(U, X, K, J, done)


def _backward(A, B, g, H, gf, Hf, nx, mu):
    """Gains ``k_t``, ``K_t`` and the expected cost change ``[sum k'Q_u, sum k'Q_uu k / 2]``, or ``None`` when
    some ``Q_uu`` is not positive definite."""
    T, nu = B.shape[0], B.shape[2]
    k, K = np.zeros((T, nu)), np.zeros((T, nu, nx))
    Vx, Vxx = gf, Hf
    dV = np.zeros(2)
    for t in reversed(range(T)):
        lx, lu = g[t, :nx], g[t, nx:]
        lxx, luu, lux = H[t, :nx, :nx], H[t, nx:, nx:], H[t, nx:, :nx]
        Qx, Qu = lx + A[t].T @ Vx, lu + B[t].T @ Vx
        Qxx = lxx + A[t].T @ Vxx @ A[t]
        Vreg = Vxx + mu * np.eye(nx)
        Quu = luu + B[t].T @ Vreg @ B[t]
        Qux = lux + B[t].T @ Vreg @ A[t]
        try:
            L = np.linalg.cholesky(Quu)
        except np.linalg.LinAlgError:
            return None
        solve = lambda rhs: np.linalg.solve(L.T, np.linalg.solve(L, rhs))  # noqa: E731
        k[t], K[t] = -solve(Qu), -solve(Qux)
        Quu_plain = luu + B[t].T @ Vxx @ B[t]
        Qux_plain = lux + B[t].T @ Vxx @ A[t]
        dV += [k[t] @ Qu, 0.5 * k[t] @ Quu_plain @ k[t]]
        Vx = Qx + K[t].T @ Quu_plain @ k[t] + K[t].T @ Qu + Qux_plain.T @ k[t]
        Vxx = Qxx + K[t].T @ Quu_plain @ K[t] + K[t].T @ Qux_plain + Qux_plain.T @ K[t]
        Vxx = 0.5 * (Vxx + Vxx.T)
    return k, K, dV


def _forward(dynamics, x0, X, U, k, K, alpha):
    X_new, U_new = np.zeros_like(X), np.zeros_like(U)
    X_new[0] = x0
    for t in range(len(U)):
        u = U[t] + alpha * k[t] + K[t] @ (X_new[t] - X[t])
        U_new[t] = np.clip(u, dynamics.control_low, dynamics.control_high)
        X_new[t + 1] = dynamics.step(X_new[t], U_new[t])
    return X_new, U_new
