"""Forcing: `Harmonic` on the exact and hybrid routes, the beam's tip force, `TimeFunction` on the
hybrid route, its step-check bound, and the scene file's `forcing` block.

The reference is `jaxdamper.paper.reference.piecewise_reference`, written from the physics, not from
jaxdamper's matrices, and integrated by scipy at rtol 1e-12.

Tolerances: the reference's local error is rtol 1e-12; the impact sequence amplifies it into
the global error. Measured on the SDOF scenes below (54 cases), the state at t1 is within 4.2e-9
of max|z| on the exact route and 8.5e-9 on the hybrid route (rtol 1e-12); in the worst case the
exact route's gap falls with the reference's rtol (3.0e-8 at 1e-11, 4.2e-9 at 1e-12, 6.0e-10 at
1e-13), so it is the reference's error, and the bound 1e-7 leaves it a factor 12. Contact times
agree to 1.8e-9 s (bound 1e-8 s), the RMS of x1 to 7.8e-12 relative (bound 1e-10), the external
work to 5.8e-11 J (bound 1e-9 of E0 + |W|), and the balance closes to 1e-12 (exact, round-off)
and 7e-12 (hybrid, its quadratures at rtol 1e-12) of E0 (bound 1e-10).
"""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate

import jaxdamper as jd
from jaxdamper.paper.reference import piecewise_reference
from jaxdamper._routes.hybrid import _System

W = 2.0 * math.pi  # the structure's natural frequency (rad/s), period 1 s
ZETA, MU, D = 0.01, 0.05, 0.1
W1, Z1, ALPHA = 50.0 * W, 0.1, 0.8
F0, T1 = 1.0, 3.0
TS = np.linspace(0.0, T1, 31)  # one save grid: one compiled shape per route and law
OMEGAS = {"below": 0.6 * W, "at": W, "above": 1.6 * W}
PHASES = (0.0, 1.0, -2.5)
LAWS = {
    "kelvin-voigt": jd.KelvinVoigt(W1, Z1),
    "clamped": jd.Clamped(jd.KelvinVoigt(W1, Z1)),
    "restitution": jd.Restitution(ALPHA),
}
# one route object each: their float fields are static under jit, so equal objects share the
# compiled functions across the parametrised cases
EXACT = jd.Exact(max_events=64)
HYBRID = jd.Hybrid(rtol=1e-12, atol=1e-14, max_segments=64)
STATE_TOL = 1e-7  # the reference's global error through the impacts (module docstring)


# ---------------------------------------------------------------------------------------------
# Harmonic forcing on an SDOF structure, exact and hybrid routes


E0 = 0.5 * (1.0 + MU)  # the initial mechanical energy (J): both masses at 1 m/s, M = 1 kg


def _sdof_scene(law, forcing):
    return jd.Scene(jd.SDOF(1.0, W, ZETA), jd.ImpactDamper(MU, D, LAWS[law]),
                    jd.InitialState(0.0, 1.0, 0.0, 1.0), T1, forcing=forcing)


def _sdof_reference(law, force):
    m = MU * 1.0
    lw = ("restitution", ALPHA) if law == "restitution" else (law, m * W1**2, 2.0 * m * Z1 * W1)
    return piecewise_reference(1.0, 2.0 * ZETA * W, W**2, 1.0, 1.0, 1.0, force, T1, m, D, lw, [0.0], [1.0], 0.0, 1.0)


@functools.lru_cache(maxsize=None)
def _harmonic_reference(law, omega, phase):
    return _sdof_reference(law, lambda t: F0 * math.cos(OMEGAS[omega] * t + phase))


def _check_against_reference(tr, ref):
    """State at t1, impacts, RMS of x1, external work and the energy balance."""
    ours = np.array([float(tr.x1[-1]), float(tr.v1[-1]), float(tr.x2[-1]), float(tr.v2[-1])])
    theirs = np.array([ref["q"][0], ref["p"][0], ref["x2"], ref["v2"]])
    err = np.max(np.abs(ours - theirs)) / np.max(np.abs(theirs))
    assert err < STATE_TOL, (ours, theirs, err)
    starts = np.asarray(tr.impacts.t_start)[np.asarray(tr.impacts.valid)]
    assert starts.shape == ref["starts"].shape and len(starts) >= 8, (starts, ref["starts"])
    np.testing.assert_allclose(starts, ref["starts"], atol=1e-8, rtol=0)
    rms = math.sqrt(ref["int_x1_sq"] / T1)
    assert abs(float(tr.rms_x1) - rms) < 1e-10 * rms
    work = float(tr.energy.external_work[-1])
    assert abs(work - ref["work"]) < 1e-9 * (E0 + abs(ref["work"])), (work, ref["work"])
    assert float(jnp.max(jnp.abs(tr.energy.residual()))) < 1e-10


@pytest.mark.parametrize("phase", PHASES)
@pytest.mark.parametrize("omega", list(OMEGAS))
@pytest.mark.parametrize("law", list(LAWS))
@pytest.mark.parametrize("route", ["exact", "hybrid"])
def test_harmonic_forcing_against_reference(route, law, omega, phase):
    """F cos(Omega t + phase) below, at and above resonance, for three laws on both routes:
    10-15 contacts over 3 s (1.8 to 4.8 forcing periods), every one found, at the reference's
    times; the external work ranges from -0.11 J to +2.23 J (at resonance, phase 0) against
    E0 = 0.525 J. Measured agreement: the module docstring."""
    scene = _sdof_scene(law, jd.Harmonic(F0, OMEGAS[omega], phase))
    tr = jd.simulate(scene, EXACT if route == "exact" else HYBRID, ts=TS)
    _check_against_reference(tr, _harmonic_reference(law, omega, phase))


def test_harmonic_phase_and_sign_conventions():
    """F cos(Omega t + phase) as a function; its bound is |F|; at resonance with phase 0 the force
    does positive work (it is in phase with v1 = cos(omega t) of the start); reversing F and
    subtracting pi from the phase is the same force (the forcing states differ by sin(pi) ~
    1.2e-16, which the contacts amplify: 1e-9)."""
    h = jd.Harmonic(2.0, 3.0, 1.0)
    t = jnp.linspace(0.0, 4.0, 9)
    np.testing.assert_allclose(np.asarray(h(t)), 2.0 * np.cos(3.0 * np.asarray(t) + 1.0), rtol=0, atol=1e-15)
    assert float(h.bound(0.0, 10.0)) == 2.0 and float(jd.Harmonic(-2.0, 3.0).bound(0.0, 1.0)) == 2.0
    a = jd.simulate(_sdof_scene("kelvin-voigt", jd.Harmonic(F0, W, 0.0)), EXACT, ts=TS)
    b = jd.simulate(_sdof_scene("kelvin-voigt", jd.Harmonic(-F0, W, -math.pi)), EXACT, ts=TS)
    assert float(a.energy.external_work[-1]) > 1.0
    np.testing.assert_allclose(np.asarray(a.x1), np.asarray(b.x1), rtol=0, atol=1e-9)


@pytest.mark.parametrize("kwargs, match", [
    (dict(F=1.0, Omega=0.0), r"`Omega` \(in rad/s\) must be > 0"),
    (dict(F=1.0, Omega=-1.0), r"`Omega` \(in rad/s\) must be > 0"),
    (dict(F=float("nan"), Omega=1.0), r"`F` must be finite"),
    (dict(F=1.0, Omega=1.0, phase=float("inf")), r"`phase` must be finite"),
])
def test_harmonic_refuses_bad_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        jd.Harmonic(**kwargs)


# ---------------------------------------------------------------------------------------------
# TimeFunction on the hybrid route, and the bound of its step check

A1, OM1, PH1 = 0.6, 0.8 * W, 0.3
A2, OM2, PH2 = 0.5, 2.3 * W, -1.2
B, TC, SIG = 1.5, 1.3, 0.08  # a Gaussian pulse of 1.5 N, 0.08 s wide, at t = 1.3 s
SUP = A1 + A2 + B  # |F| <= A1 + A2 + B everywhere


def _two_harmonics_and_a_pulse(t):
    return A1 * jnp.cos(OM1 * t + PH1) + A2 * jnp.cos(OM2 * t + PH2) + B * jnp.exp(-(((t - TC) / SIG) ** 2))


def test_time_function_on_the_hybrid_route_against_reference():
    """Two harmonics (one below resonance, one at 2.3 omega) and a pulse, with a true bound: the
    same checks and tolerances as the harmonic cases (measured: 13 contacts, state 5.5e-11,
    contact times 8.1e-11 s, RMS 2.5e-12, work 2.7e-12 J of 0.445 J, residual 4.7e-12)."""
    scene = _sdof_scene("kelvin-voigt", jd.TimeFunction(_two_harmonics_and_a_pulse, bound=SUP))
    tr = jd.simulate(scene, HYBRID, ts=TS)

    def force(t):
        pulse = B * math.exp(-(((t - TC) / SIG) ** 2))
        return A1 * math.cos(OM1 * t + PH1) + A2 * math.cos(OM2 * t + PH2) + pulse

    _check_against_reference(tr, _sdof_reference("kelvin-voigt", force))
    with pytest.raises(NotImplementedError, match="exact route handles"):
        jd.simulate(scene, jd.Exact())


def test_time_function_bound_is_the_users_or_a_documented_heuristic():
    """Without `bound=` the step check's force bound samples |F| at a step's ends and midpoint:
    over a whole period of sin it is 0, against a true maximum of 1 (the docstrings say it is a
    heuristic). A number or a function given as `bound=` is used as it is."""
    f = jd.TimeFunction(lambda t: jnp.sin(t))
    assert float(f.bound(0.0, 2 * math.pi)) < 1e-15  # the heuristic's blind spot
    assert "heuristic" in jd.TimeFunction.__doc__ and "heuristic" in jd.AbstractForcing.bound.__doc__
    assert float(jd.TimeFunction(jnp.sin, bound=1.0).bound(0.0, 2 * math.pi)) == 1.0
    g = jd.TimeFunction(jnp.sin, bound=lambda t0, t1: jnp.where(t1 - t0 >= math.pi, 1.0, 0.5))
    assert float(g.bound(0.0, 2 * math.pi)) == 1.0 and float(g.bound(0.0, 1.0)) == 0.5
    assert float(jax.jit(lambda t: jd.TimeFunction(jnp.sin, bound=2.0).bound(t, t + 1))(0.0)) == 2.0
    for bad, err in ((-1.0, ValueError), (float("nan"), ValueError), ("big", TypeError)):
        with pytest.raises(err, match="`bound`"):
            jd.TimeFunction(jnp.sin, bound=bad)
    with pytest.raises(TypeError, match="`fn` must be a function"):
        jd.TimeFunction(1.0)


def test_free_flight_curvature_bound_holds_inside_a_step():
    """The step check needs G >= |x1''| over the step (`hybrid._GuardedController`). A structure
    at rest at t0, pushed and then pulled back (F = F_m tanh((h/2 - t)/tau)), ends the step with
    almost no energy, while inside it v1 reaches F_m h/(2M), so the damper adds c v1 to the
    acceleration just after the reversal. G is read back from the reach u0 = sqrt(2 l/G) of a
    mass coasting at rest at height l. With the old energy bound, E_max = E + 2 h F_m sqrt(2E/M)
    (first order in h), G was 1.0083 F_m/M here against max|x1''| = 1.0144 F_m/M (measured below
    it for every step h <= 0.05/omega at zeta = 0.5, 0.9, 0.99); the exact growth
    sqrt(2E) + h F_m/sqrt(M) gives 1.042 F_m/M. (No contact missed through this gap was found:
    the Taylor test's other terms have slack; the bound is now what the docstring claims.)"""
    M, om, zeta, h, Fm, tau = 1.0, 1.0, 0.9, 0.02, 1.0, 4e-4
    c, k = 2 * M * zeta * om, M * om**2

    def force(t):
        return Fm * np.tanh((h / 2 - t) / tau)

    sol = scipy.integrate.solve_ivp(lambda t, y: [y[1], (force(t) - c * y[1] - k * y[0]) / M], (0.0, h),
                                    [0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-15, dense_output=True,
                                    max_step=tau / 4)
    tt = np.linspace(0.0, h, 20001)
    x, v = sol.sol(tt)
    acc_max = np.max(np.abs((force(tt) - c * v - k * x) / M))
    scene = jd.Scene(jd.SDOF(M, om, zeta), jd.ImpactDamper(0.05, 2.0), jd.InitialState(), 1.0,
                     forcing=jd.TimeFunction(lambda t: Fm * jnp.tanh((h / 2 - t) / tau), bound=Fm))
    ell = 1.0  # the mass coasts at rest in the middle of the clearance: l = d/2 - |x2 - x1|
    y0 = jnp.array([0.0, 0.0, 0.0, 0.0])
    y1 = jnp.array([x[-1], v[-1], 0.0, 0.0])
    _, _, u0, _ = _System(scene).free_reach(0.0, h, y0, y1)
    G = 2 * ell / float(u0[0]) ** 2
    assert acc_max > 1.01 * Fm / M  # the damper's share: a bound at F_m/M alone fails
    assert G >= acc_max, (G, acc_max)


# ---------------------------------------------------------------------------------------------
# The beam's tip force (exact route; the hybrid route does not take beams)

BEAM = dict(l=0.6, rho=2700.0, E=7e10, S=3.6e-4, I=2.7e-8)
BEAM_MODES, BEAM_ZETA = 2, 0.02
BM, BX0, BD, BK1, BC1 = 2.1e-3, 0.59, 1e-3, 0.8e5, 20.0  # Table 1's damper, 1 mm clearance
BP, BF, BT1 = 0.05, 2.0, 0.05  # impulse at the tip (N s), tip force amplitude (N), horizon (s)


@pytest.mark.parametrize("ratio, phase", [(0.7, 1.0), (1.0, 0.0), (1.0, 1.0), (1.0, -2.5), (1.3, 1.0)])
def test_beam_tip_force_against_a_modal_reference(ratio, phase):
    """A harmonic tip force below, at and above the first mode (430.7 rad/s) on a two-mode
    cantilever with Table 1's clamped damper, against the modal reference built from
    `jd.beam`'s roots and shapes (modal mass rho S l, tip value psi_i(l), damper psi_i(x0)):
    state, contact times, tip and damper-point RMS, work F(t) W'(l, t) and the balance (10-14
    contacts in 50 ms; measured: state 2.1e-10 of max, times 4.3e-13 s, RMS 4.1e-13, work
    4.2e-15 J of up to 2.0e-2 J, residual 7.2e-14). The stiff contact (14x mode 1) amplifies
    round-off about 50x per contact (`test_beam.py`), hence bounds 50-100x above these."""
    beta = jd.beam.frequency_roots(BEAM_MODES)
    w = np.asarray(jd.beam.natural_frequencies(beta, *BEAM.values()))
    Mi = BEAM["rho"] * BEAM["S"] * BEAM["l"]
    psi0 = np.asarray(jd.beam.mode_shape(beta, BX0 / BEAM["l"]))
    psil = np.asarray(jd.beam.mode_shape(beta, 1.0))
    Om = ratio * w[0]
    scene = jd.Scene(jd.CantileverBeam(**BEAM, zeta=BEAM_ZETA, modes=BEAM_MODES),
                     jd.BeamDamper(BM, BX0, BD, jd.Clamped(jd.KelvinVoigt.from_stiffness(BK1, BC1, BM))),
                     jd.BeamInitial(P=BP), BT1, forcing=jd.Harmonic(BF, Om, phase))
    tr = jd.simulate(scene, EXACT, ts=np.linspace(0.0, BT1, 11))
    ref = piecewise_reference(np.full(BEAM_MODES, Mi), 2 * BEAM_ZETA * w * Mi, w**2 * Mi, psi0, psil, psil,
                     lambda t: BF * math.cos(Om * t + phase), BT1, BM, BD, ("clamped", BK1, BC1),
                     np.zeros(BEAM_MODES), BP * psil / Mi, 0.0, 0.0)
    ours = np.array([float(v[-1]) for v in (tr.x1, tr.v1, tr.x2, tr.v2, tr.tip)])
    theirs = np.array([psi0 @ ref["q"], psi0 @ ref["p"], ref["x2"], ref["v2"], psil @ ref["q"]])
    pos, vel = [0, 2, 4], [1, 3]
    assert np.max(np.abs(ours - theirs)[pos]) < 1e-8 * np.max(np.abs(theirs[pos])), (ours, theirs)
    assert np.max(np.abs(ours - theirs)[vel]) < 1e-8 * np.max(np.abs(theirs[vel])), (ours, theirs)
    starts = np.asarray(tr.impacts.t_start)[np.asarray(tr.impacts.valid)]
    assert starts.shape == ref["starts"].shape and len(starts) >= 8
    np.testing.assert_allclose(starts, ref["starts"], atol=1e-11, rtol=0)
    for got, integral in ((tr.rms_tip, ref["int_out_sq"]), (tr.rms_x1, ref["int_x1_sq"])):
        want = math.sqrt(integral / BT1)
        assert abs(float(got) - want) < 1e-10 * want
    E0 = 0.5 * Mi * np.sum((BP * psil / Mi) ** 2)
    assert abs(float(tr.energy.external_work[-1]) - ref["work"]) < 1e-11 * (E0 + abs(ref["work"]))
    assert float(jnp.max(jnp.abs(tr.energy.residual()))) < 1e-11


# ---------------------------------------------------------------------------------------------
# The scene file's forcing block


def _scene_dict(forcing=None, beam=False):
    data = dict(jd.io.TABLE1_SCENE if beam else jd.io.REFERENCE_SCENE)
    if forcing is not None:
        data["forcing"] = forcing
    return data


@pytest.mark.parametrize("beam", [False, True])
def test_forcing_block_keys(beam):
    """kind harmonic with F, Omega, phase; phase absent is 0; kind none and an absent block are
    NoForcing; the block survives scene_to_dict (an SDOF's main mass or a beam's tip)."""
    sc = jd.io.scene_from_dict(_scene_dict({"kind": "harmonic", "F": -2.5, "Omega": 6, "phase": 1.25}, beam))
    f = sc.forcing
    assert isinstance(f, jd.Harmonic) and (float(f.F), float(f.Omega), float(f.phase)) == (-2.5, 6.0, 1.25)
    back = jd.io.scene_to_dict(sc)["forcing"]
    assert back == {"kind": "harmonic", "F": -2.5, "Omega": 6.0, "phase": 1.25}
    assert float(jd.io.scene_from_dict(_scene_dict(back, beam)).forcing.phase) == 1.25
    sc = jd.io.scene_from_dict(_scene_dict({"kind": "harmonic", "F": 1.0, "Omega": 2.0}, beam))
    assert float(sc.forcing.phase) == 0.0
    for block in ({"kind": "none"}, None):
        sc = jd.io.scene_from_dict(_scene_dict(block, beam))
        assert isinstance(sc.forcing, jd.NoForcing) and "forcing" not in jd.io.scene_to_dict(sc)


HARM = {"kind": "harmonic", "F": 1.0, "Omega": 6.0}
ONE_OF = r"must be one of none, harmonic, white-noise, but is "


@pytest.mark.parametrize("block, match", [
    ({"kind": "harmonic", "Omega": 6.0}, r"^forcing\.F: missing"),
    ({"kind": "harmonic", "F": 1.0}, r"^forcing\.Omega: missing"),
    ({"F": 1.0, "Omega": 6.0}, r"^forcing\.kind: " + ONE_OF + "null"),
    (dict(HARM, kind="impulse"), r"^forcing\.kind: " + ONE_OF + '"impulse"'),
    ({"kind": 1}, r"^forcing\.kind: " + ONE_OF + "1"),
    (dict(HARM, Omega=0.0), r"^forcing\.Omega: must be > 0\.0 \(finite\), but is 0\.0"),
    (dict(HARM, Omega=-6.0), r"^forcing\.Omega: must be > 0\.0 \(finite\), but is -6\.0"),
    (dict(HARM, Omega=float("inf")), r"^forcing\.Omega: must be > 0\.0 \(finite\), but is inf"),
    (dict(HARM, F=float("nan")), r"^forcing\.F: must be finite .*, but is nan"),
    (dict(HARM, F=float("-inf")), r"^forcing\.F: must be finite .*, but is -inf"),
    (dict(HARM, phase=float("nan")), r"^forcing\.phase: must be finite .*, but is nan"),
    (dict(HARM, F="1.0"), r'^forcing\.F: must be a number, but is "1\.0"'),
    (dict(HARM, F=True), r"^forcing\.F: must be a number, but is true"),
    (dict(HARM, Omega=[6.0]), r"^forcing\.Omega: must be a number, but is \[6\.0\]"),
    (dict(HARM, phase=None), r"^forcing\.phase: must be a number, but is null"),
    (dict(HARM, amplitude=1.0), r"^forcing\.amplitude: unknown key \(allowed: F, Omega, S0, kind, phase\)"),
    ({"kind": "none", "F": 1.0}, r"^forcing\.F: not a key of kind none"),
    ({"kind": "white-noise"}, r"^forcing\.S0: missing"),
    ({"kind": "white-noise", "S0": 0.0}, r"^forcing\.S0: must be > 0\.0 \(finite\), but is 0\.0"),
    ({"kind": "white-noise", "S0": -1.0}, r"^forcing\.S0: must be > 0\.0 \(finite\), but is -1\.0"),
    ({"kind": "white-noise", "S0": 1e-3, "F": 1.0}, r"^forcing\.F: not a key of kind white-noise"),
    ({"kind": "harmonic", "F": 1.0, "Omega": 6.0, "S0": 1.0}, r"^forcing\.S0: not a key of kind harmonic"),
    ("harmonic", r'^forcing: must be an object, but is "harmonic"'),
    ([1.0, 6.0], r"^forcing: must be an object"),
])
@pytest.mark.parametrize("beam", [False, True])
def test_forcing_block_bad_values_name_the_key(block, match, beam):
    with pytest.raises(jd.io.SceneFileError, match=match):
        jd.io.scene_from_dict(_scene_dict(block, beam))


def test_time_function_has_no_scene_file_form():
    """scene_to_dict used to drop a TimeFunction silently (the file then held an unforced
    scene); it now says so."""
    sc = _sdof_scene("kelvin-voigt", jd.TimeFunction(jnp.cos, bound=1.0))
    with pytest.raises(jd.io.SceneFileError, match="forcing: a TimeFunction forcing has no scene-file form"):
        jd.io.scene_to_dict(sc)


def test_white_noise_block_round_trips():
    sc = jd.io.scene_from_dict(_scene_dict({"kind": "white-noise", "S0": 2.5e-3}))
    assert isinstance(sc.forcing, jd.WhiteNoise) and float(sc.forcing.S0) == 2.5e-3
    assert jd.io.scene_to_dict(sc)["forcing"] == {"kind": "white-noise", "S0": 2.5e-3}


def test_sampled_force_on_the_hybrid_route_against_reference():
    """A piecewise-linear force through random samples (a white-noise realisation's form): the
    same checks and tolerances as the harmonic cases, the reference interpolating the samples
    itself (np.interp). Its bound over a step is the largest |sample| the step touches, and its
    samples are the solver's step ends."""
    rng = np.random.default_rng(7)
    dt = 0.05
    values = 2.0 * F0 * rng.standard_normal(int(T1 / dt) + 1)
    force = jd.SampledForce(values, dt)
    scene = _sdof_scene("kelvin-voigt", force)
    tr = jd.simulate(scene, HYBRID, ts=TS)
    grid = np.arange(values.size) * dt
    _check_against_reference(tr, _sdof_reference("kelvin-voigt", lambda t: float(np.interp(t, grid, values))))
    # the interpolant, its bound and its knots
    t = np.linspace(0.0, T1, 1001)
    # round-off: frac = t/dt - i carries ~ (T1/dt) eps = 1e-14 absolute, times jumps of up to ~10 N
    np.testing.assert_allclose(np.asarray(jax.vmap(force)(jnp.asarray(t))), np.interp(t, grid, values),
                               rtol=0, atol=1e-12)
    assert float(force.bound(0.12, 0.18)) == np.max(np.abs(values[2:5]))
    assert float(force.bound(0.0, T1)) == np.max(np.abs(values))
    assert float(force.bound(T1 + 1.0, T1 + 2.0)) == abs(values[-1])  # held beyond the last sample
    np.testing.assert_allclose(np.asarray(force.knots()), grid, rtol=1e-15)
    with pytest.raises(NotImplementedError, match="exact route handles"):
        jd.simulate(scene, jd.Exact())
    with pytest.raises(ValueError, match="`values` must be a 1-d array"):
        jd.SampledForce([1.0], dt)
    with pytest.raises(ValueError, match="`dt`"):
        jd.SampledForce(values, 0.0)
