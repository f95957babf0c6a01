"""Dense strictly convex QP solver (C++ dual active-set method, see ``sqam/dense_qp.hpp``).

``solve_qp(P, q, G, h)`` minimizes ``1/2 x'Px + q'x`` subject to ``G x <= h`` and optional
bounds ``lb <= x <= ub`` (``-inf`` / ``+inf`` entries mean "no bound"). Rows flagged in
``soft`` may be relaxed: row i becomes ``g_i x - s_i <= h_i`` with ``s_i >= 0`` and cost
``rho_linear[i] * s_i + rho_quadratic[i] / 2 * s_i**2``. The linear weight makes the penalty
exact: when every row can hold and the multipliers stay below ``rho_linear``, all slacks are 0
and the status is ``solved``; otherwise ``solved_relaxed`` with ``result.slack`` reporting s.

The result carries ``x``, ``y`` (row multipliers), ``z`` (bound multipliers), ``slack``,
``status`` (a :class:`sqam_tools.Status`; ``str(status)`` gives e.g. ``"solved"``), ``info``
(iterations, active_set, max_slack, solve_time_ns, primal/dual residuals, objective) and the
working set (``active_set``, ``active_relaxed``) to warm-start the next, similar problem:
``solve_qp(..., warm_start=previous_result)``.

Capacity: at most ``QP_MAX_VARIABLES`` variables and ``QP_MAX_ROWS`` rows of G. Invalid input
(shapes, NaN/Inf, non-symmetric or non-positive-definite P, capacity) raises ``ValueError``.
"""
from __future__ import annotations

import numpy as np

from . import _core

QP_MAX_VARIABLES = _core.QP_MAX_VARIABLES
QP_MAX_ROWS = _core.QP_MAX_ROWS
QPResult = _core.QPResult
QPInfo = _core.QPInfo


def _warm(warm_start):
    if warm_start is None:
        return None
    if isinstance(warm_start, QPResult):
        return (np.asarray(warm_start.active_set), np.asarray(warm_start.active_relaxed))
    if isinstance(warm_start, tuple) and len(warm_start) == 2:
        return (np.asarray(warm_start[0], dtype=np.int64), np.asarray(warm_start[1], dtype=bool))
    return (np.asarray(warm_start, dtype=np.int64), np.zeros(np.size(warm_start), dtype=bool))


def solve_qp(
    P,
    q,
    G=None,
    h=None,
    lb=None,
    ub=None,
    soft=None,
    rho_linear=1e6,
    rho_quadratic=0.0,
    warm_start=None,
    max_iterations: int = 1000,
) -> QPResult:
    """Solve ``min 1/2 x'Px + q'x  s.t.  Gx <= h, lb <= x <= ub`` (soft rows may relax).

    ``rho_linear`` / ``rho_quadratic`` are scalars or per-row arrays (only soft rows read them).
    ``warm_start`` is a previous :class:`QPResult`, a ``(rows, relaxed)`` pair, or an array of
    row indices in the combined numbering (G rows, then upper bounds, then lower bounds).
    """
    if soft is not None:
        soft = np.asarray(soft, dtype=bool)
    return _core.solve_qp(
        P,
        q,
        G,
        h,
        lb,
        ub,
        soft,
        np.atleast_1d(np.asarray(rho_linear, dtype=float)),
        np.atleast_1d(np.asarray(rho_quadratic, dtype=float)),
        _warm(warm_start),
        int(max_iterations),
    )


def bench_qp(P, q, G, h, repeats: int = 1, warm: bool = False, max_iterations: int = 1000):
    """Solve a sequence of problems in C++ and time each solve (no Python overhead).

    ``P`` (K, n, n) or (n, n), ``q`` (K, n), ``G`` (K, m, n), ``h`` (K, m). Returns
    ``(ns, x, status, iterations)``: ns and iterations of shape (repeats, K), x (K, n) and
    status codes (K,) of the last pass. With ``warm`` each solve starts from the previous
    solve's working set (the controller's 1 kHz pattern).
    """
    return _core.bench_qp(P, q, G, h, int(repeats), bool(warm), int(max_iterations))
