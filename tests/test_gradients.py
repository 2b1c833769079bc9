"""Gradients through impacts: finite differences, across adjoints and routes, under vmap, and
against closed-form derivatives; the naive-AD failure they avoid; the optimisation layer."""

import math

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdamper as jd
from jaxdamper import analytic

NAMES = ["zeta1", "x20", "d", "mu", "omega1", "v10"]


@pytest.fixture(scope="module")
def ref1():
    """The reference scene over one period (4 contacts)."""
    return jd.io.reference_scene(t1=1.0)


@pytest.fixture(scope="module")
def exact_grad(ref1):
    value, grad = jd.sensitivity(ref1, NAMES, "rms", jd.Exact())
    return float(value), {k: float(v) for k, v in grad.items()}


def test_exact_gradient_matches_finite_differences(ref1, exact_grad):
    """Relative error <= 1e-6 against a 4th-order 5-point stencil, h = 1e-4 |p|: truncation
    ~h^4 and the exact route's value noise (~1e-12 relative, from the block exponentials) / h
    are both below 1e-7 here. Over 5 periods the same comparison gives 1e-6..1e-5 for x20 and
    d, with the stencil converged in h: see the README's note on long horizons."""
    f = jax.jit(jd.objective_fn(ref1, "rms", jd.Exact()))
    p0 = {k: float(v) for k, v in jd.get_params(ref1, NAMES).items()}
    for name in NAMES:
        h = 1e-4 * abs(p0[name]) if p0[name] != 0 else 1e-6

        def F(k, name=name, h=h):
            return float(f({**p0, name: p0[name] + k * h}))

        fd = (-F(2) + 8 * F(1) - 8 * F(-1) + F(-2)) / (12 * h)
        # floor for derivatives near zero (omega1 here, ~1e-7): value noise 1e-12 |f| over h
        floor = 1e-12 * abs(exact_grad[0]) / h
        assert abs(exact_grad[1][name] - fd) <= 1e-6 * abs(fd) + floor, (name, exact_grad[1][name], fd)


def test_sensitivity_reuses_its_compilation_for_another_scene(ref1, exact_grad, monkeypatch):
    """`sensitivity` takes the scene as an argument of its compiled function: another scene of
    the same kind (another clearance and zeta1), with the same route, metric and names, is not
    traced again (the spy on the replay's tables sees no call), and its gradient is that
    scene's: within 1e-6 of a 5-point stencil on its own objective in d (the tolerance of the
    test above)."""
    from jaxdamper._routes.exact import _route

    other = jd.set_params(ref1, {"d": 0.06, "zeta1": 0.12})
    # compiled for ref1 by exact_grad, unless the suite's setting fixture cleared jax's caches
    # since (it runs after module fixtures): then compiled here
    jd.sensitivity(ref1, NAMES, "rms", jd.Exact())
    seen = []
    tables = _route.tables
    monkeypatch.setattr(_route, "tables", lambda *a, **k: seen.append(1) or tables(*a, **k))
    value, grad = jd.sensitivity(other, NAMES, "rms", jd.Exact())
    assert seen == []
    monkeypatch.setattr(_route, "tables", tables)
    f = jax.jit(jd.objective_fn(other, "rms", jd.Exact()))
    d0, h = 0.06, 1e-4 * 0.06
    F = [float(f({"d": d0 + k * h})) for k in (-2, -1, 1, 2)]
    fd = (F[0] - 8 * F[1] + 8 * F[2] - F[3]) / (12 * h)
    assert float(value) != exact_grad[0] and abs(float(grad["d"]) - fd) <= 1e-6 * abs(fd), (float(grad["d"]), fd)


def test_hybrid_reverse_forward_and_exact_agree(ref1, exact_grad):
    """Hybrid gradients, reverse mode (recursive checkpointing) and forward mode, against the
    exact route's. At rtol 1e-11 the hybrid gradient is within 1e-6 of the exact one (measured
    8e-8; it converges like ~rtol^0.8: 4e-4 at rtol 1e-6, 3e-9 at 1e-12. It converged like
    rtol^0.35 and needed a 1e-5 bound here while a contact regime clamped its force at
    delta = 0, a kink inside every step that crossed a contact's end); reverse and forward mode
    differentiate the same discretisation and agree to 1e-8."""
    names = ["zeta1", "x20", "d"]
    p0 = jd.get_params(ref1, names)
    rev = jax.grad(jd.objective_fn(ref1, "rms", jd.Hybrid(rtol=1e-11, atol=1e-13)))(p0)
    fwd = jax.jacfwd(jd.objective_fn(ref1, "rms", jd.Hybrid(rtol=1e-11, atol=1e-13, adjoint=diffrax.ForwardMode())))(p0)
    for n in names:
        ref = exact_grad[1][n]
        assert abs(float(rev[n]) - ref) <= 1e-6 * abs(ref), (n, float(rev[n]), ref)
        assert abs(float(fwd[n]) - float(rev[n])) <= 1e-8 * abs(ref), (n, float(fwd[n]), float(rev[n]))


def test_gradient_under_vmap_matches_loop(ref1):
    """Each member's gradient in (d, zeta1) under vmap is its lone gradient. zeta1 sets the
    replay's tables, so every member differentiates its own (`_routes.exact._tables._entry_tangents`)."""
    g = jax.jit(jax.grad(jd.objective_fn(ref1, "rms", jd.Exact())))
    p = {"d": jnp.array([0.04, 0.08, 0.16]), "zeta1": jnp.array([0.08, 0.1, 0.13])}
    batched = jax.vmap(g)(p)
    loop = [g({k: v[i] for k, v in p.items()}) for i in range(3)]
    # batched and single XLA kernels round differently (~1e-16 per op); through four contacts
    # the gradients measured 6e-10 apart
    for k in p:
        np.testing.assert_allclose(np.asarray(batched[k]), [float(x[k]) for x in loop], rtol=1e-8)


def test_restitution_derivative_matches_eq27():
    """d alpha / d beta by AD through one clamped impact (the release time moves with zeta1)
    against the closed-form derivative of Eq. 27; Eq. 24's neglect of the structure costs
    O((omega/omega_n)^2) = 1e-10."""
    mu = 0.05

    def alpha_of(beta):
        law = jd.Clamped(jd.KelvinVoigt(1.0, beta / jnp.sqrt(1 + mu)))
        scene = jd.Scene(jd.SDOF(1.0, 1e-5, 0.0), jd.ImpactDamper(mu, 1e-3, law),
                         jd.InitialState(0.0, 0.0, 5e-4, 1.0), t1=4.0)
        imp = jd.simulate(scene, jd.Exact(max_events=4), n_save=2).impacts
        return -imp.v_rel_after[0] / imp.v_rel_before[0]

    for beta in (0.3, 0.8, 2.0):
        g = float(jax.grad(alpha_of)(beta))
        assert abs(g - analytic.dalpha_dbeta_eq27(beta)) < 1e-8, (beta, g)


def test_naive_autodiff_through_a_where_contact_is_wrong(ref5):
    """One diffrax solve with the contact written as jnp.where(delta > 0, k1 delta + c1 delta', 0):
    the dashpot force jumps at onset, and AD through the solve misses how the onset moves with d.
    Its d-gradient disagrees with finite differences of the same model by 3.4%, while the exact
    route's gradient agrees with its own differences to 1.7e-5."""
    st, dm = ref5.structure, ref5.damper
    w, z, mu = st.omega, st.zeta, dm.mu
    w1, z1 = dm.contact.omega1, dm.contact.zeta1
    t1 = 5.0

    def rms(d):
        def f(t, y, args):
            x1, v1, x2, v2, q = y
            fc = 0.0
            for s in (1.0, -1.0):
                delta = s * (x2 - x1) - d / 2
                fc = fc + s * jnp.where(delta > 0, w1**2 * delta + 2 * z1 * w1 * s * (v2 - v1), 0.0)
            return jnp.stack([v1, -(w**2) * x1 - 2 * z * w * v1 + mu * fc, v2, -fc, x1**2])

        sol = diffrax.diffeqsolve(diffrax.ODETerm(f), diffrax.Tsit5(), 0.0, t1, None,
                                  jnp.array([0.0, 1.0, 0.0, 1.0, 0.0]),
                                  stepsize_controller=diffrax.PIDController(rtol=1e-9, atol=1e-11),
                                  max_steps=100_000)
        return jnp.sqrt(sol.ys[-1, 4] / t1)

    d0 = float(dm.d)
    naive = float(jax.jit(jax.grad(rms))(d0))
    h = 1e-5 * d0
    rj = jax.jit(rms)
    fd = (float(rj(d0 + h)) - float(rj(d0 - h))) / (2 * h)
    # measured: naive 0.1233 against its own finite differences 0.1277 (3.4%)
    assert abs(naive - fd) > 2e-2 * abs(fd), (naive, fd)
    # the exact route over the same 5 periods against its own 5-point differences (h = 1e-4 d):
    # measured 1.7e-5, the long-horizon level discussed in the README
    _, g = jd.sensitivity(ref5, ["d"], "rms", jd.Exact())
    fe = jax.jit(jd.objective_fn(ref5, "rms", jd.Exact()))
    he = 1e-4 * d0
    F = [float(fe({"d": d0 + k * he})) for k in (-2, -1, 1, 2)]
    fd_exact = (F[0] - 8 * F[1] + 8 * F[2] - F[3]) / (12 * he)
    assert abs(float(g["d"]) - fd_exact) < 1e-4 * abs(fd_exact), (float(g["d"]), fd_exact)


def test_optimise_recovers_exact_slow_mode_cancellation():
    """Linear tuned model (d = 0), zeta1 = 3 sqrt(mu), mu = 0.01, omega = 1: L-BFGS on the
    slow-mode objective finds the y0 that minimises the exact slowest mode's amplitude. The
    window [200, 400] leaves the fast mode e^-57 below the slow one; what remains is the
    window's oscillating cos(2 omega t) term, which shifts the minimiser by 1.5e-6 relative
    (measured; it falls as the window grows), so the tolerance is 1e-5."""
    mu, z1 = 0.01, 0.3
    scene = jd.Scene(jd.SDOF(1.0, 1.0, 0.0), jd.ImpactDamper(mu, 0.0, jd.KelvinVoigt(1.0, z1)),
                     jd.InitialState(0.0, 1.0, -50.0, 1.0), t1=400.0)
    res = jd.optimise(jd.objective_fn(scene, "slow-mode"), {"x20": -50.0}, max_steps=20)
    ref = analytic.x20_cancel_slow_exact(mu, z1)
    assert res.converged
    assert abs(res.optimum["x20"] - ref) <= 1e-5 * abs(ref), (res.optimum, ref)
    # and Eq. 23 sits 1.05% away, the gap the study in experiments/closed_form_optima.py tabulates
    assert 0.009 < abs(analytic.x20_opt_eq23(mu, z1, 1.0) - ref) / abs(ref) < 0.012


def test_bounds_keep_parameters_inside():
    res = jd.optimise(lambda p: (p["a"] - 3.0) ** 2, {"a": 0.5}, bounds={"a": (0.0, 1.0)}, max_steps=30)
    assert 0.0 < res.optimum["a"] < 1.0 and res.optimum["a"] > 0.99
    with pytest.raises(ValueError, match="must lie strictly inside its bounds"):
        jd.optimise(lambda p: p["a"] ** 2, {"a": 2.0}, bounds={"a": (0.0, 1.0)})


def test_unknown_parameter_is_named():
    with pytest.raises(ValueError, match="Unknown parameter `gap`"):
        jd.get_params(jd.io.reference_scene(t1=1.0), ["gap"])


def test_cli_sensitivity_and_optimise_json_contract(tmp_path, run_cli):
    import json

    f = tmp_path / "s.json"
    f.write_text(json.dumps(dict(jd.io.REFERENCE_SCENE, t1=1.0)))
    rc, out, err = run_cli(["sensitivity", str(f), "--wrt", "zeta1,x20,d", "--metric", "rms", "--json"])
    assert rc == 0, err
    out = json.loads(out)
    assert set(out["gradient"]) == {"zeta1", "x20", "d"} and all(math.isfinite(v) for v in out["gradient"].values())
    rc, out, err = run_cli(["optimise", str(f), "--params", "d", "--objective", "rms", "--steps", "5", "--json"])
    assert rc == 0, err
    out = json.loads(out)
    assert set(out) >= {"optimum", "objective_start", "objective_end", "steps", "history"}
    assert "d" in out["optimum"] and out["objective_end"] <= out["objective_start"]
    assert len(out["history"]) == out["steps"]
    rc, out, err = run_cli(["optimise", str(f), "--params", "gap", "--json"])
    assert rc == 2 and "unknown parameter gap" in err


def test_joint_optimisation_does_not_push_zeta1_up():
    """Section 3.1's 'zeta1 as high as possible' with the optimal x20, tested: L-BFGS on the
    late-time energy over (zeta1, x20), mu = 0.01, from zeta1 = 0.3, ends near sqrt(mu) = 0.1
    (measured 0.102 on the window [100, 200]), because the slow mode survives Eq. 23 at O(mu)."""
    mu = 0.01
    scene = jd.Scene(jd.SDOF(1.0, 1.0, 0.0), jd.ImpactDamper(mu, 0.0, jd.KelvinVoigt(1.0, 0.3)),
                     jd.InitialState(0.0, 1.0, 0.0, 1.0), t1=200.0)
    f = jd.objective_fn(scene, "slow-mode")
    res = jd.optimise(lambda p: jnp.log(f(p)), {"zeta1": 0.3, "x20": analytic.x20_cancel_slow_exact(mu, 0.3)},
                      bounds={"zeta1": (0.0, 2.0)}, max_steps=60)
    assert res.converged and abs(res.optimum["zeta1"] - 0.1) < 0.01, res.optimum


def test_check_gradient_tells_smooth_from_rough(ref1):
    ok = jd.check_gradient(jd.objective_fn(ref1, "rms", jd.Exact()), {"d": float(ref1.damper.d)})
    assert ok.informative and ok.worst < 1e-3, ok
    rough = jd.check_gradient(lambda p: jnp.sin(p["a"]) + 1e-3 * jnp.sin(1e5 * p["a"]), {"a": 0.3})
    assert not rough.informative, rough  # AD sees the ripple (slope 100), differences do not


def test_smoothed_objective_gradient_is_stein_exact_for_polynomials():
    """For f = a^3 + a b^2 the Gaussian-smoothed objective is a^3 + 3 s_a^2 a + a (b^2 + s_b^2);
    Gauss-Hermite with 8 nodes integrates these polynomials exactly, so value and Stein gradient
    match to round-off."""
    sa, sb = 0.1, 0.2
    g = jd.smoothed_objective(lambda p: p["a"] ** 3 + p["a"] * p["b"] ** 2, {"a": sa, "b": sb}, order=8)
    a, b = 0.7, -0.4
    v, grad = jax.value_and_grad(g)({"a": a, "b": b})
    assert abs(float(v) - (a**3 + 3 * sa**2 * a + a * (b**2 + sb**2))) < 1e-13
    assert abs(float(grad["a"]) - (3 * a**2 + 3 * sa**2 + b**2 + sb**2)) < 1e-12
    assert abs(float(grad["b"]) - 2 * a * b) < 1e-12


def test_rough_objective_is_flagged_and_smoothing_finds_the_sweep_minimum(ref5):
    """Over 5 periods the reference scene's RMS is rough in d away from its nominal clearance:
    at d = 2 d0 AD and finite differences disagree, so `optimise` refuses (on_rough='raise')
    or warns. The remedy: Adam on the log-normally smoothed RMS (relative width 0.1) climbs down
    to the minimum of the same smoothed objective, which a sweep places near d = 12.6 d0
    (measured: Adam reaches 12.4 d0 with a value 0.6% above the best sweep point). The
    tolerance, 2% on the value, is the sweep's own resolution (its neighbouring points differ by
    4%); L-BFGS on the raw RMS from the same start stays where it started (measured)."""
    import optax

    f = jd.objective_fn(ref5, "rms")
    d0 = float(ref5.damper.d)
    with pytest.raises(jd.RoughGradientWarning, match="not informative"):
        jd.optimise(f, {"d": 2 * d0}, on_rough="raise")
    sm = jd.smoothed_objective(f, {"d": 0.1}, relative=True)
    res = jd.optimise(sm, {"d": 2 * d0}, optimiser=optax.adam(0.05), bounds={"d": (0.0, None)}, max_steps=40)
    assert res.gradient_check is None  # Stein gradients are not checked against differences
    sweep = np.asarray(jax.jit(jax.vmap(lambda d: sm({"d": d})))(jnp.geomspace(8.0, 16.0, 9) * d0))
    assert res.value_end <= 1.02 * sweep.min(), (res.optimum["d"] / d0, res.value_end, sweep)
    assert res.value_end < 0.65 * res.value_start


def test_relative_smoothing_of_a_power():
    """Log-normal smoothing of a^2: E[(a e^{s xi})^2] = a^2 e^{2 s^2}; 8 Gauss-Hermite nodes
    integrate e^{2 s xi} to ~(2s)^16/16! relative, far below round-off at s = 0.1."""
    g = jd.smoothed_objective(lambda p: p["a"] ** 2, {"a": 0.1}, relative=True)
    v, grad = jax.value_and_grad(g)({"a": 1.5})
    assert abs(float(v) - 1.5**2 * math.exp(0.02)) < 1e-13
    assert abs(float(grad["a"]) - 2 * 1.5 * math.exp(0.02)) < 1e-12
