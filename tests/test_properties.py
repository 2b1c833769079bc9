"""Property-based tests over random scenes (hypothesis). Each property compiles once: the random
scenes share their structure, only float leaves change (traced by `simulate`'s jit)."""

import math

import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import jaxdamper as jd

W = 2 * math.pi
SETTINGS = settings(max_examples=8, deadline=None, derandomize=True)


@st.composite
def scenes(draw, clamped=False, omega=W, zeta=None, periods=3.0, mass_at_rest=False):
    mu = draw(st.floats(0.01, 0.2))
    ratio = draw(st.floats(10.0, 60.0))
    zeta1 = draw(st.floats(0.05, 1.0))
    v0 = draw(st.floats(0.5, 2.0)) * draw(st.sampled_from([-1.0, 1.0]))
    d = draw(st.floats(0.05, 1.0)) * abs(v0) / W
    x20 = draw(st.floats(-0.5, 0.5)) * d
    z = draw(st.floats(0.0, 0.05)) if zeta is None else zeta
    law = jd.KelvinVoigt(ratio * W, zeta1)
    return jd.Scene(jd.SDOF(1.0, omega, z), jd.ImpactDamper(mu, d, jd.Clamped(law) if clamped else law),
                    jd.InitialState(0.0, v0, x20, 0.0 if mass_at_rest else v0), t1=periods)


@SETTINGS
@given(scenes(clamped=True))
def test_free_decay_never_creates_energy(scene):
    """Mechanical energy is non-increasing at every save time and the dissipations are
    non-negative; the balance closes (round-off of the exact integrals: 1e-10 of E0)."""
    tr = jd.simulate(scene, n_save=301)
    e = tr.energy
    mech = np.asarray(e.structural + e.impact_kinetic + e.contact_potential)
    e0 = mech[0]
    assert np.all(np.diff(mech) <= 1e-10 * e0)
    assert float(jnp.min(e.dissipated_structure)) >= -1e-12 * e0
    assert float(jnp.min(e.dissipated_contact)) >= -1e-12 * e0
    assert float(jnp.max(jnp.abs(e.residual()))) < 1e-10


@SETTINGS
@given(scenes(omega=1e-6, zeta=0.0, mass_at_rest=True))
def test_momentum_is_conserved_through_every_impact(scene):
    """With the structure's spring negligible (omega = 1e-6 rad/s: its force over 3 s is 1e-12
    of the momentum) and no structural damping, only the contact acts: M v1 + m v2 stays
    constant through every impact, to round-off. The structure starts moving and the impact
    mass at rest, so every scene has impacts."""
    tr = jd.simulate(scene, n_save=301)
    assert int(tr.impacts.count) >= 1
    p = np.asarray(scene.structure.M * tr.v1 + scene.m * tr.v2)
    assert np.max(np.abs(p - p[0])) < 1e-10 * abs(p[0])


@SETTINGS
@given(scenes())
def test_flipping_the_initial_state_mirrors_the_trajectory(scene):
    """The model is odd in the state (symmetric walls): -z0 gives -z(t), to round-off."""
    ini = scene.initial
    flipped = jd.Scene(scene.structure, scene.damper, jd.InitialState(-ini.x1, -ini.v1, -ini.x2, -ini.v2), scene.t1)
    a, b = jd.simulate(scene, n_save=101), jd.simulate(flipped, n_save=101)
    scale = float(jnp.max(jnp.abs(a.x2)))
    for u, v in ((a.x1, b.x1), (a.x2, b.x2), (a.v1, b.v1)):
        assert float(jnp.max(jnp.abs(u + v))) < 1e-9 * max(scale, float(jnp.max(jnp.abs(u))))
    assert int(a.impacts.count) == int(b.impacts.count)


@settings(max_examples=5, deadline=None, derandomize=True)
@given(scenes(periods=2.0))
def test_exact_and_hybrid_routes_agree(scene):
    """Hybrid at rtol 1e-10 against the exact route over 2 periods: RMS to 1e-6 relative
    (the hybrid's own tolerance, amplified by a few impacts). One of these scenes has a
    shallow re-contact (12 impacts found by the exact route and by scipy DOP853 with events at
    rtol 1e-12, whose RMS agrees with the exact route to 2e-13) that a hybrid with unchecked
    free-flight steps lost (7 impacts). Both hybrids run here: the default, whose free-flight
    steps are checked against a contact inside them (`hybrid._GuardedController`), and one
    with no step bound at all (`dtmax=None`), which the check alone must keep right."""
    a = jd.simulate(scene, jd.Exact(), n_save=2)
    for dtmax in ("auto", None):
        b = jd.simulate(scene, jd.Hybrid(rtol=1e-10, atol=1e-12, dtmax=dtmax), n_save=2)
        assert int(a.impacts.count) == int(b.impacts.count), dtmax
        assert abs(float(a.rms_x1) - float(b.rms_x1)) < 1e-6 * float(a.rms_x1), dtmax


@SETTINGS
@given(scenes(clamped=True))
def test_a_clearance_wider_than_the_motion_recovers_the_bare_oscillator(scene):
    """d -> infinity: with the clearance wider than twice any relative excursion in free flight
    (|y(t)| <= |y0| + |v2| t1 + |v1|/omega_d + ...), no contact happens and x1 is the damped
    oscillator's closed form; agreement to 1e-12 of the amplitude (the matrix exponential's
    round-off over 3 periods)."""
    st_ = scene.structure
    ini = scene.initial
    w, z = float(st_.omega), float(st_.zeta)
    wd = w * math.sqrt(1 - z * z)
    amp = abs(float(ini.v1)) / wd + abs(float(ini.x1))
    d = 2.0 * (abs(float(ini.x2)) + abs(float(ini.v2)) * float(scene.t1) + amp) * 1.5
    wide = jd.Scene(st_, jd.ImpactDamper(scene.damper.mu, d, scene.damper.contact), ini, scene.t1)
    ts = jnp.linspace(0.0, float(scene.t1), 61)
    tr = jd.simulate(wide, ts=ts)
    t = np.asarray(ts)
    x0, v0 = float(ini.x1), float(ini.v1)
    bare = np.exp(-z * w * t) * (x0 * np.cos(wd * t) + (v0 + z * w * x0) / wd * np.sin(wd * t))
    assert int(tr.impacts.count) == 0
    assert np.max(np.abs(np.asarray(tr.x1) - bare)) < 1e-12 * amp
