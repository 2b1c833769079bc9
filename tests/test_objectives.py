"""Objectives and the CLI's optimiser switches against independent references: `decay_rate` and
the `final-energy` objective against the closed-form free decay of a damped oscillator,
`ensemble_objective` against its definition, and `optimise --smooth REL` / `--on-rough`.

The metrics do not depend on the route, so these tests run on the smooth route, whose one
diffrax solve compiles in a few seconds (the exact route's tables take ~20 s on a loaded 2-core
machine); where the closed form is the reference, the scene has no contact and the smooth
route is a plain ODE solve at rtol 1e-12."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdamper as jd

OMEGA, ZETA, V0, T1 = 2 * math.pi, 0.02, 1.0, 10.0
TIGHT = jd.Smooth(eps=1e-5, rtol=1e-12, atol=1e-14)
REF = jd.Smooth(eps=1e-4 * 0.07957747154594767, rtol=1e-10, atol=1e-12)  # the reference scene's eps/d 1e-4


@pytest.fixture(scope="module")
def free():
    """An SDOF in free decay whose impact mass never reaches a wall: the mass starts at rest,
    the structure at v0 = 1 (amplitude v0/omega = 0.16 m) and the clearance is 1 m, so the
    structure is the linear damped oscillator x1 = v0/omega_d e^{-zeta omega t} sin(omega_d t)."""
    return jd.Scene(jd.SDOF(M=1.0, omega=OMEGA, zeta=ZETA),
                    jd.ImpactDamper(mu=0.05, d=1.0, contact=jd.KelvinVoigt(50 * OMEGA, 0.1)),
                    jd.InitialState(v1=V0), t1=T1)


def _closed_form_energy(t, zeta=ZETA):
    wd = OMEGA * math.sqrt(1 - zeta**2)
    a = zeta * OMEGA
    x = V0 / wd * np.exp(-a * t) * np.sin(wd * t)
    v = V0 / wd * np.exp(-a * t) * (wd * np.cos(wd * t) - a * np.sin(wd * t))
    return 0.5 * (v**2 + OMEGA**2 * x**2) / (0.5 * V0**2)


def test_decay_rate_is_the_least_squares_slope_of_the_closed_form(free):
    """decay_rate against the same least-squares slope of -log sqrt(E/E0) computed from the
    closed-form solution: agreement to 1e-8 (the solve's error at rtol 1e-12 over 10 periods is
    ~1e-11 relative; the slope divides it by the window, t1 = 10). The slope itself is the envelope's rate
    zeta omega to within the oscillation of E at 2 omega_d, of relative size zeta, whose effect
    on a fit over 10 periods is below 1% (measured 0.07%)."""
    ts = jnp.linspace(0.0, T1, 2001)
    traj = jd.simulate(free, TIGHT, ts=ts)
    assert float(jnp.max(jnp.abs(traj.x2 - traj.x1))) < 0.2  # far from the walls at 0.5
    rate = float(jd.decay_rate(traj))
    t = np.asarray(ts)
    ln = np.log(np.sqrt(_closed_form_energy(t)))
    ref = -np.polyfit(t, ln, 1)[0]
    assert abs(rate - ref) < 1e-8 * ref, (rate, ref)
    assert abs(rate - ZETA * OMEGA) < 0.01 * ZETA * OMEGA, (rate, ZETA * OMEGA)
    # a faster decay gives a larger rate: the sign convention (a decay rate is positive)
    stiffer = jd.set_params(free, {"zeta": 2 * ZETA})
    assert float(jd.decay_rate(jd.simulate(stiffer, TIGHT, ts=ts))) > 1.9 * rate


def test_final_energy_objective_against_the_closed_form(free):
    """The `final-energy` objective is E(t1)/E0 (not E at an earlier save, not unnormalised):
    1e-9 against the closed form, at zeta and at 2 zeta (the parameter reaches the solve)."""
    f = jd.objective_fn(free, "final-energy", TIGHT)
    for z in (ZETA, 2 * ZETA):
        value = float(f({"zeta": jnp.asarray(z)}))
        ref = float(_closed_form_energy(np.array(T1), z))
        assert abs(value - ref) < 1e-9 * ref, (z, value, ref)


def test_final_energy_with_contacts_is_the_state_energy_at_t1():
    """With contacts (the reference scene over one period, 4 contacts): the objective is the
    structural energy of the state at t1 over M v0^2/2."""
    scene = jd.io.reference_scene(t1=1.0)
    tr = jd.simulate(scene, REF, n_save=2)
    w = float(scene.structure.omega)
    e1 = 0.5 * (float(tr.v1[-1]) ** 2 + w**2 * float(tr.x1[-1]) ** 2)
    value = float(jd.objective_fn(scene, "final-energy", REF)({}))
    assert value == pytest.approx(e1 / 0.5, rel=1e-10)
    assert 0.0 < value < 0.9  # the contacts took energy out (E(t1)/E0 is 0.98 without them)


def test_ensemble_objective_is_the_mean_over_its_ensemble():
    """The ensemble's value is the mean over v10 = v0 (1 + s), s evenly spaced in
    [-spread, spread], of the single-scene objective; spread 0 is the single scene. (Batched
    and single solves round differently: 1e-9 relative.)"""
    scene = jd.io.reference_scene(t1=1.0)
    f1 = jax.jit(jd.objective_fn(scene, "rms", REF))
    p = {"d": jnp.asarray(float(scene.damper.d))}
    members = [float(f1({**p, "v10": jnp.asarray(1.0 + s)})) for s in (-0.1, 0.0, 0.1)]
    ens = jd.ensemble_objective(scene, "rms", REF, vary="v10", spread=0.1, n=3)
    v = float(ens(p))
    assert v == pytest.approx(np.mean(members), rel=1e-9), (v, members)
    assert abs(v - members[1]) > 1e-6  # the ensemble is not the centre alone
    zero = jd.ensemble_objective(scene, "rms", REF, spread=0.0, n=3)
    assert float(zero(p)) == pytest.approx(members[1], rel=1e-9)


# ---------------------------------------------------------------- CLI: optimise --smooth / --on-rough
def _scene_file(tmp_path, scene, name):
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(jd.io.scene_to_dict(scene)))
    return str(path)


def test_cli_optimise_smooth_optimises_the_smoothed_objective(tmp_path, run_cli):
    """`--smooth REL` optimises jd.smoothed_objective(fn, {d: REL}, relative=True) with Adam:
    the reported start value is the smoothed objective's (not the raw one), the
    finite-difference check is skipped, and two Adam steps of learning rate 1e-3 change d by
    about 1e-3 in its softplus variable, downhill."""
    scene = jd.io.reference_scene(t1=1.0)
    path = _scene_file(tmp_path, scene, "ref1")
    rc, out, err = run_cli(["optimise", path, "--params", "d", "--smooth", "0.1", "--steps", "2",
                            "--lr", "1e-3", "--method", "smooth", "--rtol", "1e-10", "--atol", "1e-12",
                            "--json"])
    assert rc == 0, err
    res = json.loads(out)
    assert res["smoothed"] == 0.1 and res["gradient_check"] is None and res["steps"] == 2
    d0 = float(scene.damper.d)
    raw = jd.objective_fn(scene, "rms", REF)
    sm = jd.smoothed_objective(raw, {"d": 0.1}, relative=True)
    assert res["objective_start"] == pytest.approx(float(sm({"d": d0})), rel=1e-9)
    assert abs(res["objective_start"] - float(raw({"d": d0}))) > 1e-5
    g = float(jax.grad(sm)({"d": jnp.asarray(d0)})["d"])
    step = res["optimum"]["d"] - d0
    assert np.sign(step) == -np.sign(g) and 1e-4 * d0 < abs(step) < 0.1 * d0, (step, g)
    rc, out, err = run_cli(["optimise", path, "--params", "d", "--smooth", "0", "--json"])
    assert rc == 2 and "--smooth" in err


@pytest.mark.parametrize("mode", ["raise", "warn", "ignore"])
def test_cli_optimise_on_rough(tmp_path, run_cli, monkeypatch, mode):
    """`--on-rough` against a gradient check that reports a rough objective (replaced here: the
    check itself is tested on a rough objective in test_gradients.py): raise stops with exit
    status 2 and the message before any step, warn prints the warning and goes on, ignore does
    not run the check."""
    from jaxdamper import _optimise

    calls = []

    def rough(vg, params, **kw):
        calls.append(params)
        return _optimise.GradientCheck({"d": 1.0}, {"d": -3.0}, {"d": 7.0}, False, 1.4)

    monkeypatch.setattr(_optimise, "_check_gradient", rough)
    path = _scene_file(tmp_path, jd.io.reference_scene(t1=1.0), "ref1")
    rc, out, err = run_cli(["optimise", path, "--params", "d", "--steps", "1", "--method", "smooth",
                            "--rtol", "1e-10", "--atol", "1e-12", "--on-rough", mode, "--json"])
    if mode == "raise":
        assert rc == 2 and "not informative" in err and out == "" and len(calls) == 1, (rc, err)
        return
    assert rc == 0, err
    res = json.loads(out)
    assert res["steps"] == 1
    if mode == "warn":
        assert len(calls) == 1 and "warning:" in err and "not informative" in err
        assert res["gradient_check"]["informative"] is False and res["gradient_check"]["worst"] == 1.4
    else:
        assert calls == [] and "warning" not in err and res["gradient_check"] is None


def test_check_gradient_then_optimise_trace_the_objective_once():
    """`check_gradient(fn, p)` and `optimise(fn, p)` share one compiled value-and-gradient of
    `fn`: the objective is traced once for both (twice when each compiled its own)."""
    traces = []

    def fn(p):
        traces.append(1)  # runs once per trace, not per call
        return (p["a"] - 2.0) ** 2 + 0.5 * (p["b"] + 1.0) ** 2

    chk = jd.check_gradient(fn, {"a": 0.5, "b": 0.0})
    assert chk.informative
    res = jd.optimise(fn, {"a": 0.5, "b": 0.0}, max_steps=30)
    assert len(traces) == 1
    # the shared function is the objective's own gradient: the optimum of the quadratic
    # L-BFGS stops at gtol=1e-12 (gradient norm) or xtol=1e-11 (relative step): on this quadratic both
    # leave the optimum far closer than the 1e-6 asserted
    assert abs(res.optimum["a"] - 2.0) < 1e-6 and abs(res.optimum["b"] + 1.0) < 1e-6
