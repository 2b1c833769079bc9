r"""The exact route: matrix exponentials between root-found switching times.

Each regime of a piecewise-linear scene is $\dot z = A_r z$ (see `jaxdamper._model`), so the
state after any time $s$ is $e^{A_r s} z$ with no step-size error. The route runs in two passes:

1. **Search** (not differentiated). From the current state, a look-ahead block of `block`
   grid states $e^{A_r k\Delta_r} z$ is formed at once (one batched matvec with precomputed
   propagators; $\Delta_r$ is `1/n_grid` of the regime's shortest period). Each interval is
   tested for a sign change of every guard $\ell$ and, with the exact derivatives at both ends,
   for an interior minimum (a grazing candidate); a candidate is resolved by locating the
   extremum exactly (Newton on $\dot\ell$) and testing its sign, so a contact whose entry and
   exit fall inside one interval is not missed. Within an interval the guard is a degree-12
   polynomial in time (the Taylor series of $e^{A s}$ from the grid state, tabulated once per
   trajectory), and brackets are refined by safeguarded Newton on it. The search is one flat
   loop: an iteration scans one block from the current grid state and, where the block holds
   a flagged interval, refines it (a `lax.cond`, so a lone trajectory refines only there) and
   records the switch, or goes on after the interval. Under vmap (a sweep) the loop's own
   batching rule (`_event_loop`) runs the batched body while any member is active, and a
   member that is done is left unchanged by construction: jax's rule for a while loop would
   select the whole carry, event buffers included, at every iteration, and nested loops (per
   switch, per block) would run each switch at the pace of the slowest member (*one-off* A/B,
   scene 1's 200-clearance vmap: the search took 1.72 ms a member that way and takes 0.64 ms;
   `python experiments/sweep_memory.py` measures whole sweeps).
2. **Replay** (differentiable, a `lax.scan` over chunks of `max_events`' slots, each chunk
   branch-free inside and skipped whole past the last switch). Each
   segment is propagated from the previous switch through per-trajectory tables (`_replay_tables`:
   $e^{A k 32^l h}$ for base-32 digits $k$ of the segment's length in steps $h$, and a Taylor
   remainder), and the switching time carries one Newton step's tangent,
   $t_e \leftarrow \tilde t_e - (\ell - \bar\ell)/\dot\ell$ with $\bar\ell$ the guard's value
   held constant: the value stays the search's converged time, and the derivative is exactly the
   implicit-function-theorem one, $dt_e/d\theta = -(\partial\ell/\partial\theta)/\dot\ell$,
   chained through the resets. What the replay checks is its state at each switch against the
   search's, to `_CONSISTENT` of the state.
   Only the state is sequential: in each chunk, each segment's propagator $\Phi_j$ (its table
   entries times the Taylor remainder, as one matrix) is formed before the chunk's events, a
   scan carries $z \leftarrow R_j(\Phi_j z)$ with the time correction, and the segments'
   integrals are evaluated after it, from the start states and lengths it returns (which carry
   the derivatives). Keeping the integrals out of the scan halved the cost of a vmapped sweep (3.1
   to 1.9 ms per trajectory, 200 clearances); forming propagators and integrals in `lax.map`
   loops rather than vmaps over the segments, so that no segment's table entries are
   materialised, took a lone trajectory from 2.5 to 2.0 ms and a 1000-clearance vmap from 409
   to 462 per second (one-off A/B runs in one process, same values to 2e-16).

Integrals of quadratic forms (the RMS of $x_1$, dissipated energies, external work) are exact:
over one step $h$, $\int_0^h e^{A^\top t} Q e^{A t} dt$ comes from one exponential of the block
matrix $\begin{bmatrix}-A^\top & Q\\0 & A\end{bmatrix}h$ (Van Loan 1978); longer spans are
sums of congruent copies of it, and the remainder is integrated by Gauss-Legendre. Each form
is its own array from the tables to the sums (`_forms`), so that a jitted metric computes only
the forms it reads.

Speed (this machine, 2 cores, scene 1: 20 periods, 134 switches): see the README's speed
section for the committed work-precision run. What made the difference is all about XLA:CPU's
fixed cost per operation, not arithmetic: small products written as fused elementwise
reductions (`jaxdamper._linalg`); no `lax.cond` or loop inside a segment (under `vmap` a
batched cond becomes a select that broadcasts its operands, the tables included, to the whole
batch); and loops compiled whole instead of one runtime "thunk" per operation (the XLA flag
set in `jaxdamper._tune_xla_cpu`; `python experiments/profile_ops.py` counts 58,490 traced
events per call of scene 1's RMS objective with XLA's defaults and 456 with it), which is also
why the tables are built by a `lax.scan` over their levels.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.extend.core import Literal

from .._contact import KelvinVoigt, is_piecewise_linear
from .._linalg import expm, mm, mv
from .._model import (
    FREE,
    LEFT,
    RIGHT,
    V1,
    V2,
    LinearModel,
    initial_regime,
    linear_model,
    mechanical_energy,
)
from .._results import RESULTS, record
from .._scene import Harmonic, NoForcing
from .._trajectory import EnergyAccount, Impacts, Trajectory
from .base import AbstractRoute

_TWO_PI = 2.0 * jnp.pi
_CONSISTENT = 1e-6  # largest disagreement of the replay's state at a switch with the search's,
# relative to the state's size. Two exact propagations (table and grid products) differ by the
# round-off a stiff regime amplifies over a long segment: measured on scene 1 9e-14, on the
# stability map (clamped contacts, 2 periods) up to 7e-10 at omega1/omega = 1e4 and 1.5e-8 at 1e5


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


def _grid_steps(model: LinearModel, scene, n_grid):
    """Grid step per regime: 1/n_grid of the shortest period present in that regime."""
    w = model.omega_max
    fast_free = w
    if model.forced:
        fast_free = jnp.maximum(fast_free, scene.forcing.Omega)
    w1 = jnp.sqrt(model.k1_over_m)
    mu = model.mu_eff
    wn = jnp.sqrt(w**2 + w1**2 * (1.0 + mu))
    beta = jnp.where(w1 > 0, 0.5 * model.c1_over_m * jnp.sqrt(1.0 + mu) / jnp.where(w1 > 0, w1, 1.0), 0.0)
    fast_contact = jnp.maximum(fast_free, wn * (beta + jnp.sqrt(beta**2 + 1.0)))
    dts = _TWO_PI / n_grid / jnp.stack([fast_free, fast_contact, fast_contact])
    return dts


def _guard_values(GD, sign, Z):
    """Guard values, rates and second rates at states Z (k, n) of one regime: each (k, 2).
    GD (2 guards, 2 pieces, 3, n) holds the pieces' rows for the value and its two rates; a
    guard is the smaller of its two pieces."""
    W = jnp.sum(GD[None] * Z[:, None, None, None, :], axis=-1)  # (k, 2, 2, 3)
    second = W[:, :, 1, 0] < W[:, :, 0, 0]
    W = jnp.where(second[..., None], W[:, :, 1], W[:, :, 0])  # (k, 2, 3)
    return sign * W[..., 0], sign * W[..., 1], sign * W[..., 2]


def _taylor_table(A, order=None):
    """[A^j / j!]_{j <= order}, (order + 1, n, n)."""
    order = _TAYLOR_ORDER if order is None else order
    out = [jnp.eye(A.shape[0], dtype=A.dtype)]
    for j in range(1, order + 1):
        out.append(mm(out[-1], A) / j)
    return jnp.stack(out)


def _hermite_min(a, b, da, db, h):
    """Minimum over [0, h] of the cubic Hermite interpolant of (a, da) and (b, db)."""
    # p(s) = a + da s + c2 s^2 + c3 s^3
    c2, c3 = _hermite_coeffs(a, b, da, db, h)
    disc = c2**2 - 3 * c3 * da
    sq = jnp.sqrt(jnp.maximum(disc, 0.0))
    safe = jnp.where(jnp.abs(c3) > 0, c3, 1.0)
    r1 = jnp.where(jnp.abs(c3) > 0, (-c2 + sq) / (3 * safe), -da / jnp.where(c2 != 0, 2 * c2, 1.0))
    r2 = jnp.where(jnp.abs(c3) > 0, (-c2 - sq) / (3 * safe), r1)
    p = lambda s: a + da * s + c2 * s**2 + c3 * s**3  # noqa: E731
    cand = jnp.stack([p(jnp.clip(r1, 0, h)), p(jnp.clip(r2, 0, h)), a, b])
    return jnp.min(cand)


def _hermite_coeffs(a, b, da, db, h):
    c2 = (3 * (b - a) / h - 2 * da - db) / h
    c3 = (da + db - 2 * (b - a) / h) / h**2
    return c2, c3


_TAYLOR_ORDER = 12


def _poly3(C, s):
    """Values and first three derivatives at s of polynomials with coefficients C (..., m+1),
    lowest degree first (Horner)."""
    m = C.shape[-1] - 1
    p = C[..., m]
    dp = jnp.zeros_like(p)
    ddp = jnp.zeros_like(p)
    d3p = jnp.zeros_like(p)
    for k in range(m - 1, -1, -1):
        d3p = d3p * s + 3 * ddp
        ddp = ddp * s + 2 * dp
        dp = dp * s + p
        p = p * s + C[..., k]
    return p, dp, ddp, d3p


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


_CHUNK = 8  # replay events per chunk; chunks past the last event are skipped


_DEFAULT_EVENTS = 256


def _buffer_size(max_events):
    """Event buffers hold a whole number of replay chunks."""
    return -(-max_events // _CHUNK) * _CHUNK


@jax.custom_batching.custom_vmap
def _any_member(flag):
    """`flag` (a boolean scalar); under vmap, whether any member's is set, unbatched. As a
    `lax.cond`'s predicate it keeps the cond a branch under vmap (one batched branch for all
    members) where jax would otherwise compute both branches for every member and select."""
    return flag


@_any_member.def_vmap
def _any_member_vmap(axis_size, in_batched, flag):
    return jnp.any(flag), False


_STEP_SQUARINGS = 24  # squarings for one grid step's exponential: its alpha_4 is about 2 pi/32 times
# the regime's non-normality; 2^24 of headroom, and a NaN beyond it is caught (`_replay_tables`)
_FORMS = ("x1sq", "tipsq", "energy", "d_struct", "d_contact", "w_ext")
_N_GRID_REPLAY = 32  # the replay's step: 1/32 of each regime's shortest period, whatever n_grid is
_K_REPLAY = 32  # entries per table level
_LEVELS = 6  # table levels where `prepare` cannot size them (a traced horizon or regime): a
# segment may span 32^6 ~ 1e9 steps (3e7 of the fastest periods)
_MAX_LEVELS = 8
_MIN_LEVELS = 4  # what `levels_for` sizes at the least (`Exact(levels=...)` may fix fewer)
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)


class _Tables(eqx.Module):
    """Per-trajectory propagator and integral tables of the replay, differentiable in the
    parameters (see `_replay_tables`)."""

    h: jnp.ndarray  # (3,) step per regime
    P: jnp.ndarray  # (L, 3, K+1, n, n): level l, entry k = e^{A k K^l h}
    W: dict  # form name -> (L, 3, K+1, n, n): int_0^{k K^l h} e^{A^T t} Q_f e^{A t} dt
    TP: jnp.ndarray  # (3, 13, n, n) A^j / j!
    Q: dict  # form name -> (3, n, n), the quadratic form per regime


def _forms(model: LinearModel):
    """The quadratic forms integrated over the trajectory, name -> (3, n, n) per regime (names
    in _FORMS): x1^2, tip^2, structural energy, structural dissipation rate, contact
    dissipation rate (zero in free flight), external power.

    Each form is its own array through the tables, the segments and the sums (no stacked form
    axis), so that jit's dead-code elimination drops every form a metric does not read: the
    RMS objective integrates x1^2 alone (see the performance page for what that saves)."""
    a = jnp.zeros_like(model.c_v1).at[V2].set(1.0) - model.c_v1  # relative velocity
    Pext = model.P_ext if model.forced else jnp.zeros_like(model.Q_diss)
    base = [jnp.outer(model.c_x1, model.c_x1), jnp.outer(model.c_tip, model.c_tip), 0.5 * model.Q_energy,
            model.Q_diss, model.m * model.c1_over_m * jnp.outer(a, a), 0.5 * (Pext + Pext.T)]
    regimes = jnp.ones((3, 1, 1))
    Q = {name: q[None] * regimes for name, q in zip(_FORMS, base)}
    Q["d_contact"] = Q["d_contact"] * jnp.asarray([0.0, 1.0, 1.0])[:, None, None]  # free flight: none
    return Q


def _powers(M, K):
    """[M^0, ..., M^K] for a batch of matrices M (..., n, n) -> (..., K+1, n, n), by doubling
    (log2 K rounds of batched products)."""
    eye = jnp.broadcast_to(jnp.eye(M.shape[-1], dtype=M.dtype), M.shape)
    X = jnp.stack([eye, M], axis=-3)  # M^0 .. M^(m-1)
    while X.shape[-3] < K + 1:
        Mm = mm(X[..., -1, :, :], M)  # M^m
        X = jnp.concatenate([X, mm(Mm[..., None, :, :], X)], axis=-3)  # M^m M^j = M^(m+j)
    return X[..., : K + 1, :, :]


def _replay_tables(model: LinearModel, h, levels: int = _LEVELS) -> _Tables:
    r"""Tables that make every segment of the replay a handful of matrix-vector products.

    A segment of length $\tau = (\sum_l d_l K^l)h + s$ (base-K digits $d_l$, $0 \le s < h$)
    is propagated as $e^{As}\prod_l e^{A d_l K^l h}$ and its integrals $\int z^\top Q z\,dt$
    accumulate piece by piece ($W(a+b) = W(a) + e^{A^\top a} W(b) e^{Aa}$; the pieces commute),
    one table entry per level, so no segment needs a loop, a branch or a matrix exponential.
    The remainder $s$ is a degree-12 Taylor polynomial, exact to $(2\pi/32)^{13}/13! \approx
    2\times10^{-20}$ relative. $W(h)$ is one Van Loan exponential over one step, far too short
    for the cancellation that long Van Loan segments suffer; longer integrals are sums of
    congruent copies, so nothing cancels. All of it is differentiable in $A$ (the parameters).
    `levels` tables reach $K^{levels}$ steps; every level costs every segment a matrix-vector
    product and a quadratic form per integral, so `Exact.prepare` sizes them to the horizon."""
    K, L = _K_REPLAY, levels
    n = model.n
    Q = _forms(model)
    h = jax.lax.stop_gradient(h)  # the step only organises the tables; results do not depend on it
    P1 = jax.vmap(lambda A, dt: expm(A * dt, _STEP_SQUARINGS))(model.A, h)  # (3, n, n)

    def w_step(A, Qf, dt):  # int_0^dt e^{A^T t} Qf e^{A t} dt (Van Loan), Qf scaled to O(1)
        c = jax.lax.stop_gradient(jnp.max(jnp.abs(Qf)))
        c = jnp.where(c > 0, c, 1.0)
        top = jnp.concatenate([-A.T, Qf / c], axis=1)
        bot = jnp.concatenate([jnp.zeros((n, n)), A], axis=1)
        F = expm(jnp.concatenate([top, bot], axis=0) * dt, _STEP_SQUARINGS)
        return c * mm(F[n:, n:].T, F[:n, n:])

    W1 = {name: jax.vmap(w_step)(model.A, Qf, h) for name, Qf in Q.items()}  # each (3, n, n)

    def level(carry, _):
        P1, W1 = carry
        P = _powers(P1, K)  # (3, K+1, n, n)
        PT = jnp.swapaxes(P[:, :K], -1, -2)
        W, Wn = {}, {}
        for name, W1f in W1.items():
            terms = mm(mm(PT, W1f[:, None]), P[:, :K])  # (3, K, n, n)
            W[name] = jnp.concatenate([jnp.zeros_like(terms[:, :1]), jnp.cumsum(terms, axis=1)], axis=1)
            Wn[name] = W[name][:, K]
        return (P[:, K], Wn), (P, W)

    # a scan over the levels, not a Python loop: XLA:CPU compiles a loop whole (see
    # `jaxdamper._tune_xla_cpu`), where the unrolled levels ran as some 100 separate kernels
    _, (Ps, Ws) = jax.lax.scan(level, (P1, W1), None, length=L)
    TP = jax.vmap(_taylor_table)(model.A)
    overflow = ("Exact route: the matrix exponential of one grid step overflowed (a regime matrix far "
                "from normal, or a non-finite parameter); check the scene's parameters.")
    P_all = eqx.error_if(Ps, ~jnp.all(jnp.isfinite(Ps[0])), overflow)
    # each form's check rides on its own table, so that a form the metric drops takes its check along
    Ws = {name: eqx.error_if(Wf, ~jnp.all(jnp.isfinite(Wf[0])), overflow) for name, Wf in Ws.items()}
    return _Tables(h=h, P=P_all, W=Ws, TP=TP, Q=Q)


def _quad(Wf, z):
    """z^T W_f z for one form (n, n)."""
    return jnp.sum(Wf * (z[:, None] * z[None, :]), axis=(-1, -2))


def _digits(tb: _Tables, r, tau):
    """The base-K digits (L,) of a segment's length tau (a value; no derivative flows here) in
    steps of regime r, its whole steps, and whether the tables reach that far."""
    K, L = _K_REPLAY, tb.P.shape[0]
    tau = jnp.maximum(jax.lax.stop_gradient(tau), 0.0)
    n_steps = jnp.floor(tau / _take(tb.h, r))
    ok = n_steps < float(K) ** L
    rest = jnp.minimum(n_steps, float(K) ** L - 1).astype(jnp.int64)
    digits = []
    for _ in range(L):
        digits.append(rest % K)
        rest = rest // K
    return jnp.stack(digits), n_steps, ok


def _entries(tb: _Tables, r, tau):
    """The table entries a segment of length tau (a value; no derivative flows here) in
    regime r uses: (L P entries (n, n), L W entries {form: (n, n)}, whole steps, within reach)."""
    digits, n_steps, ok = _digits(tb, r, tau)
    Pe = [_take(tb.P, lvl, r, digits[lvl]) for lvl in range(len(digits))]
    We = [{name: _take(Wf, lvl, r, digits[lvl]) for name, Wf in tb.W.items()} for lvl in range(len(digits))]
    return Pe, We, n_steps, ok  # lists over levels (a stack would be materialised under vmap)


@jax.custom_jvp
def _entry_tangents(table, *index):
    """Zeros shaped like `table[index]`, whose tangent is the tangent of `table[index]`.

    The replay's loops over segments read their table entries from value-only tables and add
    these zeros (one slice per segment, a loop input), so that the derivative with respect to
    the tables flows through one gather outside the loops. A gather inside a loop transposes to
    a scatter into a zero table per iteration, added to the loop's running cotangent of the whole
    table: under a sweep's vmap that was a full batch of tables per segment and level (scene 1's
    value and gradient in (d, zeta1) took 122 ms a member in a 100-member vmap, against 2.4 ms
    alone)."""
    shape = jnp.broadcast_shapes(*(jnp.shape(i) for i in index)) + table.shape[len(index):]
    return jnp.zeros(shape, table.dtype)


@_entry_tangents.defjvp
def _entry_tangents_jvp(primals, tangents):
    table, *index = primals
    return _entry_tangents(table, *index), tangents[0][tuple(index)]


def _loop_tangents(tb: _Tables, r, digits):
    """The tables' tangents at every segment's entries (`_entry_tangents`), for the replay's
    loops: r (E,) the segments' regimes, digits (E, L) their lengths' digits."""
    L = tb.P.shape[0]
    index = (jnp.arange(L)[None, :], r[:, None], digits)  # each broadcast to (E, L)
    return dict(P=_entry_tangents(tb.P, *index), W={name: _entry_tangents(Wf, *index) for name, Wf in tb.W.items()})


def _loop_entries(tb: _Tables, r, digits, d):
    """What one segment of the replay's loops reads of the tables: the values from the tables
    behind `stop_gradient`, the derivatives from the segment's slice `d` of `_loop_tangents`.
    (P entries [L of (n, n)], W entries [L of {form: (n, n)}], TP[r], {form: Q[r]}.) The small
    per-regime tables TP and Q are read in the loop as they are: their tangents gathered outside
    took a lone value_and_grad in (d, zeta1, x20) from 2.7 to 3.1 ms and changed a sweep's by
    noise (*one-off*)."""
    sg = jax.lax.stop_gradient
    L = tb.P.shape[0]
    Pe = [_take(sg(tb.P), lvl, r, digits[lvl]) + d["P"][lvl] for lvl in range(L)]
    We = [{name: _take(sg(Wf), lvl, r, digits[lvl]) + d["W"][name][lvl] for name, Wf in tb.W.items()}
          for lvl in range(L)]
    return Pe, We, _take(tb.TP, r), {name: _take(Qf, r) for name, Qf in tb.Q.items()}


def _horner(U, s):
    """sum_j U_j s^j for Taylor rows U (13, n): the state a time s after the one U came from."""
    z = U[-1]
    for j in range(_TAYLOR_ORDER - 1, -1, -1):
        z = z * s + U[j]
    return z


def _apply(tb: _Tables, r, z, tau, Pe, We, n_steps, TPr=None, Qr=None):
    """State after the segment from z, and its integrals {form: ()}, given its table entries
    (and the regime's Taylor table and forms, `TPr` and `Qr`, read from `tb` if not given);
    tau carries the derivative (through the Taylor remainder s = tau - n_steps h)."""
    TPr = _take(tb.TP, r) if TPr is None else TPr
    Qr = {name: _take(Qf, r) for name, Qf in tb.Q.items()} if Qr is None else Qr
    s = jnp.maximum(tau, 0.0) - n_steps * _take(tb.h, r)
    ints = {name: jnp.zeros((), z.dtype) for name in tb.Q}
    for lvl in range(len(Pe)):
        ints = {name: ints[name] + _quad(We[lvl][name], z) for name in ints}
        z = mv(Pe[lvl], z)
    # remainder: z(t) = sum_j U_j t^j on [0, s], its integrals by 8-point Gauss-Legendre (exact
    # to degree 15; the integrand's Taylor terms beyond are (2 rho s)^16/16! ~ 2e-20 relative)
    U = mv(TPr, z)  # (13, n)
    tn = 0.5 * s * (1.0 + _GL_X)  # (8,)
    V = [jnp.ones_like(tn)]
    for _ in range(_TAYLOR_ORDER):
        V.append(V[-1] * tn)
    V = jnp.stack(V, axis=-1)  # (8, 13) powers, by products (pow is a libm call per entry)
    Zn = jnp.sum(V[:, :, None] * U[None], axis=1)  # (8, n)
    for name, Qf in Qr.items():
        QZ = jnp.sum(Qf[None] * Zn[:, None, :], axis=-1)  # (8, n)
        ints[name] = ints[name] + 0.5 * s * jnp.sum(_GL_W * jnp.sum(QZ * Zn, axis=-1))
    return _horner(U, s), ints


def _segment(tb: _Tables, r, z, tau):
    """State after a segment of length tau >= 0 in regime r from z, its integrals {form: ()}, and
    whether tau is within the tables' reach. Branch-free and loop-free, so that it batches
    under vmap without broadcasting the tables."""
    Pe, We, n_steps, ok = _entries(tb, r, tau)
    zs, ints = _apply(tb, r, z, tau, Pe, We, n_steps)
    return zs, ints, ok


def _no_tangents(tree):
    """`tree` with every floating array behind `stop_gradient`."""
    return jax.tree_util.tree_map(lambda x: jax.lax.stop_gradient(x) if eqx.is_inexact_array(x) else x, tree)


class _SearchConsts(NamedTuple):
    """What the search's loop reads (per trajectory; batched under a sweep's vmap)."""

    model: LinearModel
    dts: jnp.ndarray  # (3,) grid step per regime
    P: jnp.ndarray  # (3, block+1, n, n) grid propagators e^{A_r k dt_r}
    TP: jnp.ndarray  # (3, 13, n, n) Taylor tables A_r^j / j!
    GC: jnp.ndarray  # (3, 2, 2, 13, n) guard pieces' Taylor rows
    GD: jnp.ndarray  # (3, 2, 2, 3, n) their rows for the value and two rates
    t1: jnp.ndarray


class _SearchState(NamedTuple):
    """The search's loop state: the current grid point and the event buffers."""

    i: jnp.ndarray  # switches found so far
    t: jnp.ndarray  # time of the current grid state
    z: jnp.ndarray  # current grid state (n,)
    r: jnp.ndarray  # current regime
    first: jnp.ndarray  # whether t is a switch (or t = 0): the first block tests leaving at once
    done: jnp.ndarray  # scanned past t1 with nothing found
    held: jnp.ndarray  # both guards flagged in the current interval; guard 0's root is held
    held_root: jnp.ndarray  # that root (from the interval's grid state; inf for none)
    held_piece: jnp.ndarray  # its active piece
    T: jnp.ndarray  # (E,) switching times (inf beyond the last)
    Gd: jnp.ndarray  # (E,) guard that switched
    Pc: jnp.ndarray  # (E,) its active piece
    Zs: jnp.ndarray  # (E, n) state just before each switch


def _event_loop(make_step, consts: _SearchConsts, init: _SearchState) -> _SearchState:
    """Run the search's loop (`make_step(consts)` gives its body and its `active` test).

    Under vmap this is a custom batching rule rather than jax's own: jax batches a while loop
    whose condition differs between members by selecting the whole carry, event buffers
    included, between the new and the old state at every iteration, which on a 200-clearance
    sweep cost more than the search itself. Here the loop runs while any member is active, and
    the body leaves an inactive member unchanged by construction (its buffers change only at a
    switch), so nothing is selected whole."""

    @jax.custom_batching.custom_vmap
    def loop(consts, init):
        body, active = make_step(consts)
        return jax.lax.while_loop(active, body, init)

    @loop.def_vmap
    def loop_batched(axis_size, in_batched, consts, init):
        consts_b, init_b = in_batched
        consts = jax.tree_util.tree_map(jnp.asarray, consts)  # (unbatched leaves may be numpy)
        init = jax.tree_util.tree_map(
            lambda x, b: x if b else jnp.broadcast_to(x, (axis_size,) + jnp.shape(x)), init, init_b)
        axes = jax.tree_util.tree_map(lambda b: 0 if b else None, consts_b)

        def body(c):
            return jax.vmap(lambda k, s: make_step(k, batched=True)[0](s), in_axes=(axes, 0))(consts, c)

        def cond(c):
            return jnp.any(jax.vmap(lambda k, s: make_step(k, batched=True)[1](s), in_axes=(axes, 0))(consts, c))

        out = jax.lax.while_loop(cond, body, init)
        return out, jax.tree_util.tree_map(lambda _: True, out)

    return loop(consts, init)


class Exact(AbstractRoute):
    """Exact propagation of piecewise-linear scenes by matrix exponentials.

    **Arguments:**
    - `n_grid`: search grid points per shortest period of each regime (default 32). It bounds
      nothing about accuracy (there is no step error); it sets how finely the search looks for
      sign changes and interior extrema of the switching functions.
    - `block`: look-ahead grid points evaluated at once (default 8: scene 1's RMS objective
      took 1.16 ms at 8, 1.18 at 4, 1.25 at 16 and 1.38 at 32, one-off runs in one process).
      Grid states are products from the block's start, so the block changes them at round-off;
      how far that carries depends on the scene's conditioning (scene 1's 1000-clearance sweep:
      the RMS of 191 clearances moved by more than 1e-9 relative between blocks 32 and 8, at
      most 2.8e-4, where the rattling is chaotic; the gradient at the reference, 4e-8).
    - `max_events`: size of the event buffer, a static bound on the number of switches in
      [0, t1] (each contact is two). None (the default) compiles 256 and lets `simulate` grow it
      (fourfold, up to 65536) when a trajectory needs more; a number fixes it, and exceeding it
      raises an error that says so (or, with `throw=False`, sets `RESULTS.max_events_reached`).
    - `throw`: whether a failed solve raises (default) or returns its status in
      `Trajectory.result` with NaN values (`simulate(..., throw=...)` sets it).
    - `graze_margin`: interior minima whose Hermite estimate lies within
      `graze_margin * dt^2 * |l''|` of zero are resolved exactly (default 1e-2, about 100x the
      cubic interpolation error at n_grid = 32).
    - `levels`: levels of the replay's tables, which reach 32^levels steps of 1/32 of a
      regime's fastest period (a segment, or the span from the last switch to a save time, may
      be no longer). None (the default) lets `prepare` size them to [0, t1] where the scene's
      horizon and regimes are concrete (`levels_for`: 4, 6 or 8; scene 1 over 20 periods: 4),
      and compiles 6 where they are traced; a number (1 to 8) fixes them. Each level costs
      every segment a few small products (`python experiments/table_levels.py`: scene 1's RMS
      1.19 ms at 6 levels, 1.00 ms at 4).
    - `linear`: set by `prepare` (which `simulate` calls outside jit) when the scene is
      exactly the linear system of Eqs. 5-6 (d a concrete zero, unclamped Kelvin-Voigt): the
      horizon is then one matrix exponential, and no impacts are recorded (the walls coincide;
      every zero crossing of y would be one). Setting it by hand for any other scene is refused.
    """

    n_grid: int = eqx.field(static=True, default=32)
    block: int = eqx.field(static=True, default=8)
    max_events: int | None = eqx.field(static=True, default=None)
    graze_margin: float = eqx.field(static=True, default=1e-2)
    linear: bool = eqx.field(static=True, default=False)
    throw: bool = eqx.field(static=True, default=True)
    levels: int | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        if self.n_grid < 8:
            raise ValueError(f"Argument `n_grid` must be >= 8, but is {self.n_grid}.")
        if self.block < 1:
            raise ValueError(f"Argument `block` must be >= 1, but is {self.block}.")
        if self.max_events is not None and (isinstance(self.max_events, bool) or not isinstance(self.max_events, int)
                                            or self.max_events < 1):
            raise ValueError(f"Argument `max_events` must be None (sized by simulate) or an integer >= 1, but is "
                             f"{self.max_events!r}.")
        if self.levels is not None and (isinstance(self.levels, bool) or not isinstance(self.levels, int)
                                        or not 1 <= self.levels <= _MAX_LEVELS):
            raise ValueError(f"Argument `levels` must be None (sized by prepare) or an integer in [1, {_MAX_LEVELS}], "
                             f"but is {self.levels!r}.")

    @property
    def events(self) -> int:
        """The event buffer this route compiles with: `max_events`, or 256 where it is None (then
        `simulate` grows it on overflow)."""
        return _DEFAULT_EVENTS if self.max_events is None else self.max_events

    @property
    def table_levels(self) -> int:
        """The replay tables' levels this route compiles with: `levels`, or 6 where it is None."""
        return _LEVELS if self.levels is None else self.levels

    def prepare(self, scene):
        """`linear=True` where the scene is exactly the linear system of Eqs. 5-6 (`is_linear`:
        a concrete d = 0 with the unclamped law): the horizon is then one matrix exponential.
        `levels`, where None, sized to [0, t1] (`levels_for`) when that is concrete."""
        route = self
        if not route.linear and is_linear(scene):
            route = dataclasses.replace(route, linear=True)
        if route.levels is None:
            n = levels_for(scene)
            if n is not None:
                route = dataclasses.replace(route, levels=n)
        return route

    def supports(self, scene):
        if not is_piecewise_linear(scene.damper.contact):
            return (
                f"the exact route needs a piecewise-linear contact law (KelvinVoigt, "
                f"Clamped(KelvinVoigt), Restitution), not {type(scene.damper.contact).__name__}"
            )
        if not isinstance(scene.forcing, (NoForcing, Harmonic)):
            return f"the exact route handles no forcing or Harmonic, not {type(scene.forcing).__name__}"
        return None

    # ------------------------------------------------------------------ search
    def _search(self, model: LinearModel, scene, t1):
        K = self.block
        E = _buffer_size(self.events)
        dts = _grid_steps(model, scene, self.n_grid)
        ks = np.arange(K + 1, dtype=np.float64)  # (numpy: the loop below may close over no tracer)
        P = _powers(jax.vmap(lambda A, dt: expm(A * dt, _STEP_SQUARINGS))(model.A, dts), K)  # (3, K+1, n, n)
        # Taylor tables, once per trajectory: TP[r, j] = A_r^j / j!, and the guard pieces'
        # polynomial rows GC[r, g, p, j] = piece_{r,g,p} A_r^j / j!, so that within a search
        # interval the state and every guard are polynomials in the time s since a grid state,
        # each a single contraction with that state (no chains of small products in the loop)
        TP = jax.vmap(_taylor_table)(model.A)  # (3, 13, n, n)
        GC = jnp.sum(model.pieces[:, :, :, None, :, None] * TP[:, None, None], axis=-2)  # (3, 2, 2, 13, n)
        GD = GC[:, :, :, :3] * jnp.asarray([1.0, 1.0, 2.0])[:, None]  # value, rate, second rate

        def make_step(consts: _SearchConsts, batched: bool = False):
            """The search's loop body and its condition, over `consts` (which an outer
            vmap may batch: see `_event_loop`). `batched`: the body is for `_event_loop`'s
            batching rule, so it branches nowhere (a batched `lax.cond` is a select that
            broadcasts every operand, the tables it closes over included, to the batch); a
            lone trajectory's body refines and evaluates a switch only where there is one."""
            model, dts, P, TP, GC, GD, t1 = consts

            def next_event_parts(r):
                dt = _take(dts, r)

                def ell_at(g, s, C):
                    """Guard g at time s from its pieces' polynomials C (2, 13): value, rate, second
                    rate, active piece (the guard is the smaller piece)."""
                    vals, dvals, ddvals, d3vals = _poly3(C, s)
                    k = (vals[1] < vals[0]).astype(jnp.int64)
                    pick = lambda x: jnp.where(k == 1, x[1], x[0])  # noqa: E731
                    sg = _take(model.sign, r, g)
                    return sg * pick(vals), sg * pick(dvals), sg * pick(ddvals), sg * pick(d3vals), k

                def refine(g, C, h, a, b, da, db, kind):
                    """Root in [0, h] of guard g (pieces' polynomials C from a grid state), or inf.
                    kind: 0 sign change, 1 interior minimum (graze candidate), 2 leaving at once,
                    3 start excursion; -1 not flagged."""
                    tol = 1e-12 * h
                    c2, c3 = _hermite_coeffs(a, b, da, db, h)
                    # extremum of the cubic as the start for the exact extremum (kinds 1 and 3)
                    disc = jnp.sqrt(jnp.maximum(c2**2 - 3 * c3 * da, 0.0))
                    c3s = jnp.where(c3 != 0, c3, 1e-300)
                    ext0 = jnp.where(
                        jnp.abs(c3) * h > 1e-12 * jnp.abs(c2),
                        (-c2 + jnp.where(kind == 1, 1.0, -1.0) * disc) / (3 * c3s),
                        -da / jnp.where(c2 != 0, 2 * c2, 1.0),
                    )
                    # root of the cubic in [0, h] for a sign change (Newton on the cubic from the
                    # secant estimate): the exact Newton below then needs two or three iterations
                    cub = lambda s: (a + s * (da + s * (c2 + s * c3)), da + s * (2 * c2 + 3 * s * c3))  # noqa: E731
                    sr = jnp.clip(h * a / jnp.where(a != b, a - b, 1.0), 0.0, h)
                    for _ in range(4):
                        f, df = cub(sr)
                        sr = jnp.clip(sr - f / jnp.where(df != 0, df, 1.0), 0.0, h)
                    need_ext = (kind == 1) | (kind == 3)
                    dfun = lambda s: ell_at(g, s, C)[1:4]  # noqa: E731 (f', f'', f''')
                    s_ext = _newton_bracket(dfun, 0.0, h, jnp.sign(da), ext0, tol, need_ext)
                    l_ext = ell_at(g, s_ext, C)[0]
                    lo = jnp.where(kind == 3, s_ext, 0.0)
                    hi = jnp.where(kind == 1, s_ext, h)
                    has = jnp.where(kind == 1, l_ext <= 0, jnp.where(kind == 3, l_ext > 0, True))
                    # start the root search at the cubic's root in the bracket (bisection-safe)
                    root0 = jnp.where(kind == 0, sr, 0.5 * (lo + hi))
                    fun = lambda s: ell_at(g, s, C)[0:3]  # noqa: E731
                    need_root = (kind == 0) | (need_ext & has)
                    root = _newton_bracket(fun, lo, hi, 1.0, root0, tol, need_root)
                    root = jnp.where(kind == 3, jnp.where(l_ext > 0, root, 0.0), root)
                    root = jnp.where(kind == 2, 0.0, root)
                    has = has | (kind == 3)
                    piece = ell_at(g, root, C)[4]
                    return jnp.where(has, root, jnp.inf), piece

                def scan_block(tc, zc, first):
                    """The first flagged interval of the block from grid state zc at time tc: whether
                    there is one, what refine needs of it, and the block's end."""
                    Z = mv(_take(P, r), zc)  # (K+1, n)
                    tk = tc + ks * dt
                    ell, dell, ddell = _guard_values(_take(GD, r), _take(model.sign, r), Z)
                    a, b = ell[:-1], ell[1:]
                    da, db = dell[:-1], dell[1:]
                    curv = jnp.maximum(jnp.abs(ddell[:-1]), jnp.abs(ddell[1:]))
                    hmin = jax.vmap(jax.vmap(_hermite_min, (0, 0, 0, 0, None)), (1, 1, 1, 1, None), 1)(
                        a, b, da, db, dt
                    )
                    cross = (a > 0) & (b <= 0)
                    graze = (a > 0) & (b > 0) & (da < 0) & (db > 0) & (hmin < self.graze_margin * dt**2 * curv)
                    is0 = (jnp.arange(K) == 0)[:, None] & first
                    immediate = is0 & (a <= 0) & ((da < 0) | ((da == 0) & (ddell[:-1] < 0)))
                    excursion = is0 & (a <= 0) & (da > 0) & (b <= 0)
                    kind = jnp.where(
                        immediate, 2, jnp.where(excursion, 3, jnp.where(cross, 0, 1))
                    )
                    flag = (cross | graze | immediate | excursion) & _take(model.valid, r)[None, :]
                    flag = flag & (tk[:-1, None] < t1)
                    # the first flagged interval as a min-reduction (XLA:CPU's argmax, a
                    # reduction over (value, index) pairs, cost 0.2 ms an iteration in a
                    # 1000-member sweep, a sixth of the search)
                    first_k = jnp.min(jnp.where(jnp.any(flag, axis=1), jnp.arange(K), K))
                    found = first_k < K
                    kstar = jnp.minimum(first_k, K - 1)
                    at_k = tuple(_take(x, kstar) for x in (Z, a, b, da, db, kind, flag, tk)) + (
                        _take(tk, kstar + 1), _take(Z, kstar + 1))
                    return found, at_k, tk[K], Z[K]

                def refine_one(r, at_k, held):
                    """Refine one guard of a flagged interval: guard 0 where it is flagged and
                    not already held (see `body`), else guard 1. Its root (inf for none), the
                    guard and its active piece."""
                    z_a, a_k, b_k, da_k, db_k, kind_k, flag_k = at_k[:7]
                    g = jnp.where(held | ~flag_k[0], 1, 0)
                    C = jnp.sum(_take(GC, r, g) * z_a, axis=-1)  # (2 pieces, 13)
                    flag_g = _take(flag_k, g)
                    root, piece = refine(g, C, dt, _take(a_k, g), _take(b_k, g), _take(da_k, g), _take(db_k, g),
                                         jnp.where(flag_g, _take(kind_k, g), -1))
                    return jnp.where(flag_g, root, jnp.inf), g, piece

                return scan_block, refine_one

            # one flat loop (the module docstring; `_event_loop` runs it under vmap)
            def active(c: _SearchState):
                return ~c.done & (c.i < self.events)

            def body(c: _SearchState) -> _SearchState:
                """One block of the search from the member's grid state; a member that is no
                longer active (done, or out of event slots) comes back unchanged."""
                go = active(c)
                r = c.r
                scan_block, refine_one = next_event_parts(r)
                found, at_k, t_end, z_end = scan_block(c.t, c.z, c.first)
                found = found & go
                t_k, t_k1, z_k1, flag_k = at_k[7], at_k[8], at_k[9], at_k[6]

                def skip(r, at_k, held):
                    return jnp.asarray(jnp.inf), jnp.asarray(0), jnp.asarray(0)

                # a branch on a lone trajectory; in the batched body every member refines (the
                # Newton loops of members with nothing flagged stop at once). One guard per iteration:
                # where both are flagged in one interval (rare: a wall's graze candidate beside
                # the other's crossing), guard 0's root is held and the same block is scanned
                # again (the same values) to refine guard 1, and the earlier root wins (guard 0
                # on a tie)
                if batched:
                    root_g, g, p = refine_one(r, at_k, c.held)
                else:
                    root_g, g, p = jax.lax.cond(found, refine_one, skip, r, at_k, c.held)
                both = found & flag_k[0] & flag_k[1]
                hold = both & ~c.held
                take_held = both & c.held & (c.held_root <= root_g)
                root = jnp.where(hold, jnp.inf, jnp.where(take_held, c.held_root, root_g))
                g = jnp.where(take_held, 0, g)
                p = jnp.where(take_held, c.held_piece, p)
                t_ev = t_k + root
                hit = found & jnp.isfinite(root) & (t_ev <= t1)
                # the state at the switch, from the grid state by the same Taylor polynomial the
                # root was found on (the root is converged to 1e-12 of a grid step; the replay's
                # Newton step from its own matrix exponential then corrects by round-off only)
                s_ev = jnp.where(hit, root, 0.0)

                def taylor(z_a, s):
                    return _horner(mv(_take(TP, r), z_a), s)

                if batched:
                    zm = taylor(at_k[0], s_ev)
                else:  # (where there is no switch, zm is not used)
                    zm = jax.lax.cond(hit, taylor, lambda z_a, s: jnp.zeros_like(z_a), at_k[0], s_ev)
                zp = mv(_take(model.reset, r, g), zm)
                # the buffers change in one slot, and only at a switch (no select of whole
                # buffers: under vmap that cost more than the search itself)
                i = jnp.minimum(c.i, E - 1)
                T = _put(c.T, i, jnp.where(hit, t_ev, _take(c.T, i)))
                Gd = _put(c.Gd, i, jnp.where(hit, g, _take(c.Gd, i)))
                Pc = _put(c.Pc, i, jnp.where(hit, p, _take(c.Pc, i)))
                Zs = _put(c.Zs, i, jnp.where(hit, zm, _take(c.Zs, i)))
                # where to go on: from the switch (a new regime, its first block), after the
                # flagged interval that held none, or after the block; done once past t1 with
                # nothing found
                t_next = jnp.where(hit, t_ev, jnp.where(found, t_k1, t_end))
                z_next = jnp.where(hit, zp, jnp.where(found, z_k1, z_end))
                done = ~hit & jnp.where(found, t_k1 >= t1, t_end >= t1)
                move = go & ~hold  # a held interval is scanned again from the same state
                return _SearchState(
                    i=c.i + hit.astype(c.i.dtype),
                    t=jnp.where(move, t_next, c.t),
                    z=jnp.where(move, z_next, c.z),
                    r=jnp.where(hit, _take(model.target, r, g), r),
                    first=jnp.where(move, hit, c.first),
                    done=jnp.where(move, done, c.done),
                    held=jnp.where(go, hold, c.held),
                    held_root=jnp.where(hold, root_g, c.held_root),
                    held_piece=jnp.where(hold, p, c.held_piece),
                    T=T, Gd=Gd, Pc=Pc, Zs=Zs,
                )

            return body, active

        z0 = model.z0
        r0 = initial_regime(model, z0)
        init = _SearchState(
            i=jnp.asarray(0),
            t=jnp.zeros(()),
            z=z0,
            r=r0,
            first=jnp.asarray(True),
            done=jnp.asarray(False),
            held=jnp.asarray(False),
            held_root=jnp.asarray(jnp.inf),
            held_piece=jnp.asarray(0),
            T=jnp.full((E,), jnp.inf),
            Gd=jnp.zeros((E,), dtype=jnp.int64),
            Pc=jnp.zeros((E,), dtype=jnp.int64),
            Zs=jnp.zeros((E, model.n)),
        )
        out = _event_loop(make_step, _SearchConsts(model, dts, P, TP, GC, GD, t1), init)
        overflow = ~out.done
        return r0, out.T, out.Gd, out.Pc, out.Zs, out.i, overflow

    # ------------------------------------------------------------------ replay
    def run(self, scene, ts):
        model = linear_model(scene)  # raises NotImplementedError for scenes it cannot handle
        t1 = scene.t1
        if self.linear and not isinstance(scene.damper.contact, KelvinVoigt):
            raise ValueError("Exact(linear=True) needs d = 0 and the unclamped KelvinVoigt law.")
        if self.linear:
            t1 = eqx.error_if(t1, scene.damper.d != 0, "Exact(linear=True) needs d = 0.")
            # d = 0 with the unclamped law: both contact regimes are the same linear system
            # (Eqs. 5-6), so the whole horizon is one matrix exponential and there is no switch
            E = _buffer_size(self.events)
            r0, n_ev, overflow = jnp.asarray(RIGHT), jnp.asarray(0), jnp.asarray(False)
            T = jnp.full((E,), jnp.inf)
            Gd = Pc = jnp.zeros((E,), dtype=jnp.int64)
            Zs = jnp.zeros((E, model.n))
        else:
            # the search is traced without tangents: stopping the gradient at its inputs, not
            # only at its outputs, spares jax.grad a linearisation (and jacfwd a tangent-carrying
            # while loop) of an event search whose derivatives are all discarded
            r0, T, Gd, Pc, Zs, n_ev, overflow = self._search(*_no_tangents((model, scene, t1)))
        result = RESULTS.successful
        t1, result = record(
            self.throw, t1, result, overflow, RESULTS.max_events_reached,
            f"Exact route: more than max_events={self.events} switching events in [0, t1]. "
            "Pass Exact(max_events=...) larger, or shorten t1. (An inelastic restitution rule "
            "with the impact mass resting on a wall chatters without end: use a "
            "Kelvin-Voigt contact for that scene.)",
        )
        if model.restitution:
            t1, result = record(
                self.throw, t1, result, r0 != FREE, RESULTS.initial_penetration,
                "The initial state penetrates a wall (|x2 - x1| > d/2), which the rigid-wall "
                "restitution rule cannot start from.",
            )
        E = _buffer_size(self.events)  # a multiple of _CHUNK; entries past max_events stay empty
        valid = jnp.arange(E) < n_ev

        def keep_value(value, x):
            """`value` as the value, the derivative of `x` as the derivative."""
            return value + (x - jax.lax.stop_gradient(x))

        L = self.table_levels
        tb = _replay_tables(model, _grid_steps(model, scene, _N_GRID_REPLAY), L)

        # the regime before each event and each segment's length, from the search (which fixed
        # the times); the table entries are read in their own loops (`propagator`,
        # `integrals`), not in the sequential scan, which carries only the state
        def regimes(r, g):
            return _take(model.target, r, g), r

        _, r_before = jax.lax.scan(regimes, r0, Gd)
        T_prev = jnp.concatenate([jnp.zeros(1), T[:-1]])
        tau_s = jnp.where(valid, T - T_prev, 0.0)

        # each segment's table digits, and the tables' derivatives at its entries (`_entry_tangents`)
        digits, n_steps, seg_reach = jax.vmap(lambda r, tau: _digits(tb, r, tau))(r_before, tau_s)
        d_tables = _loop_tangents(tb, r_before, digits)

        # each segment's propagator, for a chunk's segments before its sequential scan: Phi_j =
        # e^{A s_j} prod_l P_{l, d_l}, the Taylor remainder e^{A s} as a matrix polynomial. The
        # scan then carries only the state (one matrix-vector product per event) and the
        # switching-time correction. A lax.map, not a vmap: a loop compiled whole reads each
        # segment's table entries in place, where a vmap would materialise them for every
        # segment (under a sweep's vmap, for every segment of every member: about 1.8 MB each)
        def propagator(args):
            r, tau, dig, n_i, d = args
            Pe, _, TPr, _ = _loop_entries(tb, r, dig, d)  # (`integrals` reads them again)
            s = tau - n_i * _take(tb.h, r)
            R = TPr[-1]
            for jj in range(_TAYLOR_ORDER - 1, -1, -1):
                R = R * s + TPr[jj]
            Phi = Pe[0]
            for lvl in range(1, len(Pe)):
                Phi = mm(Pe[lvl], Phi)
            return mm(R, Phi)

        def step(carry, inp):
            t_prev, z_prev, r_prev = carry
            t_s, g, p, ok, zm_search, Phi_i, reach_i, A, a, reset = inp
            tau = jnp.where(ok, t_s - t_prev, 0.0)
            # the state at the switch: its value is Phi z_prev; its derivative in the segment's
            # length (through the previous switch's time) is A z, added with a zero value
            zm = mv(Phi_i, z_prev)
            zm = zm + mv(A, jax.lax.stop_gradient(zm)) * (tau - jax.lax.stop_gradient(tau))
            # t_s is the search's converged time, so this correction is ~round-off in value; its
            # derivative is the implicit-function-theorem sensitivity of the switching time. The
            # values are the search's own (one trajectory, computed once): two computations of an
            # ill-conditioned impact sequence that differ at round-off would separate.
            # every step of the scan does the (cheap, branch-free) work and the idle steps
            # beyond n_events are masked: a lax.cond here would, under vmap, broadcast the
            # tables to the batch at every step (jax turns a batched cond into a select)
            dz = mv(A, zm)
            ell, dell = jnp.sum(a * zm), jnp.sum(a * dz)
            use = ok & (dell != 0)
            # the Newton step's tangent only (its value is zero: the search's converged time is
            # the value): dt/dtheta = -(dl/dtheta)/l', whatever the guard's round-off at the
            # replay's own state. With the value in the step, a slow exit (a stuck mass whose
            # clamped force falls through zero at l' ~ 1e-8, omega1/omega = 1e4) made the
            # round-off of l look like a correction of 4e-3 of a grid step
            ell_t = ell - jax.lax.stop_gradient(ell)
            dt = jnp.where(use, -ell_t / jnp.where(use, dell, 1.0), 0.0)
            # the check on the value: the replay's propagation (table products) reproduces the
            # search's state (grid products) at the switch, relative to the state's size
            zm_sg = jax.lax.stop_gradient(zm)
            scale = jnp.maximum(jnp.max(jnp.abs(zm_search)), jnp.max(jnp.abs(jax.lax.stop_gradient(z_prev))))
            consistent = jnp.max(jnp.abs(zm_sg - zm_search)) <= _CONSISTENT * scale
            zm = zm + dt * dz
            t_e = jnp.where(ok, keep_value(t_s, t_prev + tau + dt), t_prev)
            zm = jnp.where(ok, keep_value(zm_search, zm), zm)
            zp = mv(reset, zm)
            rn = _take(model.target, r_prev, g)
            new = (
                jnp.where(ok, t_e, t_prev),
                jnp.where(ok, zp, z_prev),
                jnp.where(ok, rn, r_prev),
            )
            return new, (t_e, zm, zp, r_prev, rn, consistent | ~ok, reach_i | ~ok)

        z0 = model.z0
        # the replay runs over chunks of _CHUNK events; a chunk forms its propagators, runs its
        # events and integrates its segments, and a chunk with no event is skipped by a
        # lax.cond (forward and backward), so that the cost follows n_events, not max_events.
        # Under vmap the cond stays a branch (`_any_member`): a chunk runs where any member has
        # an event in it (the members without are masked, as a lone trajectory's idle slots
        # are), where a batched predicate would run both branches for every member. The chunk
        # is rematerialised in reverse mode (`jax.checkpoint`): a skipped chunk would otherwise
        # write zeros for every residual of a run one. Scene 1 (134 switches), against the
        # propagators and integrals as loops over all slots (*one-off* A/B, one process):
        # forward 1.00 -> 0.94 ms at 256 slots and 1.58 -> 1.02 ms at 1024, value and
        # gradient 1.55 -> 1.39 and 4.64 -> 1.68 ms (136 slots: 1.20 -> 1.30 ms); a
        # 200-clearance sweep 1460 -> 1787/s one at a time and 1169 -> 1403/s as one vmap,
        # with gradients in (d, zeta1, x20) 305 -> 379/s and 140 -> 174/s
        # the regime's matrix, the switching guard's piece and the reset at each event, gathered
        # here rather than in the loop (where a gather's cotangent is a whole table per step;
        # see `_entry_tangents`). The regime before event j is r_before[j] wherever j is an event
        xs = (T, Gd, Pc, valid, Zs, seg_reach, model.A[r_before], model.pieces[r_before, Gd, Pc],
              model.reset[r_before, Gd])
        segs = (r_before, tau_s, digits, n_steps, d_tables)  # what the propagators and integrals read
        C = _CHUNK
        n_chunks = E // C
        xs_c = jax.tree_util.tree_map(lambda x: x.reshape((n_chunks, C) + x.shape[1:]), (xs, segs))

        def integrals(args):
            r, z, tau, dig, n_i, ok, d = args
            Pe, We, TPr, Qr = _loop_entries(tb, r, dig, d)
            return _apply(tb, r, z, tau, Pe, We, jnp.where(ok, n_i, 0.0), TPr, Qr)[1]

        def chunk(carry, xc):
            (T_c, Gd_c, Pc_c, valid_c, Zs_c, reach_c, A_c, a_c, reset_c), (r_c, tau_c, dig_c, n_c, d_c) = xc

            def run_chunk(carry):
                # the chunk's propagators, its events in sequence, then its segments' integrals
                # from their start states and lengths (which carry the derivatives through the
                # switches): segment j starts at event j-1 (the chunk's first, at the carry)
                Phi = jax.lax.map(propagator, (r_c, tau_c, dig_c, n_c, d_c))
                new, ys = jax.lax.scan(step, carry, (T_c, Gd_c, Pc_c, valid_c, Zs_c, Phi, reach_c, A_c, a_c, reset_c))
                te_c, zp_c = ys[0], ys[2]
                z_start = jnp.concatenate([carry[1][None], zp_c[:-1]])
                t_start = jnp.concatenate([carry[0][None], te_c[:-1]])
                ints = jax.lax.map(integrals, (r_c, z_start, jnp.where(valid_c, te_c - t_start, 0.0), dig_c, n_c,
                                               valid_c, d_c))
                return new, (ys, ints)

            def skip(carry):
                # what idle steps give: no time passes, the state and regime stay, consistency
                # holds, no integral (all masked downstream anyway); in `run_chunk`'s dtypes,
                # written out so that the chunk is traced once
                t_, z_, r_ = carry
                zz = jnp.broadcast_to(z_, (C,) + z_.shape)
                rr = jnp.broadcast_to(r_, (C,))
                ys = (jnp.broadcast_to(t_, (C,)), zz, zz, rr, rr, jnp.ones((C,), bool), jnp.ones((C,), bool))
                return carry, (ys, {name: jnp.zeros((C,), t_.dtype) for name in tb.Q})

            return jax.lax.cond(_any_member(valid_c[0]), run_chunk, skip, carry)

        (t_last, z_last, r_last), (ys_c, I_c) = jax.lax.scan(jax.checkpoint(chunk, prevent_cse=False),
                                                             (jnp.zeros(()), z0, r0), xs_c)
        flat = lambda y: y.reshape((E,) + y.shape[2:])  # noqa: E731
        te, zm, zp, rfrom, rto, consistent, reach_seg = jax.tree_util.tree_map(flat, ys_c)
        Iseg = jax.tree_util.tree_map(flat, I_c)
        _, I_last, last_reach = _segment(tb, r_last, z_last, t1 - t_last)
        # segment j runs from start j (t=0 or event j-1) to event j (or t1)
        quad = {name: jnp.concatenate([jnp.where(valid, Iseg[name], 0.0), jnp.zeros(1)]).at[n_ev].set(I_last[name])
                for name in Iseg}
        seg_regime = jnp.concatenate([r0[None], jnp.where(valid, rto, r_last)])
        seg_t0 = jnp.concatenate([jnp.zeros((1,)), jnp.where(valid, te, jnp.inf)])
        seg_z0 = jnp.concatenate([z0[None], zp])

        # energy removed at each event (restitution resets, clamped releases)
        Hm = sum(mechanical_energy(model, zm, rfrom))
        Hp = sum(mechanical_energy(model, zp, rto))
        jump = jnp.where(valid, Hm - Hp, 0.0)

        # states and running integrals at the save times
        seg_t0_sg = jax.lax.stop_gradient(seg_t0)
        j = jnp.clip(jnp.searchsorted(seg_t0_sg, ts, side="right") - 1, 0, E)

        def at(t, j):
            z, ints, ok = _segment(tb, _take(seg_regime, j), _take(seg_z0, j), t - _take(seg_t0, j))
            return z, ints, ok

        zs, part, reach_ts = jax.vmap(at)(ts, j)
        t1, result = record(
            self.throw, t1, result, ~(last_reach & jnp.all(reach_ts) & jnp.all(reach_seg)), RESULTS.replay_reach,
            f"Exact route: a segment without switches is longer than the replay's tables reach "
            f"({_K_REPLAY}^{L} steps of 1/{_N_GRID_REPLAY} of the regime's fastest period): pass "
            f"Exact(levels=...) larger (at most {_MAX_LEVELS}), or shorten t1.",
        )
        # (after the reach: a segment beyond the tables' reach also disagrees with the search)
        t1, result = record(
            self.throw, t1, result, ~jnp.all(consistent), RESULTS.ill_conditioned,
            f"Exact route: the replay's propagation of a segment disagrees with the search's state "
            f"at a switch by more than {_CONSISTENT:g} of the state (round-off amplified by a stiff "
            "or far-from-normal regime over a long segment). Check the scene's parameters, or "
            "compare with jaxdamper.Hybrid(solver=diffrax.Kvaerno5()).",
        )
        csum = jax.tree_util.tree_map(lambda q: jnp.concatenate([jnp.zeros(1), jnp.cumsum(q)]), quad)
        cum = jax.tree_util.tree_map(lambda c, p: c[j] + p, csum, part)
        jumps_before = jnp.concatenate([jnp.zeros(1), jnp.cumsum(jump)])[j]
        es, ke2, pe = mechanical_energy(model, zs, seg_regime[j])
        energy = EnergyAccount(
            structural=es,
            impact_kinetic=ke2,
            contact_potential=pe,
            dissipated_structure=cum["d_struct"],
            dissipated_contact=cum["d_contact"] + jumps_before,
            external_work=cum["w_ext"],
        )
        total = jax.tree_util.tree_map(jnp.sum, quad)
        impacts = impacts_from_events(model.restitution, te, zm, zp, rfrom, rto, valid, r0, z0, model.c_v1)
        return self.finish(Trajectory(
            ts=ts,
            x1=zs @ model.c_x1,
            v1=zs @ model.c_v1,
            x2=zs[:, 2],
            v2=zs[:, V2],
            impacts=impacts,
            energy=energy,
            int_x1_sq=total["x1sq"],
            int_energy=total["energy"],
            t1=t1,
            n_events=n_ev,
            int_energy_ts=cum["energy"],
            x_tip=zs @ model.c_tip,
            int_tip_sq=total["tipsq"],
        ), result)


def _min_step(scene):
    return jnp.min(_grid_steps(linear_model(scene), scene, _N_GRID_REPLAY))


_min_step_jit = eqx.filter_jit(_min_step)


def _reads_any(fn, treedef, leaves, which) -> bool:
    """Whether `fn(tree)` (tree = `treedef` of `leaves`) reads any of the leaves flagged in
    `which`: a walk over `fn`'s jaxpr that marks every equation with a marked input (so a
    value selected away by `where` still counts as read: the answer errs towards True)."""
    closed = jax.make_jaxpr(lambda *xs: fn(jax.tree_util.tree_unflatten(treedef, xs)))(*leaves)
    jaxpr = closed.jaxpr
    marked = {v for v, w in zip(jaxpr.invars, which) if w}
    for eqn in jaxpr.eqns:
        if any(not isinstance(v, Literal) and v in marked for v in eqn.invars):
            marked.update(eqn.outvars)
    return any(not isinstance(v, Literal) and v in marked for v in jaxpr.outvars)


def levels_for(scene, t1=None) -> int | None:
    """The fewest replay-table levels that reach a segment as long as `t1` (default the scene's
    horizon) in the scene's fastest regime: the smallest L with 32^L > t1/h_min, rounded up to 4,
    6 or 8, so that a loop over horizons or contact stiffnesses compiles few variants (4 reach
    10^6 steps: scene 1 over 20 periods needs 4e4, a stability-map cell at omega1/omega = 1e4,
    zeta1 0.5, over 2 periods 1.1e6). None where the horizon or a regime's parameters are traced
    (under jit), so that they cannot be read."""
    t1 = scene.t1 if t1 is None else t1
    if isinstance(t1, jax.core.Tracer):
        return None
    leaves, treedef = jax.tree_util.tree_flatten(scene)
    traced = [isinstance(x, jax.core.Tracer) for x in leaves]
    if any(traced):
        # under a trace (once per compilation): the step is computed where it depends on no
        # traced value (a sweep over d still sizes its tables), by the jitted function on the
        # concrete leaves with zeros for the traced ones, which it does not read
        # (`_reads_any`). Computing it op by op here instead (`jax.ensure_compile_time_eval`)
        # dispatched a hundred small eager computations: 1.25 s of the first call of scene
        # 1's RMS objective in (zeta1, x20, d), whose whole trace took 3.0 s
        if _reads_any(_min_step, treedef, leaves, traced):
            return None
        leaves = [np.zeros(x.aval.shape, x.aval.dtype) if t else x for x, t in zip(leaves, traced)]
        with jax.ensure_compile_time_eval():
            h = _min_step_jit(jax.tree_util.tree_unflatten(treedef, leaves))
    else:
        h = _min_step_jit(scene)  # (one small compilation per kind of scene; eagerly ~11 ms a call)
    steps = float(t1) / float(h)
    if not math.isfinite(steps):
        return None
    L = 1
    while L < _MAX_LEVELS and float(_K_REPLAY) ** L <= steps:
        L += 1
    return min(max(L + L % 2, _MIN_LEVELS), _MAX_LEVELS)  # few variants: scenes share compilations


def is_linear(scene) -> bool:
    """True when the clearance is a concrete zero and the law is the unclamped Kelvin-Voigt
    spring-dashpot: then the scene is exactly the linear system of Eqs. 5-6. A traced d (being
    differentiated) keeps the switching machinery, which is exact there too."""
    d = scene.damper.d
    if isinstance(d, jax.core.Tracer) or not isinstance(scene.damper.contact, KelvinVoigt):
        return False
    return float(d) == 0.0


def impacts_from_events(restitution, te, zm, zp, rfrom, rto, valid, r0, z0, c_v1=None):
    """Pair the switching events into contacts (entry, then the exit that follows it). A start
    inside a contact counts as a contact from t = 0. `c_v1` gives the structure's velocity at
    the damper (default: state entry 1)."""
    if c_v1 is None:
        c_v1 = jnp.zeros(z0.shape[0]).at[V1].set(1.0)
    vrel_m = zm[:, V2] - zm @ c_v1
    vrel_p = zp[:, V2] - zp @ c_v1
    wall_of = jnp.asarray([0, 1, -1])
    if restitution:
        nan = jnp.nan
        wall = jnp.where(vrel_m > 0, 1, -1)
        return Impacts(
            t_start=jnp.where(valid, te, nan),
            t_end=jnp.where(valid, te, nan),
            wall=jnp.where(valid, wall, 0),
            v_rel_before=jnp.where(valid, vrel_m, nan),
            v_rel_after=jnp.where(valid, vrel_p, nan),
            valid=valid,
        )
    # prepend the initial state as a pseudo-event entering regime r0 at t = 0
    te = jnp.concatenate([jnp.zeros(1), te])
    vrel_m = jnp.concatenate([jnp.full(1, jnp.nan), vrel_m])
    vrel_p = jnp.concatenate([(z0[V2] - z0 @ c_v1)[None], vrel_p])
    rto = jnp.concatenate([r0[None], rto])
    entry_from_free = jnp.concatenate([r0[None] != FREE, valid & (rfrom == FREE)])
    valid = jnp.concatenate([jnp.ones(1, bool), valid])
    entry = valid & entry_from_free & ((rto == RIGHT) | (rto == LEFT))
    nxt_valid = jnp.concatenate([valid[1:], jnp.zeros(1, bool)])
    t_end = jnp.where(nxt_valid, jnp.concatenate([te[1:], jnp.full(1, jnp.nan)]), jnp.nan)
    v_after = jnp.where(nxt_valid, jnp.concatenate([vrel_m[1:], jnp.full(1, jnp.nan)]), jnp.nan)
    return Impacts(
        t_start=jnp.where(entry, te, jnp.nan),
        t_end=jnp.where(entry, t_end, jnp.nan),
        wall=jnp.where(entry, wall_of[rto], 0),
        v_rel_before=jnp.where(entry, vrel_p, jnp.nan),
        v_rel_after=jnp.where(entry, v_after, jnp.nan),
        valid=entry,
    )
