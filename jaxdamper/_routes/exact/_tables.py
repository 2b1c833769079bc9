r"""The replay's tables: every segment of a trajectory as a handful of matrix-vector products.

A segment of length $\tau$ in regime $r$ is propagated by table entries $e^{A_r k 32^l h_r}$
(base-32 digits $k$ of $\tau$ in steps $h_r$, one entry per level $l$) and a Taylor remainder,
with no loop, branch or matrix exponential per segment (`_replay_tables`, `_apply`).

Integrals of quadratic forms (the RMS of $x_1$, dissipated energies, external work) are exact:
over one step $h$, $\int_0^h e^{A^\top t} Q e^{A t} dt$ comes from one exponential of the block
matrix $\begin{bmatrix}-A^\top & Q\\0 & A\end{bmatrix}h$ (Van Loan 1978); longer spans are
sums of congruent copies of it, and the remainder is integrated by Gauss-Legendre.

The forms travel in *groups*, each an array with a form axis F just before the matrix axes.
Under a jitted metric each form is its own group (F = 1) from the tables to the sums, so that
dead-code elimination drops the forms the metric does not read; where every output is kept
(`simulate` called outside jit) the six are one group (F = 6), which XLA compiles once instead
of six times (`Exact(stack_forms=...)`)."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..._linalg import expm, mm, mv
from ..._model import V2, LinearModel
from ._kernels import _poly_eval, _powers, _take, _taylor_table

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
    W: dict  # group -> (L, 3, K+1, F, n, n): int_0^{k K^l h} e^{A^T t} Q_f e^{A t} dt
    TP: jnp.ndarray  # (3, 13, n, n) A^j / j!
    Q: dict  # group -> (3, F, n, n), the group's quadratic forms per regime
    C: dict  # group -> (3, F, n) for a group of rank-one forms, Q_f = c_f c_f^T (`_RANK_ONE`)
    groups: dict = eqx.field(static=True)  # group -> the names of its F forms, in order


def _unstack(tb: _Tables, by_group):
    """{form name: value} from {group: values with the form axis last}."""
    return {name: v[..., i] for g, v in by_group.items() for i, name in enumerate(tb.groups[g])}


def _forms(model: LinearModel):
    """The quadratic forms integrated over the trajectory, name -> (3, n, n) per regime (names
    in _FORMS): x1^2, tip^2, structural energy, structural dissipation rate, contact
    dissipation rate (zero in free flight), external power.

    Each form is its own array through the tables, the segments and the sums (no stacked form
    axis), so that jit's dead-code elimination drops every form a metric does not read: the
    RMS objective integrates x1^2 alone (see the performance page for what that saves)."""
    a = jnp.zeros_like(model.c_v1).at[V2].set(1.0) - model.c_v1  # relative velocity
    Pext = model.P_ext if model.forced else jnp.zeros_like(model.Q_diss)
    base = [None, None, 0.5 * model.Q_energy, model.Q_diss, model.m * model.c1_over_m * jnp.outer(a, a),
            0.5 * (Pext + Pext.T)]
    regimes = jnp.ones((3, 1, 1))
    Q = {name: q[None] * regimes for name, q in zip(_FORMS, base) if q is not None}
    Q.update({name: c[:, :, None] * c[:, None, :] for name, c in _rank_one(model).items()})  # (c . z)^2
    Q["d_contact"] = Q["d_contact"] * jnp.asarray([0.0, 1.0, 1.0])[:, None, None]  # free flight: none
    return Q


_RANK_ONE = ("x1sq", "tipsq")  # the forms that are squares of one linear form, (c . z)^2


def _rank_one(model: LinearModel):
    """The rank-one forms' vectors, name -> (3, n) per regime: x1^2 = (c_x1 . z)^2 and
    tip^2 = (c_tip . z)^2 (`_forms` builds those forms from them, as outer products)."""
    regimes = jnp.ones((3, 1))
    return {"x1sq": model.c_x1[None] * regimes, "tipsq": model.c_tip[None] * regimes}


def _replay_tables(model: LinearModel, h, levels: int = _LEVELS, stacked: bool = False, forms=_FORMS) -> _Tables:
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
    product and a quadratic form per integral, so `Exact.prepare` sizes them to the horizon.
    `stacked`: the forms as one group (see the module docstring), else one group each.
    `forms`: the names (in _FORMS) of the forms integrated; the others are not built at all."""
    K, L = _K_REPLAY, levels
    n = model.n
    Qs = _forms(model)
    forms = tuple(name for name in _FORMS if name in forms)  # _FORMS' order
    if not forms:
        groups = {}
    elif stacked:
        groups = {"all": forms}
    else:
        groups = {name: (name,) for name in forms}
    Q = {g: jnp.stack([Qs[name] for name in names], axis=1) for g, names in groups.items()}  # (3, F, n, n)
    cs = _rank_one(model)
    C = {g: jnp.stack([cs[name] for name in names], axis=1) for g, names in groups.items()
         if all(name in _RANK_ONE for name in names)}  # (3, F, n)
    h = jax.lax.stop_gradient(h)  # the step only organises the tables; results do not depend on it
    P1 = jax.vmap(lambda A, dt: expm(A * dt, _STEP_SQUARINGS))(model.A, h)  # (3, n, n)

    def w_step(A, Qf, dt):  # int_0^dt e^{A^T t} Qf e^{A t} dt (Van Loan), Qf scaled to O(1)
        c = jax.lax.stop_gradient(jnp.max(jnp.abs(Qf)))
        c = jnp.where(c > 0, c, 1.0)
        top = jnp.concatenate([-A.T, Qf / c], axis=1)
        bot = jnp.concatenate([jnp.zeros((n, n)), A], axis=1)
        F = expm(jnp.concatenate([top, bot], axis=0) * dt, _STEP_SQUARINGS)
        return c * mm(F[n:, n:].T, F[:n, n:])

    w_forms = jax.vmap(w_step, in_axes=(None, 0, None))  # over a group's forms
    W1 = {g: jax.vmap(w_forms)(model.A, Qg, h) for g, Qg in Q.items()}  # each (3, F, n, n)

    def level(carry, _):
        P1, W1 = carry
        P = _powers(P1, K)  # (3, K+1, n, n)
        PK = P[:, :K, None]  # (3, K, 1, n, n): broadcast over a group's forms
        PT = jnp.swapaxes(PK, -1, -2)
        W, Wn = {}, {}
        for g, W1g in W1.items():
            terms = mm(mm(PT, W1g[:, None]), PK)  # (3, K, F, n, n)
            W[g] = jnp.concatenate([jnp.zeros_like(terms[:, :1]), jnp.cumsum(terms, axis=1)], axis=1)
            Wn[g] = W[g][:, K]
        return (P[:, K], Wn), (P, W)

    # a scan over the levels, not a Python loop: XLA:CPU compiles a loop whole (see
    # `jaxdamper._config.configure_xla_cpu`), where the unrolled levels ran as some 100 separate kernels
    _, (Ps, Ws) = jax.lax.scan(level, (P1, W1), None, length=L)
    TP = jax.vmap(_taylor_table)(model.A)
    overflow = ("Exact route: the matrix exponential of one grid step overflowed (a regime matrix far "
                "from normal, or a non-finite parameter); check the scene's parameters.")
    P_all = eqx.error_if(Ps, ~jnp.all(jnp.isfinite(Ps[0])), overflow)
    # each form's check rides on its own table, so that a form the metric drops takes its check along
    Ws = {g: eqx.error_if(Wg, ~jnp.all(jnp.isfinite(Wg[0])), overflow) for g, Wg in Ws.items()}
    return _Tables(h=h, P=P_all, W=Ws, TP=TP, Q=Q, C=C, groups=groups)


def _quad(Wf, z):
    """z^T W_f z for forms (..., n, n): shape (...)."""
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
    regime r uses: (L P entries (n, n), L W entries {group: (F, n, n)}, whole steps, within reach)."""
    digits, n_steps, ok = _digits(tb, r, tau)
    Pe = [_take(tb.P, lvl, r, digits[lvl]) for lvl in range(len(digits))]
    We = [{g: _take(Wg, lvl, r, digits[lvl]) for g, Wg in tb.W.items()} for lvl in range(len(digits))]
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
    return dict(P=_entry_tangents(tb.P, *index), W={g: _entry_tangents(Wg, *index) for g, Wg in tb.W.items()})


def _loop_entries(tb: _Tables, r, digits, d, levels=None):
    """What one segment of the replay's loops reads of the tables: the values from the tables
    behind `stop_gradient`, the derivatives from the segment's slice `d` of `_loop_tangents`.
    (P entries [L of (n, n)], W entries [L of {group: (F, n, n)}], TP[r], {group: Q[r]},
    {group: C[r]}.) `levels`: read the first this many levels only (default all), for a
    segment whose digits above them are zero (their entries are the identity and zero, so
    leaving them out changes nothing). The small per-regime tables TP, Q and C are read in the
    loop as they are: their tangents gathered outside took a lone value_and_grad in (d, zeta1,
    x20) from 2.7 to 3.1 ms and changed a sweep's by noise (*one-off*)."""
    sg = jax.lax.stop_gradient
    L = tb.P.shape[0] if levels is None else levels
    Pe = [_take(sg(tb.P), lvl, r, digits[lvl]) + d["P"][lvl] for lvl in range(L)]
    We = [{g: _take(sg(Wg), lvl, r, digits[lvl]) + d["W"][g][lvl] for g, Wg in tb.W.items()}
          for lvl in range(L)]
    return (Pe, We, _take(tb.TP, r), {g: _take(Qg, r) for g, Qg in tb.Q.items()},
            {g: _take(Cg, r) for g, Cg in tb.C.items()})



def _apply(tb: _Tables, r, z, tau, Pe, We, n_steps, TPr=None, Qr=None, Cr=None):
    """State after the segment from z, and its integrals {group: (F,)}, given its table entries
    (and the regime's Taylor table, forms and rank-one vectors, `TPr`, `Qr` and `Cr`, read from
    `tb` if not given); tau carries the derivative (through the Taylor remainder
    s = tau - n_steps h)."""
    TPr = _take(tb.TP, r) if TPr is None else TPr
    Qr = {g: _take(Qg, r) for g, Qg in tb.Q.items()} if Qr is None else Qr
    Cr = {g: _take(Cg, r) for g, Cg in tb.C.items()} if Cr is None else Cr
    s = jnp.maximum(tau, 0.0) - n_steps * _take(tb.h, r)
    ints = {g: jnp.zeros((len(names),), z.dtype) for g, names in tb.groups.items()}
    for lvl in range(len(Pe)):
        ints = {g: ints[g] + _quad(We[lvl][g], z) for g in ints}
        z = mv(Pe[lvl], z)
    # remainder: z(t) = sum_j U_j t^j on [0, s], its integrals by 8-point Gauss-Legendre (exact
    # to degree 15; the integrand's Taylor terms beyond are (2 rho s)^16/16! ~ 2e-20 relative)
    U = mv(TPr, z)  # (13, n)
    tn = 0.5 * s * (1.0 + _GL_X)  # (8,)
    # Horner's rule (`_poly_eval`): as a contraction with the nodes' monomials, XLA:CPU fused the
    # powers into the reduction and recomputed them for every output (performance page, item 13)
    if any(g not in Cr for g in Qr):
        Zn = _poly_eval(U, tn[:, None])  # (8, n)
    for g, Qg in Qr.items():  # Qg (F, n, n)
        if g in Cr:
            # a rank-one form (c . z)^2: the scalar polynomial c . z(t) at the nodes, squared
            # (its coefficients c . U_j: a twelfth of the work of the state at the nodes)
            pn = _poly_eval(jnp.sum(U[:, None, :] * Cr[g][None], axis=-1), tn[:, None])  # (8, F)
            ints[g] = ints[g] + 0.5 * s * jnp.sum(_GL_W[:, None] * pn * pn, axis=0)
            continue
        QZ = jnp.sum(Qg[None] * Zn[:, None, None, :], axis=-1)  # (8, F, n)
        ints[g] = ints[g] + 0.5 * s * jnp.sum(_GL_W[:, None] * jnp.sum(QZ * Zn[:, None, :], axis=-1), axis=0)
    return _poly_eval(U, s), ints


def _segment(tb: _Tables, r, z, tau):
    """State after a segment of length tau >= 0 in regime r from z, its integrals {form name: ()}, and
    whether tau is within the tables' reach. Branch-free and loop-free, so that it batches
    under vmap without broadcasting the tables."""
    Pe, We, n_steps, ok = _entries(tb, r, tau)
    zs, ints = _apply(tb, r, z, tau, Pe, We, n_steps)
    return zs, _unstack(tb, ints), ok
