r"""The exact route's second pass, the replay: the trajectory and its integrals from the
search's switching times, differentiable in the scene's parameters.

Each segment is propagated from the previous switch through per-trajectory tables (`_tables`:
$e^{A k 32^l h}$ for base-32 digits $k$ of the segment's length in steps $h$, and a Taylor
remainder), and the switching time carries one Newton step's tangent,
$t_e \leftarrow \tilde t_e - (\ell - \bar\ell)/\dot\ell$ with $\bar\ell$ the guard's value held
constant: the value stays the search's converged time, and the derivative is exactly the
implicit-function-theorem one, $dt_e/d\theta = -(\partial\ell/\partial\theta)/\dot\ell$,
chained through the resets. What the replay checks is its state at each switch against the
search's, to `_CONSISTENT` of the state.

It is a `lax.scan` over chunks of `_CHUNK` event slots, each chunk branch-free inside, skipped
whole past the last switch, and, where it is evaluated rather than differentiated, run through
the tables' first level alone where its segments are all that short (`_chunks`). Each event
slot is one step of the sequential scan (`_switch`): it propagates the state from the last
switch through the segment's table entries and Taylor remainder and integrates the segment on
the way (`_tables._apply`, the function that also gives the states and integrals at the save
times), then corrects the switching time's tangent and applies the reset. The integrals'
derivative in the switching time is the integrand at the switch times that tangent. The table
entries are read in the scan from value-only tables, with their tangents gathered outside it
(`_tables._loop_entries`)."""

from __future__ import annotations

import functools
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from ..._linalg import mv
from ..._model import FREE, LEFT, RIGHT, V1, V2, LinearModel, linear_model, mechanical_energy
from ..._results import RESULTS, record
from ..._trajectory import EnergyAccount, Impacts, Trajectory
from ._forward import forward_jacobian
from ._kernels import _any_member, _take
from ._search import _CHUNK, Found, _grid_steps
from ._tables import (
    _FORMS,
    _K_REPLAY,
    _MAX_LEVELS,
    _N_GRID_REPLAY,
    _apply,
    _digits,
    _loop_entries,
    _loop_tangents,
    _quad,
    _replay_tables,
    _segment,
    _unstack,
    _Tables,
)

_CONSISTENT = 1e-6  # largest disagreement of the replay's state at a switch with the search's,
# relative to the state's size. Two exact propagations (table and grid products) differ by the
# round-off a stiff regime amplifies over a long segment: measured on scene 1 9e-14, on the
# stability map (clamped contacts, 2 periods) up to 7e-10 at omega1/omega = 1e4 and 1.5e-8 at 1e5


class _Carry(NamedTuple):
    """The replay's sequential state, after the last switch replayed."""

    t: jnp.ndarray  # its time (0 before the first)
    z: jnp.ndarray  # (n,) the state just after it
    r: jnp.ndarray  # the regime it entered


class _Segment(NamedTuple):
    """One segment (from the previous switch, or t = 0, to event slot j) as the tables read it,
    from its length in the search (0 past the last event)."""

    r: jnp.ndarray  # its regime
    digits: jnp.ndarray  # (L,) the length's base-32 digits in steps of the regime's table
    n_steps: jnp.ndarray  # its whole steps
    d_tables: dict  # the tables' tangents at its entries (`_tables._loop_tangents`)


class _Event(NamedTuple):
    """What the replay reads of one event slot of the search (see `_search.Found`)."""

    t: jnp.ndarray  # the search's switching time
    guard: jnp.ndarray  # the guard that switched
    valid: jnp.ndarray  # whether the slot holds an event
    z_search: jnp.ndarray  # (n,) the search's state just before the switch
    reach: jnp.ndarray  # whether the segment before it is within the tables' reach
    A: jnp.ndarray  # (n, n) the matrix of the regime before it
    a: jnp.ndarray  # (n,) the switching guard's active row
    reset: jnp.ndarray  # (n, n) the reset it applies


class _Switch(NamedTuple):
    """The replay at one event slot (an idle slot repeats the carry)."""

    t: jnp.ndarray  # switching time (the search's value, with the derivative)
    zm: jnp.ndarray  # (n,) state just before
    zp: jnp.ndarray  # (n,) state just after (the reset)
    r_from: jnp.ndarray
    r_to: jnp.ndarray
    consistent: jnp.ndarray  # the replay's state agrees with the search's (`_CONSISTENT`)
    reach: jnp.ndarray  # the segment before it is within the tables' reach


def _keep_value(value, x):
    """`value` as the value, the derivative of `x` as the derivative."""
    return value + (x - jax.lax.stop_gradient(x))


def _switch(tb: _Tables, target, carry: _Carry, inp, *, levels: int) -> tuple[_Carry, tuple[_Switch, dict]]:
    """One event slot of the sequential scan: the segment from the last switch (the state through
    its table entries and Taylor remainder, and its integrals, by `_tables._apply`), the
    switching time's tangent, the reset. `target` (3, 2): the regime each guard leads to;
    `levels`: the table levels the segment reads (the digits above are zero: `_chunk`). An
    idle slot (past the last event) repeats the carry and integrates nothing."""
    ev, seg = inp
    ok = ev.valid
    # the segment's length: its value is the search's (ev.t and carry.t hold the search's times
    # as values); its derivative is minus the previous switching time's, and the Taylor
    # remainder's polynomial in it carries that into the state (A z dt) and the integrals
    tau = jnp.where(ok, ev.t - carry.t, 0.0)
    Pe, We, TPr, Qr, Cr = _loop_entries(tb, seg.r, seg.digits, seg.d_tables, levels)
    zm, ints = _apply(tb, seg.r, carry.z, tau, Pe, We, jnp.where(ok, seg.n_steps, 0.0), TPr, Qr, Cr)
    # ev.t is the search's converged time, so the correction below is ~round-off in value; its
    # derivative is the implicit-function-theorem sensitivity of the switching time. The values
    # are the search's own (one trajectory, computed once): two computations of an
    # ill-conditioned impact sequence that differ at round-off would separate
    dz = mv(ev.A, zm)
    ell, dell = jnp.sum(ev.a * zm), jnp.sum(ev.a * dz)
    use = ok & (dell != 0)
    # the Newton step's tangent only (its value is zero: the search's converged time is the
    # value): dt/dtheta = -(dl/dtheta)/l', whatever the guard's round-off at the replay's own
    # state. With the value in the step, a slow exit (a stuck mass whose clamped force falls
    # through zero at l' ~ 1e-8, omega1/omega = 1e4) made the round-off of l look like a
    # correction of 4e-3 of a grid step
    ell_t = ell - jax.lax.stop_gradient(ell)
    dt = jnp.where(use, -ell_t / jnp.where(use, dell, 1.0), 0.0)
    # the check on the value: the replay's propagation (table products) reproduces the search's
    # state (grid products) at the switch, relative to the state's size
    zm_sg = jax.lax.stop_gradient(zm)
    scale = jnp.maximum(jnp.max(jnp.abs(ev.z_search)), jnp.max(jnp.abs(jax.lax.stop_gradient(carry.z))))
    consistent = jnp.max(jnp.abs(zm_sg - ev.z_search)) <= _CONSISTENT * scale
    # the integrals' derivative in the switching time: the integrand at the switch times its
    # tangent (dt's value is zero)
    ints = {name: v + _quad(Qr[name], zm_sg) * dt for name, v in ints.items()}
    zm = zm + dt * dz
    t_e = jnp.where(ok, _keep_value(ev.t, carry.t + tau + dt), carry.t)
    zm = jnp.where(ok, _keep_value(ev.z_search, zm), zm)
    zp = mv(ev.reset, zm)
    rn = _take(target, carry.r, ev.guard)
    new = _Carry(t=jnp.where(ok, t_e, carry.t), z=jnp.where(ok, zp, carry.z), r=jnp.where(ok, rn, carry.r))
    sw = _Switch(t=t_e, zm=zm, zp=zp, r_from=carry.r, r_to=rn, consistent=consistent | ~ok, reach=ev.reach | ~ok)
    return new, (sw, ints)


def _chunk(tb: _Tables, target, carry: _Carry, xc, *, short: bool) -> tuple[_Carry, tuple[_Switch, dict]]:
    """One chunk of `_CHUNK` event slots, run where any member (of a vmap) has an event in it
    and skipped otherwise. `short`: a chunk whose segments are all shorter than the tables'
    first level reaches (their higher digits zero; the entries those would read are the
    identity and zero) runs through that level alone. `_any_member` keeps the choices branches
    under vmap, where a batched predicate would run every branch for every member and select."""
    ev, seg = xc
    C = ev.t.shape[0]
    L = tb.P.shape[0]

    def run(levels, carry):
        return jax.lax.scan(functools.partial(_switch, tb, target, levels=levels), carry, (ev, seg))

    def skip(carry):
        # what idle slots give: no time passes, the state and regime stay, consistency
        # holds, no integral (all masked downstream anyway); in `run`'s dtypes, written out
        # so that the chunk is traced once
        zz = jnp.broadcast_to(carry.z, (C,) + carry.z.shape)
        rr = jnp.broadcast_to(carry.r, (C,))
        yes = jnp.ones((C,), bool)
        sw = _Switch(t=jnp.broadcast_to(carry.t, (C,)), zm=zz, zp=zz, r_from=rr, r_to=rr, consistent=yes, reach=yes)
        return carry, (sw, {g: jnp.zeros((C, len(names)), carry.t.dtype) for g, names in tb.groups.items()})

    if L == 1 or not short:
        return jax.lax.cond(_any_member(ev.valid[0]), functools.partial(run, L), skip, carry)
    high = _any_member(jnp.any(seg.digits[:, 1:] != 0))
    branch = jnp.where(_any_member(ev.valid[0]), jnp.where(high, 2, 1), 0)
    return jax.lax.switch(branch, [skip, functools.partial(run, 1), functools.partial(run, L)], carry)


def _scan_chunks(tb: _Tables, target, init: _Carry, xs_c, *, short: bool):
    """The replay's scan over chunks (`_chunk`). The chunk is rematerialised in reverse mode
    (`jax.checkpoint`): a skipped chunk would otherwise write zeros for every residual of a run
    one (performance page, item 8)."""
    chunk = functools.partial(_chunk, tb, target, short=short)
    return jax.lax.scan(jax.checkpoint(chunk, prevent_cse=False), init, xs_c)


@eqx.filter_custom_jvp
def _chunks(tb: _Tables, target, init: _Carry, xs_c):
    """`_scan_chunks`, whose chunks of short segments skip the tables' higher levels where the
    replay is evaluated (`short=True`), while its derivative is that of the scan through every
    level (`short=False`): the same values bit for bit (the levels left out apply the identity
    and add zero), and one chunk body to differentiate. The short chunks took scene 1's RMS
    from 178 to 166 us a member; differentiated as well, they took the value and gradient's
    XLA compile from 4.6-5.2 s to 6.3-7.2 s and a gradient sweep from 1385/s to 1418/s, within
    its noise (*one-off*, one process; performance page, item 17)."""
    return _scan_chunks(tb, target, init, xs_c, short=True)


@_chunks.def_jvp
def _chunks_jvp(primals, tangents):
    # (`tangents` holds None where a leaf is not differentiated, as `eqx.filter_jvp` reads it)
    return eqx.filter_jvp(lambda *args: _scan_chunks(*args, short=False), primals, tangents)


def tables(scene, *, levels: int, stacked: bool = False, forms=_FORMS) -> _Tables:
    """The replay's tables for the scene's model (`_tables._replay_tables` at the replay's
    step), with `levels` levels; `stacked`: the integrals' forms as one group; `forms`: the
    forms integrated. Their derivative in the scene's parameters is taken by forward mode
    (`_forward.forward_jacobian`)."""

    def build(scene):
        model = linear_model(scene)
        return _replay_tables(model, _grid_steps(model, scene, _N_GRID_REPLAY), levels, stacked, forms)

    return forward_jacobian(build, scene)


def replay(model: LinearModel, ts, t1, found: Found, tb: _Tables, *, throw: bool, result):
    """The trajectory at the save times `ts`, its impacts and its integrals from the search's
    events `found`, through the tables `tb` (`tables`). `t1` and `result` carry the statuses
    recorded so far (`_results.record`); the replay adds the tables' reach and its consistency
    with the search. Returns `(trajectory, result)`."""
    r0, T, Gd, Pc, Zs, n_ev = found.r0, found.T, found.Gd, found.Pc, found.Zs, found.n_events
    E = T.shape[0]  # a multiple of _CHUNK; entries past max_events stay empty
    valid = jnp.arange(E) < n_ev
    L = tb.P.shape[0]

    # the regime before each event and each segment's length, from the search (which fixed
    # the times)
    def regimes(r, g):
        return _take(model.target, r, g), r

    _, r_before = jax.lax.scan(regimes, r0, Gd)
    T_prev = jnp.concatenate([jnp.zeros(1), T[:-1]])
    tau_s = jnp.where(valid, T - T_prev, 0.0)

    # each segment's table digits, and the tables' derivatives at its entries (`_entry_tangents`)
    digits, n_steps, seg_reach = jax.vmap(lambda r, tau: _digits(tb, r, tau))(r_before, tau_s)
    segs = _Segment(r=r_before, digits=digits, n_steps=n_steps, d_tables=_loop_tangents(tb, r_before, digits))
    # the regime's matrix, the switching guard's piece and the reset at each event, gathered
    # here rather than in the loop (where a gather's cotangent is a whole table per step;
    # see `_entry_tangents`). The regime before event j is r_before[j] wherever j is an event
    evs = _Event(t=T, guard=Gd, valid=valid, z_search=Zs, reach=seg_reach, A=model.A[r_before],
                 a=model.pieces[r_before, Gd, Pc], reset=model.reset[r_before, Gd])

    z0 = model.z0
    # the replay runs over chunks of _CHUNK events, and a chunk with no event is skipped by a
    # lax.cond (forward and backward), so that the cost follows n_events, not max_events
    n_chunks = E // _CHUNK
    xs_c = jax.tree_util.tree_map(lambda x: x.reshape((n_chunks, _CHUNK) + x.shape[1:]), (evs, segs))
    last, (sw_c, I_c) = _chunks(tb, model.target, _Carry(jnp.zeros(()), z0, r0), xs_c)
    flat = lambda y: y.reshape((E,) + y.shape[2:])  # noqa: E731
    sw = jax.tree_util.tree_map(flat, sw_c)
    te, zm, zp, rfrom, rto = sw.t, sw.zm, sw.zp, sw.r_from, sw.r_to
    Iseg = _unstack(tb, jax.tree_util.tree_map(flat, I_c))  # {form name: (E,)}
    _, I_last, last_reach = _segment(tb, last.r, last.z, t1 - last.t)
    # segment j runs from start j (t=0 or event j-1) to event j (or t1)
    quad = {name: jnp.concatenate([jnp.where(valid, Iseg[name], 0.0), jnp.zeros(1)]).at[n_ev].set(I_last[name])
            for name in Iseg}
    seg_regime = jnp.concatenate([r0[None], jnp.where(valid, rto, last.r)])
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
    # the forms the tables leave out (`Exact(forms=...)`) come back NaN: not computed
    for name in _FORMS:
        if name not in quad:
            quad[name] = jnp.full((E + 1,), jnp.nan)
            part[name] = jnp.full(ts.shape, jnp.nan)
    t1, result = record(
        throw, t1, result, ~(last_reach & jnp.all(reach_ts) & jnp.all(sw.reach)), RESULTS.replay_reach,
        f"Exact route: a segment without switches is longer than the replay's tables reach "
        f"({_K_REPLAY}^{L} steps of 1/{_N_GRID_REPLAY} of the regime's fastest period): pass "
        f"Exact(levels=...) larger (at most {_MAX_LEVELS}), or shorten t1.",
    )
    # (after the reach: a segment beyond the tables' reach also disagrees with the search)
    t1, result = record(
        throw, t1, result, ~jnp.all(sw.consistent), RESULTS.ill_conditioned,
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
    return Trajectory(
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
    ), result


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