"""The exact route against independent references and closed-form limits."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

import jaxdamper as jd
from jaxdamper import analytic

TS = jnp.linspace(0.0, 5.0, 501)


@pytest.fixture(scope="module")
def exact5(ref5):
    return jd.simulate(ref5, jd.Exact(), ts=TS)


def _scipy_events(scene, rtol=1e-12, atol=1e-14):
    """An independent reference: scipy DOP853 restarted at every switch (unclamped KV)."""
    st, dm = scene.structure, scene.damper
    w, z = float(st.omega), float(st.zeta)
    mu, d = float(dm.mu), float(dm.d)
    w1, z1 = float(dm.contact.omega1), float(dm.contact.zeta1)

    def rhs(t, y, s):
        x1, v1, x2, v2 = y
        f = 0.0
        if s != 0:
            delta = s * (x2 - x1) - d / 2
            f = s * (w1**2 * delta + 2 * z1 * w1 * s * (v2 - v1))  # force on main mass / m
        return [v1, -(w**2) * x1 - 2 * z * w * v1 + mu * f, v2, -f]

    def make_events(s):
        if s == 0:
            evs = [lambda t, y, s=s: (y[2] - y[0]) - d / 2, lambda t, y, s=s: -(y[2] - y[0]) - d / 2]
            for e in evs:
                e.terminal, e.direction = True, 1
        else:
            evs = [lambda t, y, s=s: s * (y[2] - y[0]) - d / 2]
            evs[0].terminal, evs[0].direction = True, -1
        return evs

    t, y, s = 0.0, np.array([float(v) for v in scene.initial.as_array()]), 0
    t1 = float(scene.t1)
    starts = []
    while t < t1:
        evs = make_events(s)
        sol = scipy.integrate.solve_ivp(rhs, (t, t1), y, method="DOP853", rtol=rtol, atol=atol,
                                        events=evs, args=(s,), dense_output=True)
        hit = [i for i, te in enumerate(sol.t_events) if len(te)]
        if not hit:
            break
        i = hit[0]
        t, y = sol.t_events[i][0], sol.y_events[i][0]
        if s == 0:
            starts.append(t)
            s = 1 if i == 0 else -1
        else:
            s = 0
    return np.array(starts)


def test_exact_matches_scipy_with_events(ref5, exact5):
    starts = _scipy_events(ref5)
    n = int(exact5.impacts.count)
    assert n == len(starts) == 21
    ours = np.asarray(exact5.impacts.t_start)[np.asarray(exact5.impacts.valid)]
    # DOP853 at rtol 1e-12 locates events to ~1e-11 s; the impact sequence is well conditioned
    np.testing.assert_allclose(ours, starts, atol=1e-9, rtol=0)


def test_exact_vs_hybrid():
    """Exact against hybrid (Tsit5, rtol 1e-12) over 4 periods (17 contacts). The horizon: the
    exact route's own round-off growth through the impacts stays ~1e-12 here (over 20 periods it
    reaches ~3e-8 in the impact times), while the hybrid route's event times, root-found on
    Tsit5's dense output, drift to 1.3e-9 by the 20th contact (5 periods); Dopri8 was worse
    (1.5e-8), so its error is the event location, not the step error."""
    scene = jd.io.reference_scene(t1=4.0)
    ts = jnp.linspace(0.0, 4.0, 401)
    exact5 = jd.simulate(scene, jd.Exact(), ts=ts)
    hyb = jd.simulate(scene, jd.Hybrid(rtol=1e-12, atol=1e-14), ts=ts)
    scale = float(jnp.max(jnp.abs(exact5.x1)))
    assert float(jnp.max(jnp.abs(exact5.x1 - hyb.x1))) / scale < 1e-8
    te = np.asarray(exact5.impacts.t_start)[np.asarray(exact5.impacts.valid)]
    th = np.asarray(hyb.impacts.t_start)[np.asarray(hyb.impacts.valid)]
    assert te.shape == th.shape
    np.testing.assert_allclose(te, th, atol=1e-9, rtol=0)
    np.testing.assert_allclose(float(exact5.rms_x1), float(hyb.rms_x1), rtol=1e-9)


def test_hybrid_convergence_order(ref5, exact5):
    """Hybrid error in x1 against exact scales like rtol^p with p near 1 (PID control of the
    local error of a 5th-order pair gives global error roughly proportional to rtol)."""
    rtols = [1e-6, 1e-8, 1e-10]
    errs = []
    for r in rtols:
        h = jd.simulate(ref5, jd.Hybrid(rtol=r, atol=r * 1e-2), ts=TS)
        errs.append(float(jnp.max(jnp.abs(h.x1 - exact5.x1))))
    slope = np.polyfit(np.log10(rtols), np.log10(errs), 1)[0]
    assert 0.6 < slope < 1.4, (errs, slope)


def test_energy_balance_exact(exact5):
    # exact quadratures: the residual is round-off accumulated over 42 switches
    assert float(jnp.max(jnp.abs(exact5.energy.residual()))) < 1e-9


def test_d_zero_is_linear_tuned_system():
    """d = 0 with the unclamped law is exactly the linear system of Eqs. 5-6."""
    w, z, mu, w1, z1 = 2 * math.pi, 0.01, 0.01, 2 * math.pi, 0.1
    scene = jd.Scene(jd.SDOF(1.0, w, z), jd.ImpactDamper(mu, 0.0, jd.KelvinVoigt(w1, z1)),
                     jd.InitialState(0.0, 1.0, 0.3, 1.0), t1=3.0)
    ts = np.linspace(0, 3.0, 31)
    tr = jd.simulate(scene, jd.Exact(max_events=512), ts=ts)
    A = np.array([
        [0, 1, 0, 0],
        [-(w**2) - mu * w1**2, -2 * z * w - mu * 2 * z1 * w1, mu * w1**2, mu * 2 * z1 * w1],
        [0, 0, 0, 1],
        [w1**2, 2 * z1 * w1, -(w1**2), -2 * z1 * w1],
    ])
    y0 = np.array([0.0, 1.0, 0.3, 1.0])
    ref = np.array([scipy.linalg.expm(A * t) @ y0 for t in ts])
    np.testing.assert_allclose(np.asarray(tr.x1), ref[:, 0], atol=1e-11)
    np.testing.assert_allclose(np.asarray(tr.x2), ref[:, 2], atol=1e-11)


def test_large_clearance_is_bare_oscillator():
    """With d beyond the motion there is no impact: Eq. 19 for x1 and Eq. 20 for x2."""
    w, z = 2 * math.pi, 0.02
    scene = jd.Scene(jd.SDOF(1.0, w, z), jd.ImpactDamper(0.05, 10.0, jd.KelvinVoigt(50 * w, 0.1)),
                     jd.InitialState(0.1, 0.5, 0.0, 0.2), t1=4.0)
    ts = np.linspace(0, 4.0, 41)
    tr = jd.simulate(scene, ts=ts)
    wd = w * math.sqrt(1 - z**2)
    x1 = np.exp(-z * w * ts) * (0.1 * np.cos(wd * ts) + (0.5 + z * w * 0.1) / wd * np.sin(wd * ts))
    assert int(tr.impacts.count) == 0
    np.testing.assert_allclose(np.asarray(tr.x1), x1, atol=1e-13)
    np.testing.assert_allclose(np.asarray(tr.x2), 0.2 * ts, atol=1e-13)


@pytest.mark.parametrize("excess, expected", [(1e-7, 1), (-1e-7, 0)])
def test_grazing_contact_is_not_missed(excess, expected):
    """max|y| = 1/omega exactly at t = T/4; a wall 1e-7 inside it is touched once, a wall 1e-7
    outside is not. Both fall well inside one search interval (T/32)."""
    w = 2 * math.pi
    half = (1 / w) * (1 - excess)
    scene = jd.Scene(jd.SDOF(1.0, w, 0.0), jd.ImpactDamper(1e-3, 2 * half, jd.Clamped(jd.KelvinVoigt(50 * w, 0.1))),
                     jd.InitialState(0.0, 1.0, 0.0, 0.0), t1=0.5)
    tr = jd.simulate(scene, jd.Exact())
    assert int(tr.impacts.count) == expected


def test_restitution_rule_resets():
    """Eq. 4 (v_rel after = -alpha v_rel before) holds at every reset of the exact route, and the
    closed-form Eq. 3 keeps momentum and restitution to round-off."""
    alpha, mu = 0.8, 0.05
    scene = jd.Scene(jd.SDOF(1.0, 2 * math.pi, 0.01), jd.ImpactDamper(mu, 0.1, jd.Restitution(alpha)),
                     jd.InitialState(0.0, 1.0, 0.0, 1.0), t1=3.0)
    tr = jd.simulate(scene, jd.Exact())
    imp = tr.impacts.as_list()
    assert len(imp) == 12
    for i in imp:
        assert abs(i["v_rel_after"] + alpha * i["v_rel_before"]) <= 1e-12 * abs(i["v_rel_before"])
    assert float(jnp.max(jnp.abs(tr.energy.residual()))) < 1e-10
    rng = np.random.default_rng(0)
    for v1, v2 in rng.normal(size=(20, 2)):
        v1p, v2p = analytic.restitution_reset(v1, v2, mu, alpha)
        assert abs((v1p + mu * v2p) - (v1 + mu * v2)) < 1e-12
        assert abs((v2p - v1p) + alpha * (v2 - v1)) < 1e-12


def test_vmap_over_clearance_matches_loop(ref5):
    """The search's batching rule (`_routes.exact._search._event_loop`: one loop while any member is
    active, members that are done left unchanged) gives each member its own switches: the
    members here finish after different numbers of switches, and a nested vmap (the rule's
    loop batched again) agrees too. Tolerances: batched and lone arithmetic differ at round-off."""
    ds = jnp.array([0.05, 0.08, 0.12, 0.2])

    def run(d):
        scene = jd.Scene(ref5.structure, jd.ImpactDamper(ref5.damper.mu, d, ref5.damper.contact),
                         ref5.initial, ref5.t1)
        tr = jd.simulate(scene, jd.Exact(), n_save=2)
        return tr.rms_x1, tr.n_events, tr.impacts.t_start

    batched = jax.vmap(run)(ds)
    nested = jax.vmap(jax.vmap(run))(ds.reshape(2, 2))
    loop = [run(d) for d in ds]
    n_ev = np.array([int(x[1]) for x in loop])
    assert len(set(n_ev)) == len(ds), n_ev  # the members need different numbers of switches
    for out in (batched, jax.tree_util.tree_map(lambda x: x.reshape((4,) + x.shape[2:]), nested)):
        np.testing.assert_array_equal(np.asarray(out[1]), n_ev)
        np.testing.assert_allclose(np.asarray(out[0]), [float(x[0]) for x in loop], rtol=1e-13)
        np.testing.assert_allclose(np.asarray(out[2]), np.stack([np.asarray(x[2]) for x in loop]), rtol=1e-12,
                                   atol=0, equal_nan=True)


@pytest.mark.parametrize("mirror", [1.0, -1.0])
def test_two_walls_flagged_in_one_search_interval(mirror):
    """A tiny clearance crossed within one search interval (1/32 of a period): the impact mass
    turns near one wall (at 4 ms) and reaches the other (at about 11 ms), so both guards are
    flagged in the first interval, one as a graze candidate and one as a crossing. The search
    refines one guard per iteration and holds the first root while it refines the second
    (`Exact._search`); the earlier root must win. Where the turning point stays 1e-5 m clear of
    its wall the first contact is at the far wall, where it passes 1e-5 m beyond it, at the near
    wall. Mirrored, the two walls swap guard order. The reference is a 2048-point grid, whose
    intervals separate the two: the first contact agrees to the root tolerance (1e-12 of a grid
    step), the later ones to the grids' round-off amplified through a contact (about 3e-12)."""
    W, A, d, ts = 2 * np.pi, 0.1, 1e-4, 4e-3
    acc = A * W**2  # the relative acceleration in free flight near x1 = A, v1 = 0
    v = -acc * ts
    near = -mirror  # the near wall's `Impacts.wall` (-1 left, +1 right)
    for gap, first_wall in ((1e-5, -near), (-1e-5, near)):
        y0 = (-d / 2 + gap) + v**2 / (2 * acc)
        sc = jd.Scene(jd.SDOF(1.0, W, 0.01), jd.ImpactDamper(0.05, d, jd.KelvinVoigt(50 * W, 0.1)),
                      jd.InitialState(mirror * A, 0.0, mirror * (A + y0), mirror * v), t1=0.05)
        got, ref = ([(c["t_start"], c["wall"]) for c in jd.simulate(sc, jd.Exact(n_grid=n), n_save=2).impacts.as_list()]
                    for n in (32, 2048))
        assert len(got) == len(ref) >= 2 and got[0][1] == ref[0][1] == first_wall, (got, ref)
        assert ref[0][0] < 1 / 32  # the premise: both walls within the first interval
        assert [w for _, w in got] == [w for _, w in ref]
        np.testing.assert_allclose(got[0][0], ref[0][0], rtol=1e-12)
        # later contacts: the two grids' round-off in the state, amplified through the contact
        np.testing.assert_allclose([t for t, _ in got], [t for t, _ in ref], rtol=1e-10)


def test_gradient_wrt_clearance_matches_finite_differences(ref5):
    """d enters only through the switching surfaces: the replay's implicit-function step makes
    the gradient exact. Central differences with h = 1e-6 d have truncation error ~h^2 ~ 1e-12."""

    def rms(d):
        scene = jd.Scene(ref5.structure, jd.ImpactDamper(ref5.damper.mu, d, ref5.damper.contact),
                         ref5.initial, ref5.t1)
        return jd.simulate(scene, jd.Exact(), n_save=2).rms_x1

    d0 = float(ref5.damper.d)
    g = float(jax.grad(rms)(d0))
    h = 1e-6 * d0
    fd = (float(rms(d0 + h)) - float(rms(d0 - h))) / (2 * h)
    assert abs(g - fd) <= 1e-6 * abs(fd), (g, fd)


def test_chattering_restitution_raises_with_advice():
    """alpha = 0.6 in a 5 cm clearance: the mass comes to rest on a wall through infinitely many
    resets in finite time (Zeno). The route says so instead of returning a truncated answer."""
    scene = jd.Scene(jd.SDOF(1.0, 2 * math.pi, 0.01), jd.ImpactDamper(0.05, 0.05, jd.Restitution(0.6)),
                     jd.InitialState(0.0, 1.0, 0.0, 1.0), t1=3.0)
    with pytest.raises(Exception, match="more than max_events=64 switching events"):
        jd.simulate(scene, jd.Exact(max_events=64))


def test_entry_tangents_carry_the_gathers_derivative():
    """`_entry_tangents(table, *index)` is zero with the tangent of `table[index]`: reading value-only
    entries inside a loop and adding its slices gives the derivative of reading the table there,
    in forward and reverse mode and under vmap (float64 round-off: the same products in another
    order)."""
    from jaxdamper._routes.exact._tables import _entry_tangents

    rng = np.random.default_rng(0)
    lvl = jnp.asarray(np.broadcast_to(np.arange(3), (5, 3)))
    digit = jnp.asarray(rng.integers(0, 4, (5, 3)))
    w = jnp.asarray(rng.normal(size=(5, 3, 2, 2)))

    def direct(theta):
        table = jnp.sin(theta * jnp.arange(1.0, 3 * 4 * 4 + 1).reshape(3, 4, 2, 2))
        return jax.lax.map(lambda a: jnp.sum(table[a[0], a[1]] ** 2 * a[2]), (lvl, digit, w)).sum()

    def split(theta):
        table = jnp.sin(theta * jnp.arange(1.0, 3 * 4 * 4 + 1).reshape(3, 4, 2, 2))
        dt = _entry_tangents(table, lvl, digit)
        sg = jax.lax.stop_gradient(table)
        return jax.lax.map(lambda a: jnp.sum((sg[a[0], a[1]] + a[3]) ** 2 * a[2]), (lvl, digit, w, dt)).sum()

    thetas = jnp.asarray([0.3, 0.7])
    assert float(split(0.3)) == float(direct(0.3))
    np.testing.assert_allclose(jax.jvp(split, (0.3,), (1.0,))[1], jax.jvp(direct, (0.3,), (1.0,))[1], rtol=1e-14)
    np.testing.assert_allclose(jax.vmap(jax.grad(split))(thetas), jax.vmap(jax.grad(direct))(thetas), rtol=1e-14)


def test_stacked_forms_give_the_separate_forms_trajectory(ref5, monkeypatch):
    """`simulate` outside jit stacks the six quadratic forms (`Exact(stack_forms=True)`): the
    same arithmetic per form as the separate arrays a jitted metric uses, vectorised over a
    form axis. Every output agrees to 1e-14 relative (float64 round-off of the same sums
    fused differently; measured bitwise equal on scene 1, the forced scene and the beam)."""
    import equinox as eqx

    from jaxdamper._routes.exact import _route

    route = jd.Exact(max_events=256).prepare(ref5)
    ts = jnp.linspace(0.0, 1.0, 7) * ref5.t1  # a save-time count no other test compiles
    assert not route.stack_forms
    separate = eqx.filter_jit(lambda s, ts: route.run(s, ts))(ref5, ts)
    seen = []
    tables = _route.tables
    monkeypatch.setattr(_route, "tables", lambda *a, **k: seen.append(k["stacked"]) or tables(*a, **k))
    stacked = jd.simulate(ref5, route, ts=ts)
    assert seen == [True]  # simulate, called outside jit, asked for the stacked forms
    for a, b in zip(jax.tree_util.tree_leaves(separate), jax.tree_util.tree_leaves(stacked)):
        a, b = np.asarray(a), np.asarray(b)
        if a.dtype.kind == "f":
            np.testing.assert_allclose(b, a, rtol=1e-14, atol=1e-300, equal_nan=True)
        else:
            np.testing.assert_array_equal(b, a)
    assert float(separate.int_energy) > 0 and int(separate.n_events) > 0


def test_objectives_integrate_only_the_forms_their_metric_reads(ref5, monkeypatch):
    """`forms_read` tells which of the replay's quadratic forms a metric reads (a walk over its
    jaxpr on a stand-in trajectory; None where it does not trace there), `objective_fn` asks
    the exact route for those alone (`Exact.forms`), and the fields of a form left out are NaN,
    never a silent zero. The form kept is the same computation: int_x1_sq and the states agree
    with the full route's to 1e-14 relative (round-off of sums fused differently; measured
    bitwise)."""
    from jaxdamper._routes.exact import _route, forms_read

    assert forms_read(jd.rms) == ("x1sq",) and forms_read(jd.rms_tip) == ("tipsq",)
    assert forms_read(jd.energy_integral) == ("energy",) and forms_read(jd.final_energy) == ()
    assert forms_read(lambda t: t.energy.residual()[-1]) == ("d_struct", "d_contact", "w_ext")
    assert forms_read(lambda t: t.int_x1_sq + 0.0 * t.int_energy_ts[0]) == ("x1sq", "energy")
    assert forms_read(lambda t: float(t.x1[0])) is None  # needs concrete values: every form
    seen = []
    tables = _route.tables
    monkeypatch.setattr(_route, "tables", lambda *a, **k: seen.append(k["forms"]) or tables(*a, **k))
    p = jd.get_params(ref5, ["zeta1", "d"])
    for objective in ("rms", "final-energy", "slow-mode"):
        jax.make_jaxpr(jd.objective_fn(ref5, objective))(p)  # (a trace: nothing compiled)
    # slow-mode's two simulations both ask for the energy, and the second reuses the first's trace
    assert seen == [("x1sq",), (), ("energy",)]
    monkeypatch.setattr(_route, "tables", tables)
    ts = jnp.linspace(0.0, 1.0, 7) * ref5.t1  # the stacked-forms test's, whose full program is compiled
    full = jd.simulate(ref5, jd.Exact(max_events=256), ts=ts)
    only = jd.simulate(ref5, jd.Exact(max_events=256, forms=("x1sq",)), ts=ts)
    np.testing.assert_allclose(float(only.int_x1_sq), float(full.int_x1_sq), rtol=1e-14)
    np.testing.assert_allclose(np.asarray(only.x1), np.asarray(full.x1), rtol=1e-14, atol=1e-300)
    for left_out in (only.int_energy, only.int_tip_sq, only.energy.dissipated_contact, only.energy.external_work):
        assert np.all(np.isnan(np.asarray(left_out)))
    with pytest.raises(ValueError, match=r"`forms` must be None \(all\) or a tuple of names among"):
        jd.Exact(forms=("x1sq", "power"))
