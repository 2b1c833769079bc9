"""Singular points give no NaN in values or gradients (issue 6), and a long run keeps its
memory bounded by what is saved while the energy balance closes."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdamper as jd
from jaxdamper import analytic as an

W = 2 * math.pi


def finite(tree):
    return all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree.leaves(tree))


def test_double_root_zeta1_equal_sqrt_mu():
    """zeta1 = sqrt(mu) exactly is the double root of Eq. 13 and the joint of Eqs. 21/22: the
    closed forms stay finite, and the simulated energy integral and its gradient are finite
    and agree with central differences (the matrix exponential has no singularity there; the
    tolerance 1e-6 is the differences' truncation at step 1e-5 on this smooth function)."""
    mu = 0.01
    z = math.sqrt(mu)
    assert np.all(np.isfinite(an.roots_eq13(mu, z)))
    assert math.isfinite(an.x20_opt_paper(mu, z, 1.0)) and math.isfinite(an.x20_cancel_slow_exact(mu, z))
    lin = jd.Scene(jd.SDOF(1.0, 1.0, 0.0), jd.ImpactDamper(mu, 0.0, jd.KelvinVoigt(1.0, z)),
                   jd.InitialState(0.0, 1.0, 0.0, 1.0), t1=50.0)
    f = jd.objective_fn(lin, "energy-integral")
    p = {"zeta1": z, "x20": an.x20_opt_paper(mu, z, 1.0)}
    v, g = jax.value_and_grad(f)(p)
    assert finite((v, g))
    h = 1e-5
    fd = (f({**p, "zeta1": z + h}) - f({**p, "zeta1": z - h})) / (2 * h)
    assert abs(float(g["zeta1"]) - float(fd)) < 1e-6 * max(1.0, abs(float(fd)))


def test_beta_one_in_eqs_26_27():
    """beta = 1 is where Eqs. 26-27 change form (critically damped contact): alpha = e^-2,
    omega_n tau = 2, the slope is continuous across it, and the simulated impact's restitution
    and its gradient with respect to zeta1 are finite."""
    assert abs(an.restitution_eq27(1.0) - math.exp(-2)) < 1e-15
    assert abs(an.contact_duration_eq26(1.0) - 2.0) < 1e-12
    left, right = an.dalpha_dbeta_eq27(1.0 - 1e-4), an.dalpha_dbeta_eq27(1.0 + 1e-4)
    assert math.isfinite(an.dalpha_dbeta_eq27(1.0)) and abs(left - right) < 1e-3
    mu = 0.05
    z1 = 1.0 / math.sqrt(1 + mu)

    def restitution(zeta1):
        law = jd.Clamped(jd.KelvinVoigt(1.0, zeta1))
        sc = jd.Scene(jd.SDOF(1.0, 1e-5, 0.0), jd.ImpactDamper(mu, 1e-3, law), jd.InitialState(0.0, 0.0, 5e-4, 1.0),
                      t1=12.0)
        tr = jd.simulate(sc, jd.Exact(max_events=8), n_save=2)
        return -tr.impacts.v_rel_after[0] / tr.impacts.v_rel_before[0]

    a, da = jax.value_and_grad(restitution)(z1)
    assert finite((a, da))
    assert abs(float(a) - math.exp(-2)) < 1e-9  # Eq. 27 at beta = 1 (tests/test_contact.py: 8e-12)


def test_grazing_contact():
    """The impact mass at rest, the structure swinging with amplitude A = v1/omega (no damping):
    y = -x1 reaches d/2 exactly when d = 2A, a contact of zero depth. The RMS and its gradient
    are finite on both sides and at the graze. Just below and just above, the RMS is the free
    one to 1e-12 (a contact 1e-9 d deep changes it at that order). At the graze itself the
    switching time is a double root, resolved only to ~sqrt(eps) in time, and the RMS moves by
    3.5e-10 (3e-9 relative, measured): the tolerance 1e-8 relative is that resolution."""
    A = 1.0 / W
    law = jd.KelvinVoigt(50 * W, 0.1)

    def rms(d):
        sc = jd.Scene(jd.SDOF(1.0, W, 0.0), jd.ImpactDamper(0.05, d, law), jd.InitialState(0.0, 1.0, 0.0, 0.0), t1=1.0)
        return jd.simulate(sc, n_save=2).rms_x1

    vg = jax.jit(jax.value_and_grad(rms))
    out = [vg(2 * A * (1 + s)) for s in (-1e-9, 0.0, 1e-9)]
    assert finite(out)
    vals = [float(v) for v, _ in out]
    assert abs(vals[0] - vals[2]) < 1e-12
    assert abs(vals[1] - vals[2]) < 1e-8 * vals[2]
    free = 1.0 / W / math.sqrt(2) * math.sqrt(1 - math.sin(2 * W) / (2 * W))  # RMS of A sin(omega t) over 1 s
    assert abs(vals[2] - free) < 1e-12


def test_structure_at_rest():
    """v0 = 0 and nothing displaced: nothing moves. The RMS is 0 with zero (not NaN) gradients;
    the energy-normalised objectives have E0 = 0 and say so instead of returning 0/0."""
    sc = jd.Scene(jd.SDOF(1.0, W, 0.01), jd.ImpactDamper(0.05, 0.1, jd.KelvinVoigt(50 * W, 0.1)),
                  jd.InitialState(0.0, 0.0, 0.0, 0.0), t1=2.0)
    v, g = jax.value_and_grad(jd.objective_fn(sc, "rms"))({"zeta1": 0.1, "d": 0.1, "x20": 0.0})
    assert float(v) == 0.0 and all(float(x) == 0.0 for x in g.values())
    with pytest.raises(Exception, match="initial structural energy E0, which is 0 here"):
        jd.objective_fn(sc, "energy-integral")({"zeta1": 0.1})


def test_very_stiff_contact():
    """omega1/omega = 1e4 (contact 5e-5 s against a 1 s period), light contact damping: value
    and gradient finite on the exact route, and the gradient agrees with central differences
    over one period (few impacts, so the objective is smooth at this scale)."""
    law = jd.Clamped(jd.KelvinVoigt(1e4 * W, 0.05))
    sc = jd.Scene(jd.SDOF(1.0, W, 0.01), jd.ImpactDamper(0.05, 0.5 / W, law), jd.InitialState(0.0, 1.0, 0.0, 1.0),
                  t1=1.0)
    f = jd.objective_fn(sc, "rms")
    chk = jd.check_gradient(f, {"d": 0.5 / W, "zeta1": 0.05})
    assert finite(chk.ad) and chk.informative, chk


def test_long_run_memory_is_what_is_saved_and_energy_closes():
    """10^4 structural periods of the reference scene (the contacts die out after a few dozen
    periods; the search then crosses 3e5 grid points of free flight): the compiled program's
    buffers depend on n_save and max_events only, so the same executable runs 10 and 10^4
    periods with the same memory, and the energy balance closes at the end to 1e-9 E0."""
    ref = jd.io.reference_scene()
    route = jd.Exact(max_events=256)

    def run(t1):
        sc = jd.Scene(ref.structure, ref.damper, ref.initial, t1)
        tr = jd.simulate(sc, route, n_save=1001)
        return tr.x1, tr.energy.residual(), tr.impacts.count

    compiled = jax.jit(run).lower(10.0).compile()
    mem = compiled.memory_analysis()
    x1, res, n = compiled(1e4)
    assert finite(x1) and int(n) > 50
    assert float(jnp.max(jnp.abs(res))) < 1e-9 * 0.5 * float(ref.initial.v1) ** 2
    if mem is not None:  # the buffers: about n_save and max_events times the state, not the horizon
        assert mem.temp_size_in_bytes < 50e6, mem.temp_size_in_bytes
