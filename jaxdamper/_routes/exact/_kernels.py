"""Numerical kernels of the exact route, free of the model: branch-free indexing, polynomial
evaluation, safeguarded Newton, Hermite minima, matrix powers and Taylor tables; the batching
helpers that keep a vmapped `lax.cond` a branch; and `_materialized`, which keeps XLA:CPU's
fusion from computing a value again inside each of its consumers. Each is unit-tested on its
own (`tests/test_exact_kernels.py`)."""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..._linalg import mm

_TAYLOR_ORDER = 12  # degree of the Taylor polynomials of e^{A s} over one grid interval


def _take(x, *index):
    """`x[index]` for scalar integer indices in range (never negative): one `dynamic_slice`.
    jnp's indexing adds a test and a select per index for negative ones, operations that a
    gradient's trace then linearises one by one; with this helper at the route's hot indexing
    sites, the trace of scene 1's value_and_grad took 3.1 s where it took 4.6 (*one-off*)."""
    k = len(index)
    starts = tuple(jnp.asarray(i, jnp.int64) for i in index) + (jnp.zeros((), jnp.int64),) * (x.ndim - k)
    out = jax.lax.dynamic_slice(x, starts, (1,) * k + x.shape[k:], allow_negative_indices=False)
    return out.reshape(x.shape[k:])


def _put(x, i, v):
    """`x.at[i].set(v)` for a scalar index in range (never negative; see `_take`)."""
    starts = (jnp.asarray(i, jnp.int64),) + (jnp.zeros((), jnp.int64),) * (x.ndim - 1)
    v = jnp.asarray(v, x.dtype).reshape((1,) + x.shape[1:])
    return jax.lax.dynamic_update_slice(x, v, starts, allow_negative_indices=False)


def _taylor_table(A, order=None):
    """[A^j / j!]_{j <= order}, (order + 1, n, n)."""
    order = _TAYLOR_ORDER if order is None else order
    out = [jnp.eye(A.shape[0], dtype=A.dtype)]
    for j in range(1, order + 1):
        out.append(mm(out[-1], A) / j)
    return jnp.stack(out)


def _hermite_dip(a, b, da, db, h):
    """The minimum over [0, h] of the cubic Hermite interpolant of (a, da) and (b, db) where
    da < 0 < db (elsewhere a finite value of no meaning). There its derivative changes sign once
    in (0, h), at u* h with u* = -da h / (C2 + sqrt(C2^2 - 3 C3 da h)) in the scaled cubic
    a + da h u + C2 u^2 + C3 u^3 on [0, 1] (the root of p' that is a minimum, for either sign of
    C3, in the form free of cancellation), which is the interpolant's minimum over [0, h]: one
    division and one square root (the search tests every grid interval with it; the general
    minimum, with both critical points and the ends, took four divisions and two evaluations,
    and the search 25% longer: performance page, item 14)."""
    D = da * h
    db_h = db * h
    C2 = 3.0 * (b - a) - 2.0 * D - db_h
    C3 = D + db_h - 2.0 * (b - a)
    den = C2 + jnp.sqrt(jnp.maximum(C2 * C2 - 3.0 * C3 * D, 0.0))
    u = -D / jnp.where(den > 0, den, 1.0)
    return a + u * (D + u * (C2 + u * C3))


def _hermite_coeffs(a, b, da, db, h):
    c2 = (3 * (b - a) / h - 2 * da - db) / h
    c3 = (da + db - 2 * (b - a) / h) / h**2
    return c2, c3



def _monomials(s, m):
    """[1, s, ..., s^m] along a new last axis (s of any shape), by doubling: s^(j + 2^i) = s^j
    s^(2^i), so each power is a product of at most log2(m) + 1 roundings (a few ulp), in
    log2(m) vector products."""
    s = jnp.asarray(s)
    p = jnp.stack([jnp.ones_like(s), s], axis=-1)
    while p.shape[-1] < m + 1:
        p = jnp.concatenate([p, (p[..., -1:] * s[..., None]) * p], axis=-1)
    return p[..., : m + 1]


def _derivative_rows(C, orders):
    """(..., orders, m+1): row j holds the coefficients of the j-th derivative of the
    polynomials C (..., m+1), lowest degree first, (k+j)!/k! C_{k+j} (zero-padded)."""
    m = C.shape[-1] - 1
    rows = []
    for j in range(orders):
        w = np.array([math.perm(k + j, j) for k in range(m + 1 - j)], dtype=np.float64)
        rows.append(jnp.pad(C[..., j:] * w, [(0, 0)] * (C.ndim - 1) + [(0, j)]))
    return jnp.stack(rows, axis=-2)


def _poly3(C, s):
    """Values and first three derivatives at a scalar s of polynomials with coefficients C
    (..., m+1), lowest degree first: the derivatives' coefficient rows (`_derivative_rows`,
    which a loop over s with C fixed, as in Newton's method, computes once) contracted with the
    monomials of s. The same accuracy as Horner's rule (each errs by a few ulp of
    sum_k |C_k| k^j s^(k-j)), in a dozen operations where an unrolled Horner for four outputs
    took about 200, which the search's guard evaluations repeat four times over (performance
    page, item 11)."""
    return _poly3_rows(_derivative_rows(C, 4), s)


def _poly3_rows(R, s):
    """`_poly3` from the derivative rows R = `_derivative_rows(C, 4)` (..., 4, m+1): what a
    caller that evaluates one polynomial at many points forms once."""
    out = jnp.sum(R * _monomials(s, R.shape[-1] - 1)[..., None, :], axis=-1)  # (..., 4)
    return out[..., 0], out[..., 1], out[..., 2], out[..., 3]


def _newton_bracket(fun, lo, hi, flo, s0, tol, active, maxiter=40):
    """Safeguarded Newton for a root of `fun` (returns f, f', f'') in [lo, hi] with sign(f(lo)) =
    `flo`, started at `s0`; bisects whenever a Newton step leaves the bracket. Skipped
    (returns s0) where `active` is False."""

    def cond(c):
        lo, hi, s, it, done = c
        return (~done) & (it < maxiter)

    def body(c):
        lo, hi, s, it, _ = c
        f, df, ddf = fun(s)
        same = jnp.sign(f) == flo
        lo = jnp.where(same, s, lo)
        hi = jnp.where(same, hi, s)
        step = f / jnp.where(df != 0, df, 1.0)
        sn = s - step
        bad = (df == 0) | ~jnp.isfinite(sn) | (sn <= lo) | (sn >= hi)
        # a Newton step leaves an error of about |f''/(2 f')| step^2: stop once that is below
        # tol (saves the last, confirming iteration); bisection steps stop on the bracket width
        predicted = 0.5 * jnp.abs(ddf / jnp.where(df != 0, df, 1.0)) * step**2
        sn = jnp.where(bad, 0.5 * (lo + hi), sn)
        sn = jnp.where(f == 0, s, sn)
        done = (f == 0) | (jnp.abs(sn - s) <= tol) | ((hi - lo) <= tol) | (~bad & (predicted <= tol))
        return lo, hi, sn, it + 1, done

    s0 = jnp.clip(s0, lo, hi)
    s0 = jnp.where((s0 > lo) & (s0 < hi), s0, 0.5 * (lo + hi))
    lo, hi, s, it, done = jax.lax.while_loop(cond, body, (lo, hi, s0, jnp.asarray(0), ~active))
    return s


def _materialized(tree, pred):
    """`tree` where `pred` (a runtime boolean scalar), zeros where not, as a `lax.cond`, so that
    XLA:CPU computes it once into buffers: its fusion passes otherwise recompute a producer
    inside every consumer that reads part of it, and `optimization_barrier` does not stop them
    (it is expanded before fusion). The zeros make the branches differ, which keeps XLA from
    folding the cond away. Under vmap with a batched `pred` it is a select."""
    return jax.lax.cond(pred, lambda t: t, lambda t: jax.tree_util.tree_map(jnp.zeros_like, t), tree)


@jax.custom_batching.custom_vmap
def _any_member(flag):
    """`flag` (a boolean scalar); under vmap, whether any member's is set, unbatched. As a
    `lax.cond`'s predicate it keeps the cond a branch under vmap (one batched branch for all
    members) where jax would otherwise compute both branches for every member and select."""
    return flag


@_any_member.def_vmap
def _any_member_vmap(axis_size, in_batched, flag):
    return jnp.any(flag), False


def _powers(M, K):
    """[M^0, ..., M^K] for a batch of matrices M (..., n, n) -> (..., K+1, n, n), by doubling
    (log2 K rounds of batched products)."""
    eye = jnp.broadcast_to(jnp.eye(M.shape[-1], dtype=M.dtype), M.shape)
    X = jnp.stack([eye, M], axis=-3)  # M^0 .. M^(m-1)
    while X.shape[-3] < K + 1:
        Mm = mm(X[..., -1, :, :], M)  # M^m
        X = jnp.concatenate([X, mm(Mm[..., None, :, :], X)], axis=-3)  # M^m M^j = M^(m+j)
    return X[..., : K + 1, :, :]


@jax.custom_jvp
def _poly_eval(U, s):
    """sum_j U_j s^j over the leading axis of U (m+1, ...), s broadcast against U[0]: Horner's
    rule, m fused multiply-adds per output. For Taylor rows U = [A^j/j! z]_j (13, n) it is the
    state a time s after z.

    Its derivative contracts the tangents with the monomials of s (`_monomials`) over a last
    axis, so that reverse mode keeps one array of powers as its residual and transposes to an
    outer product, where the derivative of Horner's chain would keep and transpose m steps
    (a lone value_and_grad of scene 1's RMS objective took 3.0-3.6 ms with Horner's chain
    differentiated, 2.2 ms with the monomials throughout and 2.4-2.7 ms with this rule, in a
    noisy phase of the machine; *one-off*)."""
    acc = U[-1]
    for j in range(U.shape[0] - 2, -1, -1):
        acc = acc * s + U[j]
    return acc


@_poly_eval.defjvp
def _poly_eval_jvp(primals, tangents):
    U, s = primals
    dU, ds = tangents
    m = U.shape[0] - 1
    V = _monomials(s, m)  # s.shape + (m+1,)
    last = lambda X: jnp.moveaxis(X, 0, -1)  # noqa: E731 (the coefficient axis last)
    D = U[1:] * jnp.arange(1, m + 1, dtype=U.dtype).reshape((m,) + (1,) * (U.ndim - 1))  # p' coefficients
    out = _poly_eval(U, s)
    return out, jnp.sum(V * last(dU), axis=-1) + ds * jnp.sum(V[..., :m] * last(D), axis=-1)


def _no_tangents(tree):
    """`tree` with every floating array behind `stop_gradient`."""
    return jax.tree_util.tree_map(lambda x: jax.lax.stop_gradient(x) if eqx.is_inexact_array(x) else x, tree)
