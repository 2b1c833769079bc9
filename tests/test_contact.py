"""Single impacts against Eqs. 26-27 (Figs. 4-5), other laws on the hybrid route, smooth route order."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import jaxdamper as jd
from jaxdamper import analytic

W_STRUCT = 1e-5  # structure frequency << contact frequency: Eq. 24 neglects the structure's
# spring; its effect on alpha and tau is O((omega/omega_n)^2) = 1e-10 here.


def single_impact(beta, clamped, mu=0.05, omega1=1.0, route=None):
    """One contact of the impact mass, starting on the right wall of a 1 mm clearance at unit
    relative speed (with d = 0 the unclamped law would be one linear system, without switches)."""
    zeta1 = beta / math.sqrt(1 + mu)
    law = jd.KelvinVoigt(omega1, zeta1)
    scene = jd.Scene(jd.SDOF(1.0, W_STRUCT, 0.0), jd.ImpactDamper(mu, 1e-3, jd.Clamped(law) if clamped else law),
                     jd.InitialState(0.0, 0.0, 5e-4, 1.0), t1=12.0)
    tr = jd.simulate(scene, route or jd.Exact(max_events=8), n_save=2)
    imp = tr.impacts.as_list()[0]
    return -imp["v_rel_after"] / imp["v_rel_before"], imp["t_end"] - imp["t_start"], tr


@pytest.mark.parametrize("beta", [0.05, 0.3, 0.7, 1.0, 1.5, 3.0])
def test_clamped_contact_reproduces_eqs_26_27(beta):
    alpha, tau, _ = single_impact(beta, clamped=True)
    wn = math.sqrt(1.05)
    assert abs(alpha - analytic.restitution_eq27(beta)) < 1e-9
    assert abs(wn * tau - wn * analytic.contact_duration_eq26(beta, wn)) < 1e-9


def test_beta_one_gives_e_minus_two():
    alpha, _, _ = single_impact(1.0, clamped=True)
    assert abs(alpha - math.exp(-2)) < 1e-9
    assert abs(analytic.beta_from_restitution(math.exp(-2)) - 1.0) < 1e-12


@pytest.mark.parametrize("beta", [0.1, 0.5])
def test_unclamped_restitution_differs(beta):
    alpha, tau, _ = single_impact(beta, clamped=False)
    assert abs(alpha - analytic.restitution_unclamped(beta)) < 1e-9
    assert alpha < analytic.restitution_eq27(beta)


def test_dalpha_dbeta_closed_form_against_differences():
    for beta in (0.2, 0.9, 1.0, 2.5):
        h = 1e-6
        fd = (analytic.restitution_eq27(beta + h) - analytic.restitution_eq27(beta - h)) / (2 * h)
        assert abs(analytic.dalpha_dbeta_eq27(beta) - fd) < 1e-7


def test_hunt_crossley_hybrid_energy_balance_and_continuity():
    """Hunt-Crossley runs on the hybrid route (the exact route refuses it) and its energy account
    closes to the solver tolerance."""
    law = jd.HuntCrossley(K=2e6, chi=0.5, n=1.5)
    scene = jd.Scene(jd.SDOF(1.0, 2 * math.pi, 0.01), jd.ImpactDamper(0.05, 0.08, law),
                     jd.InitialState(0.0, 1.0, 0.0, 1.0), t1=3.0)
    tr = jd.simulate(scene, n_save=301)  # default route: hybrid, rtol 1e-8
    assert int(tr.impacts.count) > 3
    # the account is integrated with the state at rtol 1e-8; over a few contacts its drift stays
    # within 100 rtol
    assert float(jnp.max(jnp.abs(tr.energy.residual()))) < 1e-6
    with pytest.raises(NotImplementedError, match="piecewise-linear contact law"):
        jd.simulate(scene, jd.Exact())


def test_clamped_kv_hybrid_matches_exact():
    scene = jd.io.reference_scene(t1=3.0)
    law = jd.Clamped(scene.damper.contact)
    scene = jd.Scene(scene.structure, jd.ImpactDamper(scene.damper.mu, scene.damper.d, law), scene.initial, 3.0)
    ts = jnp.linspace(0, 3.0, 301)
    ex = jd.simulate(scene, jd.Exact(), ts=ts)
    hy = jd.simulate(scene, jd.Hybrid(rtol=1e-11, atol=1e-13), ts=ts)
    assert int(ex.impacts.count) == int(hy.impacts.count) > 5
    # hybrid at rtol 1e-11 over ~14 switches: 1e-7 leaves 1e4 rtol for error growth through the
    # switches (the unclamped comparison in test_exact.py gets 1e-8 at rtol 1e-12)
    assert float(jnp.max(jnp.abs(ex.x1 - hy.x1))) < 1e-7 * float(jnp.max(jnp.abs(ex.x1)))
    # the clamped release abandons stored elastic energy, booked as contact dissipation
    assert float(jnp.max(jnp.abs(ex.energy.residual()))) < 1e-9
    assert float(jnp.max(jnp.abs(hy.energy.residual()))) < 1e-7


def test_smooth_route_converges_as_eps_shrinks(ref5):
    """(The model error is studied on purpose here, so the eps/penetration guard is off.)"""
    ts = jnp.linspace(0, 5.0, 201)
    ex = jd.simulate(ref5, jd.Exact(), ts=ts)
    d = float(ref5.damper.d)
    epss = np.array([1e-3, 1e-4, 1e-5]) * d
    errs = [float(jnp.max(jnp.abs(jd.simulate(ref5, jd.Smooth(eps=e, rtol=1e-10, atol=1e-12, max_eps_ratio=None), ts=ts).x1 - ex.x1)))
            for e in epss]
    order = np.polyfit(np.log10(epss), np.log10(errs), 1)[0]
    assert order > 1.5, (errs, order)


def test_hunt_crossley_restitution_by_simulation_and_published_chi():
    """The restitution of a Hunt-Crossley contact depends only on chi v_in: a full two-mass
    simulation on the hybrid route agrees with the dimensionless computation, and of the
    published chi(e) the computation singles out Flores et al. (2011) below e ~ 0.9."""
    chi, v_in, mu = 0.4, 1.0, 0.05
    law = jd.HuntCrossley(K=1e4, chi=chi, n=1.5)
    scene = jd.Scene(jd.SDOF(1.0, W_STRUCT, 0.0), jd.ImpactDamper(mu, 0.0, law),
                     jd.InitialState(0.0, 0.0, 0.0, v_in), t1=1.0)
    imp = jd.simulate(scene, jd.Hybrid(rtol=1e-11, atol=1e-13), n_save=2).impacts.as_list()[0]
    e_sim = -imp["v_rel_after"] / imp["v_rel_before"]
    e_dimless = float(jd.hunt_crossley_restitution(chi * v_in))
    assert abs(e_sim - e_dimless) < 1e-7  # hybrid tolerance 1e-11 through one contact
    for e in (0.8, 0.6, 0.4):
        cv = jd.chi_for_restitution(e, 1.0)
        assert abs(float(jd.hunt_crossley_restitution(cv)) - e) < 1e-9
        flores = 8 * (1 - e) / (5 * e)
        hc, ln = 1.5 * (1 - e), 0.75 * (1 - e**2)
        # bounds from the computed table (experiments/hunt_crossley_chi.py): Flores is off by at
        # most 15% over e in [0.4, 0.8], Hunt-Crossley by at least 20%, Lankarani-Nikravesh 28%
        assert abs(flores - cv) / cv < 0.16
        assert abs(hc - cv) / cv > 0.19 and abs(ln - cv) / cv > 0.27


def test_restitution_rule_on_hybrid_matches_exact():
    """The rigid-wall reset of Eqs. 3-4 on both event routes: same resets at the same times."""
    scene = jd.Scene(jd.SDOF(1.0, 2 * math.pi, 0.01), jd.ImpactDamper(0.05, 0.1, jd.Restitution(0.8)),
                     jd.InitialState(0.0, 1.0, 0.0, 1.0), t1=3.0)
    ts = jnp.linspace(0, 3.0, 301)
    ex = jd.simulate(scene, jd.Exact(), ts=ts)
    hy = jd.simulate(scene, jd.Hybrid(rtol=1e-12, atol=1e-14), ts=ts)
    ie, ih = ex.impacts.as_list(), hy.impacts.as_list()
    assert len(ie) == len(ih) == 12
    # free flight between resets is smooth; at rtol 1e-12 the event times agree to ~1e-10
    np.testing.assert_allclose([i["t_start"] for i in ih], [i["t_start"] for i in ie], atol=1e-9)
    for i in ih:
        assert abs(i["v_rel_after"] + 0.8 * i["v_rel_before"]) <= 1e-12 * abs(i["v_rel_before"])
    assert float(jnp.max(jnp.abs(hy.energy.residual()))) < 1e-9
