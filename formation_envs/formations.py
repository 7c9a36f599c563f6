r"""Formation constraint functions :math:`F` with analytic derivatives.

:math:`F(\tilde x)` takes the robots' positions in the leader frame,
:math:`\tilde x_i = x_i - x_0` (a translating frame: it does not rotate with the
path), and is zero exactly on the desired formation (paper, Definition II.1).
Every formation is batched over a leading axis: positions ``x`` have shape
``(B, m, 2)`` [m], :meth:`Formation.value` returns ``(B,)``,
:meth:`Formation.gradient` returns :math:`\nabla F` ``(B, m, 2)`` and
:meth:`Formation.hvp` the Hessian-vector product
:math:`(\nabla^2 F)\,V` ``(B, m, 2)`` (used by the expert for the reference's
acceleration).

Available forms:

* :class:`RigidFormation` — the rigid-body form of Section IV,

  .. math::

      F = \sum_i \sum_{j \ne i} \frac{\tau_{ij}}{2}\big(\lVert\tilde x_i-\tilde x_j\rVert^2-d_{ij}^2\big)^2
          + \sum_i \frac{\tau_i}{2}\big(\lVert\tilde x_i\rVert^2-d_i^2\big)^2 ,

  of which :func:`example_iv1` (the paper's triangle) is a special case;
* :class:`OffsetFormation` — absolute offsets :math:`F=\sum_i w_i\lVert\tilde x_i-a_i\rVert^2`;
* :class:`CallableFormation` — any user-supplied :math:`F` with its gradient;
* :func:`preset` — either form built from a named shape (polygon, line, wedge, ...).

The computation is compiled: :func:`value_gradient` and :func:`hvp` evaluate one
configuration ``x (m, 2)`` (float64) of any formation, described to them by a
kind number and packed parameters (:attr:`Formation.kernel_args`); the
simulator's kernels call them directly and the batched methods above loop them
over ``B``. A rigid formation is a list of "edges" (robot pairs, or a robot and
the leader at the origin), each a term :math:`w_e(\lVert D_e\tilde x\rVert^2-d_e^2)^2`.
"""

from __future__ import annotations

import itertools
import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
from numba.extending import is_jitted

from . import validation as val
from .jit import (
    HVP_PROTOTYPE,
    HVP_SIGNATURE,
    VALUE_GRADIENT_PROTOTYPE,
    VALUE_GRADIENT_SIGNATURE,
    as_array,
    c_pow,
    call_hvp,
    call_value_gradient,
    kernel,
    python_callback,
    raise_callback_error,
    record_callback_error,
)

# Kinds of :func:`value_gradient` / :func:`hvp` (``Formation.kernel_args[0]``).
RIGID, OFFSET, NUMBA_CALLABLE, PYTHON_CALLABLE = range(4)
#: Relative step of the central difference that stands in for a missing ``hvp_fn``.
HVP_STEP = 1e-6

@kernel(inline=True)
def value_gradient(kind: int, ff: np.ndarray, fi: np.ndarray, x: np.ndarray,
                   grad: np.ndarray) -> float:
    r""":math:`F(\tilde x)`, and :math:`\nabla F` written into ``grad (m, 2)``.

    Rigid (``fi = (E, i_0, j_0, ..., i_{E-1}, j_{E-1})`` with ``j = -1`` for the leader,
    ``ff = (d_e^2..., w_e...)``):
    :math:`F = \sum_e w_e\,\epsilon_e^2`, :math:`\epsilon_e = \lVert r_e\rVert^2 - d_e^2`,
    :math:`r_e = \tilde x_i - \tilde x_j`, and :math:`\pm 4 w_e \epsilon_e r_e` into
    :math:`\nabla_i F` / :math:`\nabla_j F`. Offsets (``ff = (a (2m), w (m))``):
    :math:`F = \sum_i w_i\lVert\tilde x_i - a_i\rVert^2`,
    :math:`\nabla_i F = 2 w_i(\tilde x_i - a_i)`.
    """
    m = x.shape[0]
    if kind == RIGID:
        n_e = fi[0]
        for i in range(m):  # (a loop: a slice assignment calls memset)
            grad[i, 0] = grad[i, 1] = 0.0
        value = 0.0
        for e in range(n_e):
            i, j = fi[1 + 2 * e], fi[2 + 2 * e]
            rx, ry = x[i, 0], x[i, 1]
            if j >= 0:
                rx, ry = rx - x[j, 0], ry - x[j, 1]
            err = rx * rx + ry * ry - ff[e]
            w = ff[n_e + e]
            value += w * (err * err)
            coef = 4.0 * w * err
            grad[i, 0] += coef * rx
            grad[i, 1] += coef * ry
            if j >= 0:
                grad[j, 0] -= coef * rx
                grad[j, 1] -= coef * ry
        return value
    if kind == OFFSET:
        value = 0.0
        for i in range(m):
            w = ff[2 * m + i]
            rx, ry = x[i, 0] - ff[2 * i], x[i, 1] - ff[2 * i + 1]
            value += w * (rx * rx + ry * ry)
            grad[i, 0] = 2.0 * w * rx
            grad[i, 1] = 2.0 * w * ry
        return value
    # NUMBA_CALLABLE or PYTHON_CALLABLE: fi = (address of value_gradient, address of hvp or 0)
    return call_value_gradient(fi[0], m, x, grad)


@kernel(inline=True)
def hvp(kind: int, ff: np.ndarray, fi: np.ndarray, x: np.ndarray, v: np.ndarray,
        out: np.ndarray, shifted: np.ndarray, g_plus: np.ndarray) -> None:
    r"""Hessian-vector product :math:`(\nabla^2F(\tilde x))\,v` into ``out (m, 2)``.

    Rigid: the directional derivative of the gradient,
    :math:`\pm 4 w_e(\dot\epsilon_e r_e + \epsilon_e\,\delta_e)` with
    :math:`\delta_e = v_i - v_j`, :math:`\dot\epsilon_e = 2\,r_e\cdot\delta_e`.
    Offsets: :math:`2 w_i v_i`. User formations without an ``hvp_fn``: the central
    difference :math:`(\nabla F(\tilde x + h\hat v) - \nabla F(\tilde x - h\hat v))
    \lVert v\rVert / 2h`, :math:`h = 10^{-6}(1 + \max|\tilde x|)` (``shifted``,
    ``g_plus``: scratch ``(m, 2)``).
    """
    m = x.shape[0]
    if kind == RIGID:
        n_e = fi[0]
        for i in range(m):
            out[i, 0] = out[i, 1] = 0.0
        for e in range(n_e):
            i, j = fi[1 + 2 * e], fi[2 + 2 * e]
            rx, ry, dx, dy = x[i, 0], x[i, 1], v[i, 0], v[i, 1]
            if j >= 0:
                rx, ry, dx, dy = rx - x[j, 0], ry - x[j, 1], dx - v[j, 0], dy - v[j, 1]
            err = rx * rx + ry * ry - ff[e]
            err_dot = 2.0 * (rx * dx + ry * dy)
            coef = 4.0 * ff[n_e + e]
            hx = coef * (err_dot * rx + err * dx)
            hy = coef * (err_dot * ry + err * dy)
            out[i, 0] += hx
            out[i, 1] += hy
            if j >= 0:
                out[j, 0] -= hx
                out[j, 1] -= hy
        return
    if kind == OFFSET:
        for i in range(m):
            out[i, 0] = 2.0 * ff[2 * m + i] * v[i, 0]
            out[i, 1] = 2.0 * ff[2 * m + i] * v[i, 1]
        return
    if fi[1] != 0:  # the user's hvp_fn, through its C callback
        call_hvp(fi[1], m, x, v, out)
        return
    vnorm, size = 0.0, 0.0
    for i in range(m):
        vnorm += v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1]
        size = max(size, abs(x[i, 0]), abs(x[i, 1]))
    vnorm = math.sqrt(vnorm)
    step = HVP_STEP * (1.0 + size) / vnorm if vnorm > 0.0 else 0.0
    for i in range(m):
        for c in range(2):
            shifted[i, c] = x[i, c] + step * v[i, c]
    call_value_gradient(fi[0], m, shifted, g_plus)
    for i in range(m):
        for c in range(2):
            shifted[i, c] = x[i, c] - step * v[i, c]
    call_value_gradient(fi[0], m, shifted, out)
    inv = 1.0 / (2.0 * step) if step > 0.0 else 0.0
    for i in range(m):
        for c in range(2):
            out[i, c] = (g_plus[i, c] - out[i, c]) * inv


@kernel
def _value_gradient_batch(kind: int, ff: np.ndarray, fi: np.ndarray, x: np.ndarray,
                          value: np.ndarray, grad: np.ndarray) -> None:
    for b in range(x.shape[0]):
        value[b] = value_gradient(kind, ff, fi, x[b], grad[b])


@kernel
def _hvp_batch(kind: int, ff: np.ndarray, fi: np.ndarray, x: np.ndarray, v: np.ndarray,
               out: np.ndarray, scratch: np.ndarray) -> None:
    for b in range(x.shape[0]):
        hvp(kind, ff, fi, x[b], v[b], out[b], scratch[0], scratch[1])


@kernel(inline=True)
def hessian_into(kind: int, ff: np.ndarray, fi: np.ndarray, x: np.ndarray, h: np.ndarray,
                 v: np.ndarray, col: np.ndarray, shifted: np.ndarray, g_plus: np.ndarray) -> None:
    r"""The dense Hessian :math:`\nabla^2 F(\tilde x)` ``(2m, 2m)`` into ``h``, column ``c``
    being :func:`hvp` along the ``c``-th unit vector, then symmetrised as
    :math:`\tfrac12(H + H^T)`. ``v``, ``col``, ``shifted``, ``g_plus``: scratch ``(m, 2)``."""
    m = x.shape[0]
    n = 2 * m
    for c in range(n):
        for i in range(m):
            v[i, 0] = v[i, 1] = 0.0
        v[c // 2, c % 2] = 1.0
        hvp(kind, ff, fi, x, v, col, shifted, g_plus)
        for r in range(n):
            h[r, c] = col[r // 2, r % 2]
    for r in range(n):
        for c in range(r + 1, n):
            h[r, c] = h[c, r] = 0.5 * (h[r, c] + h[c, r])


@kernel(nrt=True)
def stiffness_of(kind: int, ff: np.ndarray, fi: np.ndarray, x: np.ndarray) -> float:
    """The largest eigenvalue of :func:`hessian_into` at ``x (m, 2)`` (LAPACK's ``dsyevd``
    through numba, the routine and library ``numpy.linalg.eigvalsh`` calls)."""
    m = x.shape[0]
    h = np.empty((2 * m, 2 * m))
    scratch = np.empty((4, m, 2))
    hessian_into(kind, ff, fi, x, h, scratch[0], scratch[1], scratch[2], scratch[3])
    return np.linalg.eigvalsh(h).max()


@kernel(inline=True)
def point_distances(points: np.ndarray, d: np.ndarray, dl: np.ndarray) -> None:
    """Distances [m] between the points ``(m, 2)`` into ``d (m, m)`` and from the leader
    (the origin) into ``dl (m,)``, rounded as ``numpy.linalg.norm(..., axis=-1)`` rounds."""
    m = points.shape[0]
    for i in range(m):
        for j in range(m):
            dx, dy = points[i, 0] - points[j, 0], points[i, 1] - points[j, 1]
            d[i, j] = math.sqrt(dx * dx + dy * dy)
        dl[i] = math.sqrt(points[i, 0] * points[i, 0] + points[i, 1] * points[i, 1])


@kernel(inline=True)
def pack_rigid(d: np.ndarray, w: np.ndarray, dl: np.ndarray, wl: np.ndarray, ff: np.ndarray,
               fi: np.ndarray) -> int:
    """A rigid formation's edges (:attr:`RigidFormation.kernel_args`) into ``ff``
    (``d_e^2``, then ``w_e``) and ``fi`` (``E``, then ``i, j`` per edge): the pairs ``i < j``
    with ``w_ij > 0`` in row order, then robot ``i`` and the leader (``j = -1``) where
    ``wl_i > 0``, with weight ``wl_i / 2``. Returns ``E``; ``ff``, ``fi`` must hold
    ``2 E`` and ``1 + 2 E`` entries."""
    m = d.shape[0]
    n_e = 0
    for i in range(m):
        for j in range(i + 1, m):
            if w[i, j] > 0:
                n_e += 1
        if wl[i] > 0:
            n_e += 1
    fi[0] = n_e
    e = 0
    for i in range(m):
        for j in range(i + 1, m):
            if w[i, j] > 0:
                ff[e], ff[n_e + e] = d[i, j] * d[i, j], w[i, j]
                fi[1 + 2 * e], fi[2 + 2 * e] = i, j
                e += 1
    for i in range(m):
        if wl[i] > 0:
            ff[e], ff[n_e + e] = dl[i] * dl[i], 0.5 * wl[i]
            fi[1 + 2 * e], fi[2 + 2 * e] = i, -1
            e += 1
    return n_e


@kernel(nrt=True)
def rigid_weight(points: np.ndarray, target_stiffness: float, leader_ratio: float) -> float:
    """The pair weight ``k`` that gives the rigid formation of ``points (m, 2)`` (pair weights
    ``k``, leader weights ``leader_ratio k``) the Hessian's largest eigenvalue
    ``target_stiffness`` at ``points``: ``target / stiffness`` of the weights ``1`` and
    ``leader_ratio`` (the stiffness scales with the weights)."""
    m = points.shape[0]
    d, w = np.empty((m, m)), np.ones((m, m))
    dl, wl = np.empty(m), np.full(m, leader_ratio)
    for i in range(m):
        w[i, i] = 0.0
    point_distances(points, d, dl)
    n_max = m * (m - 1) // 2 + m
    ff, fi = np.empty(2 * n_max), np.empty(1 + 2 * n_max, dtype=np.int64)
    n_e = pack_rigid(d, w, dl, wl, ff, fi)
    return target_stiffness / stiffness_of(RIGID, ff[:2 * n_e], fi[:1 + 2 * n_e], points)


@kernel(inline=True)
def _block_sum(a: np.ndarray, lo: int, n: int) -> float:
    """``sum(a[lo:lo + n])`` of at most 128 entries in numpy's order (8 interleaved
    accumulators from 8 entries on)."""
    if n < 8:
        total = 0.0
        for i in range(lo, lo + n):
            total += a[i]
        return total
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - n % 8:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    total = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        total += a[lo + i]
        i += 1
    return total


@kernel(nrt=True)
def pairwise_sum(a: np.ndarray, lo: int, n: int) -> float:
    """``sum(a[lo:lo + n])`` in numpy's order (``numpy.sum``'s pairwise summation: runs of
    more than 128 entries split in halves at a multiple of 8, recursively, the halves' sums
    added). The recursion runs on an explicit stack (numba cannot cache recursive
    functions), allocated only for more than 128 entries."""
    if n <= 128:
        return _block_sum(a, lo, n)
    # frames (start, count, state, left sum): state 0 = split me, 1 = left done
    frames, sums = np.empty((128, 3), dtype=np.int64), np.empty(128)
    frames[0, 0], frames[0, 1], frames[0, 2] = lo, n, 0
    top, result = 0, 0.0
    while top >= 0:
        start, count, state = frames[top, 0], frames[top, 1], frames[top, 2]
        half = count // 2
        half -= half % 8
        if state == 0 and count <= 128:
            result = _block_sum(a, start, count)
            top -= 1
        elif state == 0:  # descend into the left half
            frames[top, 2] = 1
            top += 1
            frames[top, 0], frames[top, 1], frames[top, 2] = start, half, 0
            continue
        elif state == 1:  # left half summed: descend into the right half
            sums[top] = result
            frames[top, 2] = 2
            top += 1
            frames[top, 0], frames[top, 1], frames[top, 2] = start + half, count - half, 0
            continue
        else:  # both halves summed
            result = sums[top] + result
            top -= 1
    return result


@kernel(inline=True)
def rigid_error_unit(ff: np.ndarray, n_e: int, s: float, terms: np.ndarray) -> float:
    r""":math:`((1+s)^2-1)^2\sum_e w_e d_e^4` (:meth:`RigidFormation.scaled_value`) of the
    packed edges ``ff``; ``terms``: scratch of ``n_e`` floats."""
    for e in range(n_e):
        terms[e] = ff[n_e + e] * (ff[e] * ff[e])
    grow = c_pow(c_pow(1.0 + s, 2.0) - 1.0, 2.0)
    return grow * pairwise_sum(terms, 0, n_e)


def _as_batch(x: np.ndarray, m: int, name: str = "x") -> np.ndarray:
    x = np.asarray(x)
    if x.ndim != 3 or x.shape[1:] != (m, 2):
        raise ValueError(f"{name}: expected shape (B, {m}, 2), got {x.shape}")
    return np.ascontiguousarray(x, dtype=np.float64)


def _result_dtype(x: np.ndarray) -> np.dtype:
    dtype = np.asarray(x).dtype
    return dtype if dtype in (np.float32, np.float64) else np.dtype(np.float64)


class Formation(ABC):
    """Base class: a formation constraint function of ``m`` planar points.

    Every method accepts float64 or float32 positions, computes in float64 (the
    kernels) and returns the dtype of its input.
    """

    m: int

    @property
    @abstractmethod
    def kernel_args(self) -> tuple[int, np.ndarray, np.ndarray]:
        """``(kind, float parameters, int parameters)`` describing ``F`` to :func:`value_gradient`."""

    def value_and_gradient(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(F (B,), grad F (B, m, 2))`` at leader-frame positions ``x`` ``(B, m, 2)`` [m]."""
        dtype = _result_dtype(x)
        x = _as_batch(x, self.m)
        value, grad = np.empty(x.shape[0]), np.empty_like(x)
        _value_gradient_batch(*self.kernel_args, x, value, grad)
        raise_callback_error()
        return value.astype(dtype, copy=False), grad.astype(dtype, copy=False)

    def hvp(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Hessian-vector product :math:`(\\nabla^2F(x))\\,v`, shape ``(B, m, 2)``."""
        dtype = _result_dtype(x)
        x, v = _as_batch(x, self.m), _as_batch(v, self.m, "v")
        if v.shape != x.shape:
            raise ValueError(f"v: expected shape {x.shape}, got {v.shape}")
        out = np.empty_like(x)
        _hvp_batch(*self.kernel_args, x, v, out, np.empty((2, self.m, 2)))
        raise_callback_error()
        return out.astype(dtype, copy=False)

    def value(self, x: np.ndarray) -> np.ndarray:
        """``F(x)``, shape ``(B,)``."""
        return self.value_and_gradient(x)[0]

    def gradient(self, x: np.ndarray) -> np.ndarray:
        """:math:`\\nabla F(x)`, shape ``(B, m, 2)``."""
        return self.value_and_gradient(x)[1]

    @property
    def scale(self) -> float:
        """A characteristic size of the formation [m] (for plots and tolerances)."""
        return 1.0

    @abstractmethod
    def scaled_value(self, s: float) -> float:
        r""":math:`F` of the desired shape scaled uniformly by :math:`1 + s` about the leader.

        The reward's formation term divides :math:`F(x - x_0)` by this value (with
        ``s = rewards.formation_scale``), which makes the formation error dimensionless and
        the same for every formation: error 1 means "as far off as the shape grown by
        :math:`100\,s` %".
        """


# ----------------------------------------------------------------------------------------------
# Rigid-body form (Section IV)
# ----------------------------------------------------------------------------------------------

#: Relative tolerance of the realisability checks on distances.
REALISABILITY_TOL = 1e-3


def _check_realisable(m: int, dist: np.ndarray, known: np.ndarray) -> None:
    """Refuse distance sets that no planar point set can realise.

    ``dist``/``known`` are ``(n, n)`` over the robots and, as the last node, the
    leader. Checks the triangle inequality on every fully specified triple and,
    when every distance is specified, that the points embed in the plane
    (classical multidimensional scaling: the Gram matrix must be positive
    semidefinite of rank <= 2).
    """
    n = dist.shape[0]
    scale = max(float(dist.max()), 1e-12)
    tol = REALISABILITY_TOL * scale

    def label(i: int) -> str:
        return "leader" if i == m else f"robot {i}"

    for a, b, c in itertools.combinations(range(n), 3):
        if known[a, b] and known[b, c] and known[a, c]:
            for (p, q), r in (((a, b), c), ((b, c), a), ((a, c), b)):
                if dist[p, q] > dist[p, r] + dist[r, q] + tol:
                    raise ValueError(
                        "formation: distances violate the triangle inequality: "
                        f"d({label(p)}, {label(q)}) = {dist[p, q]:.4g} > "
                        f"d({label(p)}, {label(r)}) + d({label(r)}, {label(q)}) = "
                        f"{dist[p, r] + dist[r, q]:.4g}; no point set realises this shape"
                    )
    off = ~np.eye(n, dtype=bool)
    if np.all(known[off]) and n >= 3:
        sq = dist**2
        j = np.eye(n) - 1.0 / n
        gram = -0.5 * j @ sq @ j
        eig = np.linalg.eigvalsh(gram)
        tol_g = REALISABILITY_TOL * scale**2 * n
        if eig[0] < -tol_g or np.sum(eig > tol_g) > 2:
            raise ValueError(
                "formation: the specified distances cannot be realised by points in the "
                f"plane (Gram eigenvalues {np.round(eig, 6).tolist()}: need >= 0 and at most 2 "
                "nonzero); check distances and leader_distances"
            )


@dataclass(frozen=True)
class RigidFormation(Formation):
    r"""The rigid-body formation of Section IV (orientation free).

    .. math::

        F(\tilde x) = \sum_{i<j} \tau_{ij}\big(\lVert\tilde x_i-\tilde x_j\rVert^2-d_{ij}^2\big)^2
                    + \sum_i \frac{\tau_i}{2}\big(\lVert\tilde x_i\rVert^2-d_i^2\big)^2

    (the paper's double sum over ordered pairs with weight :math:`\tau_{ij}/2`
    counts each unordered pair twice). Gradient:

    .. math::

        \nabla_i F = 4\sum_{j\ne i}\tau_{ij} e_{ij}(\tilde x_i-\tilde x_j) + 2\tau_i q_i \tilde x_i,
        \quad e_{ij}=\lVert\tilde x_i-\tilde x_j\rVert^2-d_{ij}^2,\; q_i=\lVert\tilde x_i\rVert^2-d_i^2.

    Pairs with :math:`\tau_{ij} = 0` are left out of the computation. The
    distances must describe a realisable planar shape (checked where the given
    distances fully specify a triangle or the whole point set).

    Args:
        distances: ``(m, m)`` symmetric inter-robot distances :math:`d_{ij}` [m].
        weights: ``(m, m)`` symmetric weights :math:`\tau_{ij} \ge 0` [1/m^2 ... dimensionless].
        leader_distances: ``(m,)`` robot-to-leader distances :math:`d_i` [m].
        leader_weights: ``(m,)`` weights :math:`\tau_i \ge 0`.
    """

    distances: tuple[tuple[float, ...], ...]
    weights: tuple[tuple[float, ...], ...]
    leader_distances: tuple[float, ...]
    leader_weights: tuple[float, ...]
    m: int = field(init=False)
    _edges: np.ndarray = field(init=False, repr=False, compare=False)
    _d2e: np.ndarray = field(init=False, repr=False, compare=False)
    _we: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        d = val.array("formation.distances", self.distances, (None, None))
        m = d.shape[0]
        if m < 1 or d.shape != (m, m):
            raise ValueError(f"formation.distances: expected a square (m, m) array, got {d.shape}")
        w = val.array("formation.weights", self.weights, (m, m))
        dl = val.array("formation.leader_distances", self.leader_distances, (m,))
        wl = val.array("formation.leader_weights", self.leader_weights, (m,))
        for name, arr in (("distances", d), ("weights", w), ("leader_distances", dl),
                          ("leader_weights", wl)):
            if np.any(arr < 0):
                raise ValueError(f"formation.{name}: entries must be >= 0")
        off = ~np.eye(m, dtype=bool)
        if not np.allclose(d, d.T, rtol=0, atol=1e-12) or not np.array_equal(w, w.T):
            raise ValueError("formation.distances / formation.weights: must be symmetric")
        if not (np.any(w[off] > 0) or np.any(wl > 0)):
            raise ValueError("formation.weights / formation.leader_weights: at least one must be > 0")
        known = np.zeros((m + 1, m + 1), dtype=bool)
        known[:m, :m] = (w > 0) & off
        known[:m, m] = known[m, :m] = wl > 0
        full = np.zeros((m + 1, m + 1))
        full[:m, :m] = d
        full[:m, m] = full[m, :m] = dl
        if np.any(wl > 0):
            _check_realisable(m, full, known)
        else:
            _check_realisable(m, d, known[:m, :m])
        # Every term is an "edge" e: a robot pair i-j, or robot i and the leader at the origin
        # (j = -1), with target squared length d_e^2 and weight w_e:
        # F = sum_e w_e (|x_i - x_j|^2 - d_e^2)^2. Pairs: w_e = tau_ij; leader terms: tau_i / 2.
        n_max = m * (m - 1) // 2 + m
        ff, fi = np.empty(2 * n_max), np.empty(1 + 2 * n_max, dtype=np.int64)
        n_e = pack_rigid(np.ascontiguousarray(d), np.ascontiguousarray(w), dl, wl, ff, fi)
        for name, value in (
            ("distances", val.as_tuple(d)), ("weights", val.as_tuple(w)),
            ("leader_distances", val.as_tuple(dl)), ("leader_weights", val.as_tuple(wl)),
            ("m", m), ("_edges", fi[1:1 + 2 * n_e].reshape(-1, 2)),
            ("_d2e", ff[:n_e].copy()), ("_we", ff[n_e:2 * n_e].copy()),
        ):
            object.__setattr__(self, name, value)

    @property
    def kernel_args(self) -> tuple[int, np.ndarray, np.ndarray]:
        cache = self.__dict__.setdefault("_kernel_cache", {})
        if "args" not in cache:
            fi = np.concatenate([[self._edges.shape[0]], self._edges.reshape(-1)]).astype(np.int64)
            cache["args"] = (RIGID, np.concatenate([self._d2e, self._we]), fi)
        return cache["args"]

    @classmethod
    def from_points(
        cls, points: np.ndarray, pair_weight: float = 1.0, leader_weight: float = 2.0
    ) -> RigidFormation:
        """The rigid formation whose zero set contains ``points`` ``(m, 2)`` (leader at the origin).

        All pairs get weight ``pair_weight`` and every robot-leader term
        ``leader_weight`` (``0`` leaves the formation free to drift off the leader).
        """
        pts = val.array("formation.points", points, (None, 2))
        m = pts.shape[0]
        pair_weight = val.nonnegative("formation.pair_weight", pair_weight)
        leader_weight = val.nonnegative("formation.leader_weight", leader_weight)
        dist, leader_dist = np.empty((m, m)), np.empty(m)
        point_distances(np.ascontiguousarray(pts), dist, leader_dist)
        w = np.full((m, m), pair_weight)
        np.fill_diagonal(w, 0.0)
        return cls(
            distances=val.as_tuple(dist),
            weights=val.as_tuple(w),
            leader_distances=val.as_tuple(leader_dist),
            leader_weights=val.as_tuple(np.full(m, leader_weight)),
        )

    @property
    def scale(self) -> float:
        return float(max(np.sqrt(self._d2e.max(initial=0.0)), 1e-3))

    def scaled_value(self, s: float) -> float:
        r"""Every edge error becomes :math:`e_e = ((1+s)^2 - 1)\,d_e^2`, so
        :math:`F = ((1+s)^2-1)^2\sum_e w_e d_e^4`."""
        n_e = self._d2e.size
        return float(rigid_error_unit(self.kernel_args[1], n_e, float(s), np.empty(n_e)))


def example_iv1() -> RigidFormation:
    r"""The paper's Example IV.1: equilateral triangle of side 1 centred on the leader.

    .. math::

        F = \sum_{(i,j)} (\lVert\tilde x_i-\tilde x_j\rVert^2 - 1)^2
          + \sum_i (\lVert\tilde x_i\rVert^2 - 1/3)^2

    i.e. :class:`RigidFormation` with :math:`d_{ij}=1, \tau_{ij}=1,
    d_i=1/\sqrt3, \tau_i=2`.
    """
    ones = np.ones((3, 3)) - np.eye(3)
    return RigidFormation(
        distances=val.as_tuple(ones),
        weights=val.as_tuple(ones),
        leader_distances=(math.sqrt(1.0 / 3.0),) * 3,
        leader_weights=(2.0, 2.0, 2.0),
    )


# ----------------------------------------------------------------------------------------------
# Absolute offsets
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class OffsetFormation(Formation):
    r"""Absolute offsets :math:`F = \sum_i w_i \lVert\tilde x_i - a_i\rVert^2`.

    Strictly convex with a single zero (shape *and* orientation fixed, in the
    non-rotating leader frame). :math:`\nabla_i F = 2 w_i(\tilde x_i - a_i)`,
    :math:`(\nabla^2F)V = 2 w_i V_i`.

    Args:
        offsets: ``(m, 2)`` desired positions :math:`a_i` relative to the leader [m].
        weights: ``(m,)`` weights :math:`w_i > 0`; defaults to ones.
    """

    offsets: tuple[tuple[float, float], ...]
    weights: tuple[float, ...] | None = None
    m: int = field(init=False)
    _a: np.ndarray = field(init=False, repr=False, compare=False)
    _w: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        a = val.array("formation.offsets", self.offsets, (None, 2))
        m = a.shape[0]
        if m < 1:
            raise ValueError("formation.offsets: need at least one robot")
        w = np.ones(m) if self.weights is None else val.array("formation.weights", self.weights, (m,))
        if np.any(w <= 0):
            raise ValueError("formation.weights: every weight must be > 0")
        object.__setattr__(self, "offsets", val.as_tuple(a))
        object.__setattr__(self, "weights", val.as_tuple(w))
        object.__setattr__(self, "m", m)
        object.__setattr__(self, "_a", a)
        object.__setattr__(self, "_w", w)

    @property
    def kernel_args(self) -> tuple[int, np.ndarray, np.ndarray]:
        cache = self.__dict__.setdefault("_kernel_cache", {})
        if "args" not in cache:
            cache["args"] = (OFFSET, np.concatenate([self._a.reshape(-1), self._w]),
                             np.zeros(1, dtype=np.int64))
        return cache["args"]

    @property
    def scale(self) -> float:
        return float(max(np.linalg.norm(self._a, axis=1).max(), 1e-3))

    def scaled_value(self, s: float) -> float:
        r""":math:`\tilde x_i = (1+s)a_i` gives :math:`F = s^2\sum_i w_i\lVert a_i\rVert^2`
        (floored at the value of a shift by ``s * scale`` for offsets all at the leader)."""
        a2 = float(np.sum(self._w * np.sum(self._a**2, axis=1)))
        floor = float(np.sum(self._w)) * (s * self.scale) ** 2
        return max(s * s * a2, floor)


# ----------------------------------------------------------------------------------------------
# User-supplied F
# ----------------------------------------------------------------------------------------------

FormationFunction = Callable[[np.ndarray], np.ndarray]


def _compile_formation(value_fn: Callable, gradient_fn: Callable,
                       hvp_fn: Callable | None) -> tuple[Any, Any]:
    """C callbacks (:data:`~formation_envs.jit.VALUE_GRADIENT_SIGNATURE`,
    :data:`~formation_envs.jit.HVP_SIGNATURE`) of numba-compiled per-configuration functions."""

    @numba.cfunc(VALUE_GRADIENT_SIGNATURE)
    def value_gradient_callback(m, x_ptr, grad_ptr):  # pragma: no cover - compiled
        x = numba.carray(x_ptr, (m, 2))
        grad = numba.carray(grad_ptr, (m, 2))
        grad[:, :] = gradient_fn(x)
        return value_fn(x)

    if hvp_fn is None:
        return value_gradient_callback, None

    @numba.cfunc(HVP_SIGNATURE)
    def hvp_callback(m, x_ptr, v_ptr, out_ptr):  # pragma: no cover - compiled
        out = numba.carray(out_ptr, (m, 2))
        out[:, :] = hvp_fn(numba.carray(x_ptr, (m, 2)), numba.carray(v_ptr, (m, 2)))

    return value_gradient_callback, hvp_callback


@dataclass(frozen=True)
class CallableFormation(Formation):
    r"""A user-supplied formation function with its gradient.

    Two kinds of functions are accepted (all of one kind):

    * **numba-compiled** (``@numba.njit``) functions of *one configuration*:
      ``value_fn(x (m, 2)) -> float``, ``gradient_fn(x) -> (m, 2)`` and optionally
      ``hvp_fn(x, v) -> (m, 2)``. The simulator's kernels call them through C
      callbacks at full speed (compiled once per process, about 0.5 s);
    * **plain Python** *vectorised* functions: ``value_fn(x (B, m, 2)) -> (B,)``,
      ``gradient_fn(x) -> (B, m, 2)``, ``hvp_fn(x, v) -> (B, m, 2)``. The kernels call
      them through ``ctypes`` callbacks with ``B = 1`` (a few µs per call, about seven
      per env and step: fine for experiments, slow for large batches; the simulator
      then uses one thread).

    Args:
        m: Number of robots.
        value_fn: :math:`F \ge 0`.
        gradient_fn: :math:`\nabla F`.
        hvp_fn: Optional :math:`(x, v) \mapsto (\nabla^2 F) v`. Without it the
            Hessian-vector product (needed only for the reference's
            acceleration) is a central difference of ``gradient_fn`` along ``v``
            (:func:`hvp`).
        check_gradient: Compare ``gradient_fn`` with central finite differences
            of ``value_fn`` at construction and refuse a mismatch.
        scale: Characteristic size [m] (used for the probe points).
        error_unit: The value of :math:`F` that counts as formation error 1 in the
            reward (:meth:`scaled_value`, which cannot be derived for an arbitrary
            :math:`F`); ``None``: ``s²`` times the mean of :math:`F` at the construction
            probes (random positions of size ``scale``), a rough stand-in: pass it.
    """

    m: int
    value_fn: FormationFunction
    gradient_fn: FormationFunction
    hvp_fn: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
    check_gradient: bool = True
    scale: float = 1.0
    error_unit: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "m", val.integer("formation.m", self.m, low=1))
        object.__setattr__(self, "scale", val.positive("formation.scale", self.scale))
        if self.error_unit is not None:
            object.__setattr__(self, "error_unit", val.positive("formation.error_unit",
                                                                self.error_unit))
        for name in ("value_fn", "gradient_fn"):
            if not callable(getattr(self, name)):
                raise ValueError(f"formation.{name}: expected a callable")
        if self.hvp_fn is not None and not callable(self.hvp_fn):
            raise ValueError("formation.hvp_fn: expected a callable or None")
        funcs = [f for f in (self.value_fn, self.gradient_fn, self.hvp_fn) if f is not None]
        if len({is_jitted(f) for f in funcs}) > 1:
            raise ValueError("formation.value_fn / gradient_fn / hvp_fn: either all "
                             "numba-compiled or all plain Python callables")
        rng = np.random.default_rng(12345)
        x = rng.normal(scale=self.scale, size=(4, self.m, 2))
        v = rng.normal(size=x.shape)
        if self.compiled:
            self._check_compiled(x[0], v[0])
        try:
            f, g = self.value_and_gradient(x)
        except Exception as exc:
            raise ValueError(f"formation: evaluating the user-supplied functions failed: {exc}") from exc
        if f.shape != (4,) or g.shape != x.shape:
            raise ValueError(
                "formation: user functions must return F of shape (B,) and gradients of shape "
                f"(B, m, 2); got {f.shape}, {g.shape} for B = 4, m = {self.m}"
            )
        try:
            hv = self.hvp(x, v)
        except Exception as exc:
            raise ValueError(f"formation: evaluating the user-supplied functions failed: {exc}") from exc
        if hv.shape != x.shape:
            raise ValueError(f"formation: hvp_fn must return shape (B, m, 2); got {hv.shape} "
                             f"for B = 4, m = {self.m}")
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(g)) and np.all(f >= 0)):
            raise ValueError("formation: F must be finite and >= 0, its gradient finite")
        object.__setattr__(self, "_probe_value", float(np.mean(f)))
        if val.boolean("formation.check_gradient", self.check_gradient):
            fd = finite_difference_gradient(self.value, x)
            err = np.abs(fd - g).max() / max(np.abs(fd).max(), 1e-8)
            if err > 1e-4:
                raise ValueError(
                    f"formation.gradient_fn: disagrees with finite differences of value_fn "
                    f"(relative error {err:.2e} > 1e-4)"
                )

    def _check_compiled(self, x: np.ndarray, v: np.ndarray) -> None:
        """Call the numba functions from Python once: shapes, before compiling callbacks."""
        m = self.m
        try:
            value = np.asarray(self.value_fn(x))
            grad = np.asarray(self.gradient_fn(x))
            hv = None if self.hvp_fn is None else np.asarray(self.hvp_fn(x, v))
        except Exception as exc:
            raise ValueError(f"formation: evaluating the user-supplied functions failed: {exc}") from exc
        if value.shape != () or grad.shape != (m, 2) or (hv is not None and hv.shape != (m, 2)):
            raise ValueError(
                "formation: numba-compiled functions take one configuration x (m, 2) and "
                f"return F (a number), the gradient and hvp (m, 2); got shapes {value.shape}, "
                f"{grad.shape}{'' if hv is None else ', ' + str(hv.shape)} for m = {m}"
            )

    @property
    def compiled(self) -> bool:
        """Whether the functions are numba-compiled (the kernels' fast path)."""
        return is_jitted(self.value_fn)

    @property
    def kernel_args(self) -> tuple[int, np.ndarray, np.ndarray]:
        cache = self.__dict__.setdefault("_kernel_cache", {})
        if "args" not in cache:
            if self.compiled:
                callbacks = _compile_formation(self.value_fn, self.gradient_fn, self.hvp_fn)
                cache["callbacks"] = callbacks  # keeps the C functions alive
                addresses = [0 if c is None else c.address for c in callbacks]
                cache["args"] = (NUMBA_CALLABLE, np.zeros(1), np.array(addresses, dtype=np.int64))
            else:
                vg, vg_address = python_callback(VALUE_GRADIENT_PROTOTYPE, self._value_gradient_cb)
                hv, hv_address = (None, 0) if self.hvp_fn is None else python_callback(
                    HVP_PROTOTYPE, self._hvp_cb)
                cache["callbacks"] = (vg, hv)  # keeps the C functions alive
                cache["args"] = (PYTHON_CALLABLE, np.zeros(1),
                                 np.array([vg_address, hv_address], dtype=np.int64))
        return cache["args"]

    def _value_gradient_cb(self, m: int, x_ptr: Any, grad_ptr: Any) -> float:
        """C callback of Python functions (:data:`~formation_envs.jit.VALUE_GRADIENT_PROTOTYPE`)."""
        grad = as_array(grad_ptr, (m, 2))
        try:
            x = as_array(x_ptr, (m, 2))[None]
            grad[...] = np.asarray(self.gradient_fn(x), dtype=np.float64).reshape(m, 2)
            return float(np.asarray(self.value_fn(x), dtype=np.float64).reshape(1)[0])
        except BaseException as exc:  # re-raised once the kernel returns
            record_callback_error(exc)
            grad[...] = np.nan
            return math.nan

    def _hvp_cb(self, m: int, x_ptr: Any, v_ptr: Any, out_ptr: Any) -> None:
        """C callback of a Python ``hvp_fn`` (:data:`~formation_envs.jit.HVP_PROTOTYPE`)."""
        out = as_array(out_ptr, (m, 2))
        try:
            x, v = as_array(x_ptr, (m, 2))[None], as_array(v_ptr, (m, 2))[None]
            out[...] = np.asarray(self.hvp_fn(x, v), dtype=np.float64).reshape(m, 2)
        except BaseException as exc:  # re-raised once the kernel returns
            record_callback_error(exc)
            out[...] = np.nan

    def scaled_value(self, s: float) -> float:
        if self.error_unit is not None:
            return float(self.error_unit)
        return max(s * s * self._probe_value, 1e-300)

    def value_and_gradient(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.compiled:
            return super().value_and_gradient(x)
        dtype = _result_dtype(x)
        f = np.asarray(self.value_fn(x), dtype=dtype)
        g = np.asarray(self.gradient_fn(x), dtype=dtype)
        return f, g

    def hvp(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        if self.hvp_fn is not None and not self.compiled:
            return np.asarray(self.hvp_fn(x, v), dtype=_result_dtype(x))
        return super().hvp(x, v)

    def __getstate__(self) -> dict[str, Any]:
        # the C callbacks belong to this process
        return {k: v for k, v in self.__dict__.items() if k != "_kernel_cache"}


def hessian(formation: Formation, x: np.ndarray) -> np.ndarray:
    """Dense Hessian ``(2m, 2m)`` of ``formation`` at one configuration ``x`` ``(m, 2)``,
    assembled column by column from the compiled :func:`hvp` (:func:`hessian_into`)."""
    x = _as_batch(np.asarray(x)[None], formation.m)[0]
    h = np.empty((x.size, x.size))
    hessian_into(*formation.kernel_args, x, h, *np.empty((4, formation.m, 2)))
    raise_callback_error()
    return h


def stiffness(formation: Formation, x: np.ndarray) -> float:
    """Largest Hessian eigenvalue of ``formation`` at ``x`` ``(m, 2)`` (:func:`stiffness_of`).

    The reference dynamics are a gradient flow, so ``c * dt * stiffness`` must stay
    below RK4's real-axis stability limit (about 2.78) for one substep to descend.
    """
    x = _as_batch(np.asarray(x)[None], formation.m)[0]
    value = float(stiffness_of(*formation.kernel_args, x))
    raise_callback_error()
    return value


def finite_difference_gradient(
    value: FormationFunction, x: np.ndarray, h: float = 1e-6
) -> np.ndarray:
    """Central finite differences of a batched scalar function ``(B, m, 2) -> (B,)``."""
    g = np.zeros_like(x)
    for i in range(x.shape[1]):
        for k in range(2):
            xp, xm = x.copy(), x.copy()
            xp[:, i, k] += h
            xm[:, i, k] -= h
            g[:, i, k] = (value(xp) - value(xm)) / (2 * h)
    return g


# ----------------------------------------------------------------------------------------------
# Shapes
# ----------------------------------------------------------------------------------------------


# Kinds of :func:`shape_into` (``SHAPE_CODES``).
POLYGON, LINE, COLUMN, WEDGE, GRID, SQUARE, DIAMOND = range(7)
#: Default angle of a wedge's arms off its rear axis [rad].
WEDGE_ANGLE = math.radians(40)


@kernel(inline=True)
def centre(points: np.ndarray, n: int) -> None:
    """Move the first ``n`` points ``(., 2)`` so that their centroid is the origin (the
    mean summed in row order, as ``points.mean(axis=0)``)."""
    sx, sy = 0.0, 0.0
    for i in range(n):
        sx += points[i, 0]
        sy += points[i, 1]
    mx, my = sx / n, sy / n
    for i in range(n):
        points[i, 0] -= mx
        points[i, 1] -= my


@kernel(inline=True)
def polygon_into(m: int, side: float, out: np.ndarray) -> None:
    """:func:`regular_polygon` into ``out (m, 2)``."""
    if m == 1:
        out[0, 0] = out[0, 1] = 0.0
        return
    if m == 2:
        out[0, 0], out[0, 1], out[1, 0], out[1, 1] = 0.0, 0.5 * side, 0.0, -0.5 * side
        return
    radius = side / (2.0 * math.sin(math.pi / m))
    for k in range(m):
        angle = 2.0 * math.pi * k / m
        out[k, 0] = radius * math.cos(angle)
        out[k, 1] = radius * math.sin(angle)


@kernel(inline=True)
def line_into(m: int, spacing: float, out: np.ndarray) -> None:
    """:func:`line` into ``out (m, 2)``."""
    for k in range(m):
        out[k, 0] = 0.0
        out[k, 1] = -spacing * k
    centre(out, m)


@kernel(inline=True)
def column_into(m: int, spacing: float, out: np.ndarray) -> None:
    """:func:`column` into ``out (m, 2)``."""
    for k in range(m):
        out[k, 0] = -spacing * k
        out[k, 1] = 0.0
    centre(out, m)


@kernel(inline=True)
def wedge_into(m: int, spacing: float, angle: float, out: np.ndarray) -> None:
    """:func:`wedge` into ``out (m, 2)``."""
    out[0, 0] = out[0, 1] = 0.0
    for k in range(1, m):
        reach = ((k + 1) // 2) * spacing
        out[k, 0] = reach * -math.cos(angle)
        out[k, 1] = reach * ((1.0 if k % 2 else -1.0) * math.sin(angle))
    centre(out, m)


@kernel(inline=True)
def grid_into(rows: int, cols: int, spacing: float, out: np.ndarray) -> None:
    """:func:`grid` into ``out (rows * cols, 2)`` (row by row)."""
    for r in range(rows):
        for c in range(cols):
            out[r * cols + c, 0] = spacing * float(-r)
            out[r * cols + c, 1] = spacing * float(c)
    centre(out, rows * cols)


@kernel(inline=True)
def shape_into(kind: int, m: int, scale: float, out: np.ndarray, work: np.ndarray) -> None:
    """:func:`shape_points` of shape ``kind`` (module constants ``POLYGON`` ...) into
    ``out (m, 2)``; ``work``: scratch ``(>= 2 m + 1, 2)`` (the ``grid`` kind's full grid)."""
    if kind in (POLYGON, DIAMOND):
        polygon_into(m, scale, out)
    elif kind == LINE:
        line_into(m, scale, out)
    elif kind == COLUMN:
        column_into(m, scale, out)
    elif kind == WEDGE:
        wedge_into(m, scale, WEDGE_ANGLE, out)
    else:  # GRID (the grid of about sqrt(m) columns that holds m points) or SQUARE (2 x 2)
        cols = 2 if kind == SQUARE else math.ceil(math.sqrt(m))
        rows = 2 if kind == SQUARE else math.ceil(m / cols)
        grid_into(rows, cols, scale, work)
        for i in range(m):
            out[i, 0], out[i, 1] = work[i, 0], work[i, 1]
    centre(out, m)


def regular_polygon(m: int, side: float = 1.0) -> np.ndarray:
    """``(m, 2)`` vertices of a regular m-gon of the given side [m], first vertex ahead (+x)."""
    m = val.integer("formation.m", m, low=1)
    side = val.positive("formation.scale", side)
    out = np.empty((m, 2))
    polygon_into(m, side, out)
    return out


def line(m: int, spacing: float = 1.0) -> np.ndarray:
    """Line abreast: ``m`` robots side by side (along y), ``spacing`` [m] apart."""
    m = val.integer("formation.m", m, low=1)
    spacing = val.positive("formation.scale", spacing)
    out = np.empty((m, 2))
    line_into(m, spacing, out)
    return out


def column(m: int, spacing: float = 1.0) -> np.ndarray:
    """Column (file): ``m`` robots one behind the other (along x), ``spacing`` [m] apart."""
    m = val.integer("formation.m", m, low=1)
    spacing = val.positive("formation.scale", spacing)
    out = np.empty((m, 2))
    column_into(m, spacing, out)
    return out


def wedge(m: int, spacing: float = 1.0, angle: float = WEDGE_ANGLE) -> np.ndarray:
    """V / wedge: a tip robot ahead and arms trailing at ``angle`` [rad] off the rear axis."""
    m = val.integer("formation.m", m, low=1)
    spacing = val.positive("formation.scale", spacing)
    angle = val.real("formation.angle", angle, low=0.0, high=math.pi / 2, low_inclusive=False)
    out = np.empty((m, 2))
    wedge_into(m, spacing, angle, out)
    return out


def grid(rows: int, cols: int, spacing: float = 1.0) -> np.ndarray:
    """A ``rows x cols`` rectangular grid, ``spacing`` [m] apart."""
    rows = val.integer("formation.rows", rows, low=1)
    cols = val.integer("formation.cols", cols, low=1)
    spacing = val.positive("formation.scale", spacing)
    out = np.empty((rows * cols, 2))
    grid_into(rows, cols, spacing, out)
    return out


def square(side: float = 1.0) -> np.ndarray:
    """Four robots on the corners of a square of the given side [m], axis-aligned."""
    return grid(2, 2, side)


def diamond(side: float = 1.0) -> np.ndarray:
    """Four robots on a square rotated 45 degrees (one ahead, one behind, two abreast)."""
    return regular_polygon(4, side)


def _grid_like(m: int, spacing: float) -> np.ndarray:
    cols = math.ceil(math.sqrt(m))
    return grid(math.ceil(m / cols), cols, spacing)[:m]


SHAPES: dict[str, Callable[[int, float], np.ndarray]] = {
    "polygon": regular_polygon,
    "line": line,
    "column": column,
    "wedge": lambda m, scale: wedge(m, scale),
    "grid": _grid_like,
    "square": lambda m, scale: square(scale) if m == 4 else _bad_count("square", m, 4),
    "diamond": lambda m, scale: diamond(scale) if m == 4 else _bad_count("diamond", m, 4),
}


def _bad_count(shape: str, m: int, want: int) -> np.ndarray:
    raise ValueError(f"formation.m: shape {shape!r} needs m = {want}, got {m}")


#: :func:`shape_into`'s kind of each shape of :data:`SHAPES`.
SHAPE_CODES: dict[str, int] = {"polygon": POLYGON, "line": LINE, "column": COLUMN,
                               "wedge": WEDGE, "grid": GRID, "square": SQUARE,
                               "diamond": DIAMOND}


def shape_points(shape: str, m: int, scale: float = 1.0) -> np.ndarray:
    """Points ``(m, 2)`` of a named shape (keys of :data:`SHAPES`), centroid at the origin
    (:func:`shape_into`: ``SHAPES[shape](m, scale)``, centred)."""
    val.choice("formation.shape", shape, list(SHAPES))
    m = val.integer("formation.m", m, low=1)
    scale = val.positive("formation.scale", scale)
    if shape in ("square", "diamond") and m != 4:
        _bad_count(shape, m, 4)
    out = np.empty((m, 2))
    shape_into(SHAPE_CODES[shape], m, scale, out, np.empty((2 * m + 1, 2)))
    return out


def rigid_with_stiffness(
    points: np.ndarray, target_stiffness: float = 20.0, leader_ratio: float = 2.0
) -> RigidFormation:
    """The rigid formation of ``points`` with weights scaled so that the Hessian's
    largest eigenvalue at the formation is ``target_stiffness`` (pair weights equal,
    leader weights ``leader_ratio`` times the pair weight, as in Example IV.1): the pair
    weight of :func:`rigid_weight`, the compiled computation the procedural draw uses."""
    target_stiffness = val.positive("formation.target_stiffness", target_stiffness)
    pts = np.ascontiguousarray(val.array("formation.points", points, (None, 2)))
    leader_ratio = val.nonnegative("formation.leader_ratio", leader_ratio)
    k = float(rigid_weight(pts, target_stiffness, leader_ratio))
    return RigidFormation.from_points(pts, pair_weight=k, leader_weight=leader_ratio * k)


def preset(
    shape: str,
    m: int,
    scale: float = 1.0,
    kind: str = "rigid",
    pair_weight: float = 1.0,
    leader_weight: float = 2.0,
) -> Formation:
    """A formation built from a named shape.

    Args:
        shape: One of :data:`SHAPES` (``polygon``, ``line``, ``column``, ``wedge``,
            ``grid``, ``square``, ``diamond``).
        m: Number of robots.
        scale: Side length / spacing [m].
        kind: ``"rigid"`` (Section IV form, orientation free) or ``"offset"``
            (absolute offsets, orientation fixed in the leader frame).
        pair_weight, leader_weight: Weights of the rigid form.
    """
    pts = shape_points(shape, m, scale)
    val.choice("formation.kind", kind, ["rigid", "offset"])
    if kind == "offset":
        return OffsetFormation(offsets=val.as_tuple(pts))
    return RigidFormation.from_points(pts, pair_weight=pair_weight, leader_weight=leader_weight)
