r"""The exact route's first pass, the search: the switching times, guards and states of a
trajectory (not differentiated; the replay, `_replay`, carries the derivatives).

From the current state, a look-ahead block of `block` grid states $e^{A_r k\Delta_r} z$ is
formed at once (one batched matvec with precomputed propagators; $\Delta_r$ is `1/n_grid` of
the regime's shortest period; a lone trajectory's blocks in a contact regime hold
`contact_block` states, enough to reach a typical contact's exit at once). Each interval is
tested for a sign change of every guard $\ell$ and, with the exact derivatives at both ends,
for an interior minimum (a grazing candidate); a candidate is resolved by locating the
extremum exactly (Newton on $\dot\ell$) and testing its sign, so a contact whose entry and
exit fall inside one interval is not missed. Within an interval the guard is a degree-12
polynomial in time (the Taylor series of $e^{A s}$ from the grid state, tabulated once per
trajectory), and brackets are refined by safeguarded Newton on it.

The search is one flat loop: an iteration scans one block from the current grid state and,
where the block holds a flagged interval, refines it (a `lax.cond`, so a lone trajectory
refines only there) and records the switch, or goes on after the interval. Under vmap (a
sweep) the loop's own batching rule (`_event_loop`) runs the batched body while any member is
active, and a member that is done is left unchanged by construction: jax's rule for a while
loop would select the whole carry, event buffers included, at every iteration, and nested loops
(per switch, per block) would run each switch at the pace of the slowest member (*one-off* A/B,
scene 1's 200-clearance vmap: the search took 1.72 ms a member that way and takes 0.64 ms;
`python experiments/sweep_memory.py` measures whole sweeps)."""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..._linalg import expm, mv
from ..._model import FREE, LinearModel, initial_regime
from ._kernels import (
    _derivative_rows,
    _hermite_coeffs,
    _hermite_dip,
    _materialized,
    _newton_bracket,
    _poly3_rows,
    _poly_eval,
    _powers,
    _put,
    _take,
    _taylor_table,
)
from ._tables import _STEP_SQUARINGS

_TWO_PI = 2.0 * jnp.pi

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
    GD (2 guards, P pieces, 3, n) holds the pieces' rows for the value and its two rates; a
    guard is the smaller of its pieces (P = 1 where they coincide: `LinearModel.clamped`)."""
    W = jnp.sum(GD[None] * Z[:, None, None, None, :], axis=-1)  # (k, 2, P, 3)
    if W.shape[2] == 1:
        W = W[:, :, 0]
    else:
        second = W[:, :, 1, 0] < W[:, :, 0, 0]
        W = jnp.where(second[..., None], W[:, :, 1], W[:, :, 0])  # (k, 2, 3)
    return sign * W[..., 0], sign * W[..., 1], sign * W[..., 2]


_CHUNK = 8  # replay events per chunk; chunks past the last event are skipped


_DEFAULT_EVENTS = 256


def _buffer_size(max_events):
    """Event buffers hold a whole number of replay chunks."""
    return -(-max_events // _CHUNK) * _CHUNK


class Found(NamedTuple):
    """What the search found: the event buffers (E slots, E a multiple of `_CHUNK`; entries
    past `n_events` are empty) and whether it ran out of slots before t1."""

    r0: jnp.ndarray  # regime at t = 0
    T: jnp.ndarray  # (E,) switching times (inf beyond the last)
    Gd: jnp.ndarray  # (E,) guard that switched
    Pc: jnp.ndarray  # (E,) its active piece
    Zs: jnp.ndarray  # (E, n) state just before each switch
    n_events: jnp.ndarray  # switches found
    overflow: jnp.ndarray  # the buffer filled before t1 was reached


class _SearchConsts(NamedTuple):
    """What the search's loop reads (per trajectory; batched under a sweep's vmap)."""

    model: LinearModel
    dts: jnp.ndarray  # (3,) grid step per regime
    P: jnp.ndarray  # (3, block+1, n, n) grid propagators e^{A_r k dt_r}
    P_contact: jnp.ndarray  # (3, contact_block+1, n, n) the same, for a lone trajectory's contact blocks
    TP: jnp.ndarray  # (3, 13, n, n) Taylor tables A_r^j / j!
    GC: jnp.ndarray  # (3, 2, P, 13, n) guard pieces' Taylor rows (P = 1 or 2)
    GD: jnp.ndarray  # (3, 2, P, 3, n) their rows for the value and two rates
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



def _guard_at(sign, s, R):
    """A guard at time s from its pieces' polynomials from a grid state, given as their
    derivative rows R (P, 4, 13) (`_derivative_rows`; the guard is the smaller piece, times
    `sign`; P = 1 where the pieces coincide): its value, rate, second and third rates, and the
    active piece."""
    vals, dvals, ddvals, d3vals = _poly3_rows(R, s)
    if R.shape[0] == 1:
        k = jnp.zeros((), jnp.int64)
        pick = lambda x: x[0]  # noqa: E731
    else:
        k = (vals[1] < vals[0]).astype(jnp.int64)
        pick = lambda x: jnp.where(k == 1, x[1], x[0])  # noqa: E731
    return sign * pick(vals), sign * pick(dvals), sign * pick(ddvals), sign * pick(d3vals), k


# what a flagged interval holds for a guard (`_refine`'s `kind`)
_CROSSING, _GRAZE, _LEAVING, _EXCURSION, _NOT_FLAGGED = 0, 1, 2, 3, -1


def _refine(sign, C, h, a, b, da, db, kind):
    """The switching time in [0, h] of a guard (`sign`, pieces' polynomials C from the interval's
    grid state; ends a, b with rates da, db), or inf where there is none, and its active piece.
    kind: `_CROSSING` (a > 0 >= b), `_GRAZE` (an interior minimum of a positive guard: a switch
    where the minimum is <= 0), `_LEAVING` (a guard <= 0 at a switch's state, falling: the
    regime is left at once), `_EXCURSION` (a guard <= 0 at a switch's state, rising and back
    at or below zero by the interval's end: the regime is left where the guard falls back
    through zero if it rose above it in between, else at once), or `_NOT_FLAGGED` (no root is
    sought: `_refine_one` discards the result)."""
    tol = 1e-12 * h
    c2, c3 = _hermite_coeffs(a, b, da, db, h)
    # extremum of the cubic as the start for the exact extremum (graze and excursion)
    disc = jnp.sqrt(jnp.maximum(c2**2 - 3 * c3 * da, 0.0))
    c3s = jnp.where(c3 != 0, c3, 1e-300)
    ext0 = jnp.where(
        jnp.abs(c3) * h > 1e-12 * jnp.abs(c2),
        (-c2 + jnp.where(kind == _GRAZE, 1.0, -1.0) * disc) / (3 * c3s),
        -da / jnp.where(c2 != 0, 2 * c2, 1.0),
    )
    # root of the cubic in [0, h] for a sign change (Newton on the cubic from the
    # secant estimate): the exact Newton below then needs two or three iterations
    cub = lambda s: (a + s * (da + s * (c2 + s * c3)), da + s * (2 * c2 + 3 * s * c3))  # noqa: E731
    sr = jnp.clip(h * a / jnp.where(a != b, a - b, 1.0), 0.0, h)
    for _ in range(4):
        f, df = cub(sr)
        sr = jnp.clip(sr - f / jnp.where(df != 0, df, 1.0), 0.0, h)
    need_ext = (kind == _GRAZE) | (kind == _EXCURSION)
    R = _derivative_rows(C, 4)  # (P, 4, 13): once for the six evaluations below
    dfun = lambda s: _guard_at(sign, s, R)[1:4]  # noqa: E731 (f', f'', f''')
    s_ext = _newton_bracket(dfun, 0.0, h, jnp.sign(da), ext0, tol, need_ext)
    l_ext = _guard_at(sign, s_ext, R)[0]
    lo = jnp.where(kind == _EXCURSION, s_ext, 0.0)
    hi = jnp.where(kind == _GRAZE, s_ext, h)
    has = jnp.where(kind == _GRAZE, l_ext <= 0, jnp.where(kind == _EXCURSION, l_ext > 0, True))
    # start the root search at the cubic's root in the bracket (bisection-safe)
    root0 = jnp.where(kind == _CROSSING, sr, 0.5 * (lo + hi))
    fun = lambda s: _guard_at(sign, s, R)[0:3]  # noqa: E731
    need_root = (kind == _CROSSING) | (need_ext & has)
    root = _newton_bracket(fun, lo, hi, 1.0, root0, tol, need_root)
    root = jnp.where(kind == _EXCURSION, jnp.where(l_ext > 0, root, 0.0), root)
    root = jnp.where(kind == _LEAVING, 0.0, root)
    has = has | (kind == _EXCURSION)
    piece = _guard_at(sign, root, R)[4]
    return jnp.where(has, root, jnp.inf), piece


class _Interval(NamedTuple):
    """A block's first flagged interval (each guard's values at its ends, and its flags): what
    `_refine_one` reads, and where the search goes on after it."""

    z: jnp.ndarray  # (n,) grid state at its start
    a: jnp.ndarray  # (2,) the guards at its start
    b: jnp.ndarray  # (2,) at its end
    da: jnp.ndarray  # (2,) their rates at its start
    db: jnp.ndarray  # (2,) at its end
    kind: jnp.ndarray  # (2,) each guard's kind of flag (`_refine`)
    flag: jnp.ndarray  # (2,) which guards are flagged
    t: jnp.ndarray  # its start time
    t_end: jnp.ndarray  # its end time
    z_end: jnp.ndarray  # (n,) grid state at its end


def _scan_block(consts: _SearchConsts, r, tc, zc, first, graze_margin, guards=2, P=None):
    """The block of grid states from zc (at time tc, in regime r): whether an interval is
    flagged, the first flagged one (`_Interval`), and the block's end time and state. `first`:
    tc is a switch (or t = 0), so the first interval also tests leaving the regime at once.
    `guards`: 2, or 1 to test guard 0 alone (a contact regime, where guard 1 is never valid:
    `_model.base.assemble`); the interval then reads guard 1 as not flagged. `P`: the block's
    propagators (default `consts.P`; a lone trajectory's contact blocks pass `consts.P_contact`)."""
    model, t1 = consts.model, consts.t1
    dt = _take(consts.dts, r)
    P = consts.P if P is None else P
    K = P.shape[1] - 1
    ks = np.arange(K + 1, dtype=np.float64)
    Z = mv(_take(P, r), zc)  # (K+1, n)
    tk = tc + ks * dt
    ell, dell, ddell = _guard_values(_take(consts.GD, r)[:guards], _take(model.sign, r)[:guards], Z)
    a, b = ell[:-1], ell[1:]
    da, db = dell[:-1], dell[1:]
    curv = jnp.maximum(jnp.abs(ddell[:-1]), jnp.abs(ddell[1:]))
    hmin = _hermite_dip(a, b, da, db, dt)  # (the minimum where da < 0 < db, which `graze` requires)
    cross = (a > 0) & (b <= 0)
    graze = (a > 0) & (b > 0) & (da < 0) & (db > 0) & (hmin < graze_margin * dt**2 * curv)
    is0 = (jnp.arange(K) == 0)[:, None] & first
    immediate = is0 & (a <= 0) & ((da < 0) | ((da == 0) & (ddell[:-1] < 0)))
    excursion = is0 & (a <= 0) & (da > 0) & (b <= 0)
    kind = jnp.where(immediate, _LEAVING, jnp.where(excursion, _EXCURSION, jnp.where(cross, _CROSSING, _GRAZE)))
    flag = (cross | graze | immediate | excursion) & _take(model.valid, r)[None, :guards]
    flag = flag & (tk[:-1, None] < t1)
    # the first flagged interval as a min-reduction (XLA:CPU's argmax, a reduction over
    # (value, index) pairs, cost 0.2 ms an iteration in a 1000-member sweep, a sixth of the search)
    first_k = jnp.min(jnp.where(jnp.any(flag, axis=1), jnp.arange(K), K))
    found = first_k < K
    k = jnp.minimum(first_k, K - 1)
    # the interval's values as one array, sliced once and materialised (`_materialized`; they
    # are read only where an interval is flagged): read field by field, XLA:CPU recomputed the
    # block's flags inside each of a dozen consumers (performance page, item 13)
    F = jnp.stack([a, b, da, db, kind.astype(a.dtype), flag.astype(a.dtype)], axis=1)  # (K, 6, guards)
    Fk = _materialized(_take(F, k), found)
    if guards == 1:  # guard 1: zeros, not flagged
        Fk = jnp.concatenate([Fk, jnp.zeros_like(Fk)], axis=1)
    iv = _Interval(z=_take(Z, k), a=Fk[0], b=Fk[1], da=Fk[2], db=Fk[3], kind=Fk[4].astype(kind.dtype),
                   flag=Fk[5] > 0.5, t=_take(tk, k), t_end=_take(tk, k + 1), z_end=_take(Z, k + 1))
    return found, iv, tk[K], Z[K]


def _refine_one(consts: _SearchConsts, r, iv: _Interval, held):
    """Refine one guard of a flagged interval: guard 0 where it is flagged and not already held
    (see `_step`), else guard 1. Its root (inf for none), the guard and its active piece."""
    g = jnp.where(held | ~iv.flag[0], 1, 0)
    C = jnp.sum(_take(consts.GC, r, g) * iv.z, axis=-1)  # (P pieces, 13)
    flag_g = _take(iv.flag, g)
    root, piece = _refine(_take(consts.model.sign, r, g), C, _take(consts.dts, r), _take(iv.a, g), _take(iv.b, g),
                          _take(iv.da, g), _take(iv.db, g), jnp.where(flag_g, _take(iv.kind, g), _NOT_FLAGGED))
    return jnp.where(flag_g, root, jnp.inf), g, piece


def _active(c: _SearchState, events: int):
    return ~c.done & (c.i < events)


def _step(consts: _SearchConsts, c: _SearchState, *, batched: bool, events: int, graze_margin: float) -> _SearchState:
    """One iteration of the search: one block from the member's grid state, and the switch in
    its first flagged interval if there is one. A member that is no longer active (done, or out
    of event slots) comes back unchanged. `batched`: the body is for `_event_loop`'s batching
    rule, so it branches nowhere (a batched `lax.cond` is a select that broadcasts every
    operand, the tables it closes over included, to the batch); a lone trajectory's body
    refines and evaluates a switch only where there is one."""
    model, t1 = consts.model, consts.t1
    E = c.T.shape[0]
    go = _active(c, events)
    r = c.r
    # a lone trajectory scans guard 0 alone in a contact regime (the other is never valid there),
    # which took scene 1's search from 145 to 123 us a member (performance page, item 14)
    scan = functools.partial(_scan_block, consts, r, graze_margin=graze_margin)
    if batched:
        found, iv, t_end, z_end = scan(c.t, c.z, c.first)
    else:
        contact = functools.partial(scan, guards=1, P=consts.P_contact)
        found, iv, t_end, z_end = jax.lax.cond(r == FREE, scan, contact, c.t, c.z, c.first)
    found = found & go

    # the switch in the flagged interval, and the state at it: a branch on a lone trajectory
    # (one branch for the refinement and the state, which a second cond for the state alone
    # cost more than); in the batched body every member refines (the Newton loops of members
    # with nothing flagged stop at once). One guard per iteration: where both are flagged in
    # one interval (rare: a wall's graze candidate beside the other's crossing), guard 0's root
    # is held and the same block is scanned again (the same values) to refine guard 1, and the
    # earlier root wins (guard 0 on a tie)
    holding = (c.held, c.held_root, c.held_piece)  # a root held from the last iteration

    def switch(found, r, iv, holding):
        held, held_root, held_piece = holding
        root_g, g, p = _refine_one(consts, r, iv, held)
        both = found & iv.flag[0] & iv.flag[1]
        hold = both & ~held
        take_held = both & held & (held_root <= root_g)
        root = jnp.where(hold, jnp.inf, jnp.where(take_held, held_root, root_g))
        g = jnp.where(take_held, 0, g)
        p = jnp.where(take_held, held_piece, p)
        t_ev = iv.t + root
        hit = found & jnp.isfinite(root) & (t_ev <= t1)
        # the state at the switch, from the grid state by the same Taylor polynomial the root
        # was found on (the root is converged to 1e-12 of a grid step; the replay's Newton step
        # from its own matrix exponential then corrects by round-off only)
        s_ev = jnp.where(hit, root, 0.0)
        zm = _poly_eval(mv(_take(consts.TP, r), iv.z), s_ev)
        return root_g, g, p, hold, t_ev, hit, zm

    def none(found, r, iv, holding):  # nothing flagged: no switch (zm is not used)
        z = jnp.zeros_like(iv.z)
        no = jnp.asarray(False)
        return jnp.asarray(jnp.inf), jnp.asarray(0), jnp.asarray(0), no, iv.t + jnp.inf, no, z

    if batched:
        root_g, g, p, hold, t_ev, hit, zm = switch(found, r, iv, holding)
    else:
        root_g, g, p, hold, t_ev, hit, zm = jax.lax.cond(found, switch, none, found, r, iv, holding)
    zp = mv(_take(model.reset, r, g), zm)
    # the buffers change in one slot, and only at a switch (no select of whole buffers: under
    # vmap that cost more than the search itself)
    i = jnp.minimum(c.i, E - 1)
    T = _put(c.T, i, jnp.where(hit, t_ev, _take(c.T, i)))
    Gd = _put(c.Gd, i, jnp.where(hit, g, _take(c.Gd, i)))
    Pc = _put(c.Pc, i, jnp.where(hit, p, _take(c.Pc, i)))
    Zs = _put(c.Zs, i, jnp.where(hit, zm, _take(c.Zs, i)))
    # where to go on: from the switch (a new regime, its first block), after the flagged
    # interval that held none, or after the block; done once past t1 with nothing found
    t_next = jnp.where(hit, t_ev, jnp.where(found, iv.t_end, t_end))
    z_next = jnp.where(hit, zp, jnp.where(found, iv.z_end, z_end))
    done = ~hit & jnp.where(found, iv.t_end >= t1, t_end >= t1)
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


def _search_consts(model: LinearModel, scene, t1, *, n_grid: int, block: int, contact_block: int | None = None,
                   grid=None) -> _SearchConsts:
    """What the search's loop reads (`_SearchConsts`): the grid steps, propagators and Taylor
    tables (`grid`, see `search`), and the guards' polynomial rows."""
    dts = _grid_steps(model, scene, n_grid)
    # Taylor tables, once per trajectory: TP[r, j] = A_r^j / j!, and the guard pieces'
    # polynomial rows GC[r, g, p, j] = piece_{r,g,p} A_r^j / j!, so that within a search
    # interval the state and every guard are polynomials in the time s since a grid state,
    # each a single contraction with that state (no chains of small products in the loop)
    # (one piece per guard where the two coincide: the unclamped laws, `LinearModel.clamped`)
    contact_block = block if contact_block is None else contact_block
    K = max(block, contact_block)
    if grid is None:
        P = _powers(jax.vmap(lambda A, dt: expm(A * dt, _STEP_SQUARINGS))(model.A, dts), K)  # (3, K+1, n, n)
        TP = jax.vmap(_taylor_table)(model.A)  # (3, 13, n, n)
    else:
        P, TP = grid
    pieces = model.pieces if model.clamped else model.pieces[:, :, :1]
    GC = jnp.sum(pieces[:, :, :, None, :, None] * TP[:, None, None], axis=-2)  # (3, 2, P, 13, n)
    GD = GC[:, :, :, :3] * jnp.asarray([1.0, 1.0, 2.0])[:, None]  # value, rate, second rate
    return _SearchConsts(model, dts, P[:, : block + 1], P[:, : contact_block + 1], TP, GC, GD, t1)


def search(model: LinearModel, scene, t1, *, n_grid: int, block: int, events: int, graze_margin: float,
           contact_block: int | None = None, grid=None) -> Found:
    """The switching events of `model` in [0, t1] (see the module docstring): `n_grid`, `block`,
    `contact_block` (None: `block`), `events` (the buffer's bound) and `graze_margin` are
    `Exact`'s arguments. `grid`: the grid propagators (3, max(block, contact_block)+1, n, n)
    and Taylor tables (3, 13, n, n) where the caller has them (the replay's tables hold both
    when n_grid is theirs: `Exact.run`), else None."""
    E = _buffer_size(events)
    consts = _search_consts(model, scene, t1, n_grid=n_grid, block=block, contact_block=contact_block,
                            grid=grid)

    def make_step(consts: _SearchConsts, batched: bool = False):
        """The loop's body and condition over `consts` (which an outer vmap may batch: see
        `_event_loop`); they close over no tracer."""
        body = functools.partial(_step, consts, batched=batched, events=events, graze_margin=graze_margin)
        return body, functools.partial(_active, events=events)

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
    out = _event_loop(make_step, consts, init)
    overflow = ~out.done
    return Found(r0=r0, T=out.T, Gd=out.Gd, Pc=out.Pc, Zs=out.Zs, n_events=out.i, overflow=overflow)
