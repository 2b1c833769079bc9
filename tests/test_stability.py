"""The stability map's worst corners at CI size (experiments/stability_map.py has the full map):
each of jaxdamper's routes either returns the right answer or raises its clear error."""

import math

import numpy as np
import pytest

import jaxdamper as jd
from jaxdamper.paper.reference import piecewise_reference
from jaxdamper.paper.reproduce import clearance_scene

W = 2 * math.pi


def scene(ratio, zeta1, periods):
    return clearance_scene(0.05, 0.5 / W, periods, ratio=ratio, zeta1=zeta1)


def rel(a, b):
    return abs(float(a.rms_x1) - float(b.rms_x1)) / float(b.rms_x1)


def test_exact_route_at_a_stiff_contact_agrees_with_a_tight_solve():
    """omega1/omega = 3000, zeta1 = 0.2 (contact 3.2e-4 s long): the exact route (which refused
    this before its replay tolerance was scaled, see exact._replay._CONSISTENT) against Tsit5 at rtol
    1e-10 with its default step bound. The map measured 4e-10 between them; 1e-8 leaves room
    for the hybrid's tolerance."""
    sc = scene(3000, 0.2, 1.0)
    ex = jd.simulate(sc, jd.Exact(), n_save=2)
    hy = jd.simulate(sc, jd.Hybrid(rtol=1e-10, atol=1e-12, max_steps=50_000), n_save=2)
    assert int(ex.impacts.count) >= 5
    assert rel(hy, ex) < 1e-8


def _radau_reference(ratio, zeta1, periods, rtol):
    """The scene of `scene` by jaxdamper.paper.reference's independent solve, with Radau (stiff)."""
    m, w1 = 0.05, ratio * W
    return piecewise_reference(1.0, 2 * 0.01 * W, W**2, 1.0, 1.0, 1.0, lambda t: 0.0, periods, m, 0.5 / W,
                               ("clamped", m * w1**2, 2 * m * zeta1 * w1), [0.0], [1.0], 0.0, 1.0, rtol=rtol,
                               atol=1e-14, method="Radau")


def test_exact_route_at_a_stiff_overdamped_contact_agrees_with_radau():
    """omega1/omega = 3000, zeta1 = 2: an overdamped, stiff, clamped contact. The impact mass sticks
    to the wall for a third of a period and leaves where the clamped force falls through zero at a
    rate of about 1e-8 (in the guard's units), so the exit time is sensitive though the state is
    not. The exact route refused this cell while its replay checked the switching time (the
    guard's round-off over that rate looked like 4e-3 of a grid step); it checks the state now
    (exact._replay._CONSISTENT). Against Radau at rtol 1e-10 (1.8 s): the same 11 contacts, the final
    state within 1e-7 of max|z| (measured 1.1e-9, and 1.2e-9 against Radau at rtol 1e-12, so it
    is the exact route's round-off at this stiffness; the bound is test_forcing's STATE_TOL,
    the impact sequence's amplification of the reference's error), the RMS within 1e-8
    (measured 1.7e-10; 50x room, as for the state)."""
    ex = jd.simulate(scene(3000, 2.0, 2.0), jd.Exact(), n_save=2)
    ref = _radau_reference(3000, 2.0, 2.0, 1e-10)
    ours = np.array([float(ex.x1[-1]), float(ex.v1[-1]), float(ex.x2[-1]), float(ex.v2[-1])])
    theirs = np.array([ref["q"][0], ref["p"][0], ref["x2"], ref["v2"]])
    assert int(ex.impacts.count) == len(ref["starts"]) == 11
    assert np.max(np.abs(ours - theirs)) < 1e-7 * np.max(np.abs(theirs))
    rms = math.sqrt(ref["int_x1_sq"] / 2.0)
    assert abs(float(ex.rms_x1) - rms) < 1e-8 * rms


def test_replay_disagreement_is_reported(monkeypatch):
    """The replay's check on its state at the switches (exact._replay._CONSISTENT), made to fire by a bound
    of zero (two propagations always differ at round-off): with throw=False the status is
    `ill_conditioned`, its message names the check, and the values are NaN. (Raising a recorded
    status is `record`'s, tested in test_status.py.)"""
    from jaxdamper._routes.exact import _replay

    monkeypatch.setattr(_replay, "_CONSISTENT", 0.0)
    sc = scene(10, 0.2, 0.5)
    bad = jd.simulate(sc, jd.Exact(max_events=16), n_save=2, throw=False)
    assert bad.result == jd.RESULTS.ill_conditioned
    assert "disagrees with the search's state at a switch" in jd.RESULTS[bad.result]
    assert math.isnan(float(bad.rms_x1))


def test_hybrid_resolves_a_release_and_recontact_or_raises():
    """omega1/omega = 300, zeta1 = 1 at rtol 1e-6: the clamped contact releases while still
    penetrated and touches again 0.19 ms later, then sticks for 0.3 s. Before the hybrid route
    watched guards that start a segment at zero (hybrid.py, `watch`), every solver stepped
    over that re-contact and returned 2 contacts of 12 with the RMS off by 1.1e-2, silently.
    Now the implicit solver finds all 12 (measured 1.6e-10 from the exact route; 1e-4 is the
    map's threshold, 100 rtol); the explicit one either does too or raises its step-limit error
    naming the implicit solver (it must not return anything else)."""
    import diffrax

    sc = scene(300, 1.0, 2.0)
    ex = jd.simulate(sc, jd.Exact(), n_save=2)
    kv = jd.simulate(sc, jd.Hybrid(solver=diffrax.Kvaerno5(), rtol=1e-6, atol=1e-8, max_steps=100_000), n_save=2)
    assert int(kv.impacts.count) == int(ex.impacts.count) == 12
    assert rel(kv, ex) < 1e-4
    try:
        ts = jd.simulate(sc, jd.Hybrid(rtol=1e-6, atol=1e-8, max_steps=100_000), n_save=2)
    except Exception as err:  # noqa: BLE001
        assert "segment solve failed" in str(err) and "implicit solver" in str(err)
    else:
        assert rel(ts, ex) < 1e-4


def test_smooth_route_refuses_a_too_wide_eps_at_a_stiff_contact():
    """omega1/omega = 1000: eps = 1e-4 d is 8e-6 m against a penetration of about 1e-4 m, a
    model error of 1e-3 in the RMS (measured); the route raises and says what to change."""
    sc = scene(1000, 0.2, 1.0)
    with pytest.raises(Exception, match="eps is too wide for this contact"):
        jd.simulate(sc, jd.Smooth(eps=1e-4 * float(sc.damper.d), rtol=1e-8, atol=1e-10), n_save=2)


def test_bad_step_bound_is_named():
    with pytest.raises(ValueError, match=r"Argument `dtmax` must be > 0"):
        jd.Hybrid(dtmax=-1.0)
    with pytest.raises(ValueError, match=r"Argument `dtmax` must be a step in s, None or 'auto'"):
        jd.Hybrid(dtmax="fast")


def test_table1_contact_unclamped_agrees_with_a_tight_solve():
    """Table 1's contact seen by the beam's first mode (zeta1 = 0.77, omega1/omega = 14) with the
    unclamped law: the impact mass sticks to the wall and chatters (13 contacts in 0.1 s). The
    exact route refused it as ill-conditioned while its replay tolerance was 1e-6 of a grid
    step; it runs now and agrees with Kvaerno5 at rtol 1e-10 with steps of at most 1/20 of the
    contact period (measured 2e-10; 1e-8 leaves the hybrid's tolerance room)."""
    import diffrax

    law = jd.KelvinVoigt(6172.133998483677, 0.7715167498104595)
    sc = jd.Scene(jd.SDOF(0.1527272682036405, 430.6713891832127, 0.02), jd.ImpactDamper(0.01375, 1e-3, law),
                  jd.InitialState(0.0, 0.335, 0.0, 0.335), t1=0.1)
    ex = jd.simulate(sc, jd.Exact(), n_save=2)
    period = 2 * math.pi / (6172.133998483677 * math.sqrt(1.01375))
    hy = jd.simulate(sc, jd.Hybrid(solver=diffrax.Kvaerno5(), rtol=1e-10, atol=1e-13, dtmax=0.05 * period,
                                   max_steps=200_000, max_segments=1024), n_save=2)
    assert int(ex.impacts.count) == int(hy.impacts.count) == 13
    assert rel(hy, ex) < 1e-8


def test_bracketed_newton_keeps_to_its_bracket_where_newton_walks_off():
    """The hybrid route's event root finder on atan(t - 1) over [-10, 10] from the bracket's
    end (where diffrax starts it): plain Newton diverges from |t - 1| > 1.39, the bracketed one
    falls back to bisection and converges to the root. It stops at |f| < atol = 1e-14 and
    atan' = 1 there, so the root is within about 1e-14; the bound leaves 10x. The second value
    is the zero diffrax returns for an event that did not trigger."""
    import jax.numpy as jnp
    import optimistix as optx

    from jaxdamper._routes.hybrid import _BracketedNewton

    def fn(t, _):
        return (jnp.arctan(t - 1.0), jnp.zeros(())), None

    opts = dict(lower=-10.0, upper=10.0)
    plain = optx.root_find(fn, optx.Newton(rtol=1e-12, atol=1e-14), jnp.asarray(10.0), options=opts,
                           has_aux=True, throw=False)
    ours = optx.root_find(fn, _BracketedNewton(rtol=1e-12, atol=1e-14), jnp.asarray(10.0), options=opts,
                          has_aux=True, throw=False)
    assert not (plain.result == optx.RESULTS.successful and abs(float(plain.value) - 1.0) < 1e-6)
    assert ours.result == optx.RESULTS.successful
    assert abs(float(ours.value) - 1.0) < 1e-13


def test_hybrid_at_a_loose_tolerance_finds_every_contact():
    """Scene 1 over its first 3.5 s at rtol 1e-3, where free-flight steps are 0.1 s long: two
    of its contacts are reached by steps that cross the guard far from where it turns, and the
    event's Newton from the step end ran out of iterations there (the route raised). It now
    runs, with the exact route's impact count, and the RMS within 1e-2 relative (the error of
    rtol 1e-3 through a dozen impacts; measured 4e-4)."""
    import equinox as eqx
    import jax.numpy as jnp

    sc = eqx.tree_at(lambda s: s.t1, jd.io.reference_scene(), jnp.asarray(3.5))
    ex = jd.simulate(sc, jd.Exact(), n_save=2)
    hy = jd.simulate(sc, jd.Hybrid(rtol=1e-3, atol=1e-5), n_save=2)
    assert int(hy.impacts.count) == int(ex.impacts.count)
    assert rel(hy, ex) < 1e-2
