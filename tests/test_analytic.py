"""The paper's closed forms against exact computation, with the order of their error."""

import math

import numpy as np

from jaxdamper import analytic


def _match(a, b):
    return max(min(abs(x - y) for y in b) for x in a)


def test_eq13_roots_error_is_second_order():
    """Eq. 13 against the exact roots of the characteristic polynomial of Eqs. 5-6, at fixed
    zeta1/sqrt(mu): the error falls like eps^2 with eps = sqrt(mu) (a perturbation result with
    first-order terms in zeta1 and sqrt(mu))."""
    errs, eps = [], []
    for mu in (0.04, 0.01, 0.0025):
        z1 = 0.5 * math.sqrt(mu)
        errs.append(_match(analytic.roots_eq13(mu, z1), analytic.roots_exact(mu, z1)))
        eps.append(math.sqrt(mu))
    order = np.polyfit(np.log(eps), np.log(errs), 1)[0]
    assert 1.8 < order < 2.2, (errs, order)


def test_eq11_drops_a_term_of_the_exact_polynomial():
    p11 = analytic.char_poly_eq11(0.01, 0.1)
    pex = analytic.char_poly_exact(0.01, 0.1)
    diff = pex - p11
    assert abs(diff[1] - 2 * 0.01 * 0.1) < 1e-15  # the mu * 2 zeta1 s^3 term
    assert np.allclose(diff[[0, 2, 3, 4]], 0.0)


def test_slow_flow_eigenvalues_are_eq13_real_parts():
    for mu, z1 in ((0.01, 0.05), (0.01, 0.3)):
        L = np.array([[0, -0.5j * mu], [-0.5j, -z1]])
        lam = np.sort_complex(np.linalg.eigvals(L))
        r = np.sqrt(complex(z1**2 - mu))
        ref = np.sort_complex(np.array([-(z1 + r) / 2, -(z1 - r) / 2]))
        assert np.max(np.abs(lam - ref)) < 1e-14


def test_eq21_does_not_join_eq22():
    mu, v0 = 0.01, 1.0
    z1 = math.sqrt(mu) * (1 - 1e-9)
    gap_paper = analytic.x20_opt_eq21(mu, z1, v0) - analytic.x20_opt_eq22(mu, v0)
    assert abs(gap_paper + 0.5) < 1e-6  # -(1/2) v0/omega_a: an O(1) jump at the double root
    gap_lead = analytic.x20_opt_leading(mu, z1, v0) - analytic.x20_opt_eq22(mu, v0)
    assert abs(gap_lead) < 1e-6
    z1 = math.sqrt(mu) * (1 + 1e-12)
    assert abs(analytic.x20_opt_eq23(mu, z1, v0) - analytic.x20_opt_eq22(mu, v0)) < 1e-4


def test_eq23_cancels_slow_mode_of_slow_flow():
    mu, z1, v0 = 0.01, 0.3, 1.0
    y0 = analytic.x20_opt_eq23(mu, z1, v0)
    t = np.linspace(0, 400, 4001)
    x = analytic.slow_flow_response(t, mu, z1, v0, y0)
    slow = (z1 - math.sqrt(z1**2 - mu)) / 2
    fast = (z1 + math.sqrt(z1**2 - mu)) / 2
    # late amplitude decays at the fast rate, not the slow one
    late = np.max(np.abs(x[t > 300]))
    assert late < 10 * math.exp(-fast * 300) and late < 1e-3 * math.exp(-slow * 300)


def _gaps(ratio, form):
    mus = np.array([0.04, 0.01, 0.0025, 0.000625])
    gaps = []
    for mu in mus:
        z1 = ratio * math.sqrt(mu)
        ref = analytic.x20_cancel_slow_exact(mu, z1)
        gaps.append(abs(form(mu, z1) - ref) / abs(ref))
    return mus, np.array(gaps)


def test_eq23_holds_at_second_order():
    """Case III (zeta1 = 3 sqrt(mu)): Eq. 23 against the exact slow-mode optimum, relative gap
    ~ mu (second order in eps = sqrt(mu); measured 4.1e-2, 1.05e-2, 2.65e-3, 6.65e-4)."""
    mus, gaps = _gaps(3.0, lambda mu, z1: analytic.x20_opt_eq23(mu, z1, 1.0))
    order = np.polyfit(np.log(mus), np.log(gaps), 1)[0]
    assert 0.9 < order < 1.1, (gaps, order)


def test_eq22_fails_its_order_and_the_corrected_form_restores_it():
    """Case II (zeta1 = sqrt(mu)): Eq. 22's gap falls only like mu^0.2-0.3 (the double root splits
    by a square root), below the mu^0.5 of a first-order perturbation result; the corrected form
    -(1 + mu^(1/4))/sqrt(mu) falls like mu^0.8."""
    mus, gaps = _gaps(1.0, lambda mu, z1: analytic.x20_opt_eq22(mu, 1.0))
    order = np.polyfit(np.log(mus), np.log(gaps), 1)[0]
    assert 0.15 < order < 0.35, (gaps, order)
    mus, gaps_c = _gaps(1.0, lambda mu, z1: analytic.x20_opt_eq22_corrected(mu, 1.0))
    order_c = np.polyfit(np.log(mus), np.log(gaps_c), 1)[0]
    assert order_c > 0.7 and np.all(gaps_c < gaps), (gaps_c, order_c)


def test_eq21_envelope_optimum_against_the_slow_mode():
    """Case I (zeta1 = sqrt(mu)/2): the exact modes decay at rates that differ at O(mu) (0.0213
    and 0.0292 at mu = 0.01), so the late-time optimum cancels the slower one. Eq. 21 as printed
    approaches it like mu^0.6, the leading-order -zeta1/mu like mu^0.5: the printed mu/2 term is
    a genuine next-order improvement for this objective."""
    mus, gp = _gaps(0.5, lambda mu, z1: analytic.x20_opt_eq21(mu, z1, 1.0))
    _, gl = _gaps(0.5, lambda mu, z1: analytic.x20_opt_leading(mu, z1, 1.0))
    op = np.polyfit(np.log(mus), np.log(gp), 1)[0]
    ol = np.polyfit(np.log(mus), np.log(gl), 1)[0]
    assert 0.5 < op < 0.75 and 0.45 < ol < 0.55 and np.all(gp < gl), (gp, gl, op, ol)


def test_energy_integral_optimum_is_exact():
    """int_0^inf E dt = z0^T P z0 with A^T P + P A = -Q (Lyapunov); it is quadratic in y0, and its
    minimiser equals -2 zeta1 (1 + mu) v0/(mu omega) to round-off for any mu, zeta1."""
    import scipy.linalg

    rng = np.random.default_rng(1)
    for mu, z1 in zip(rng.uniform(0.001, 0.5, 6), rng.uniform(0.02, 1.0, 6)):
        A = np.array([[0, 1, 0, 0], [-1 - mu, -2 * mu * z1, mu, 2 * mu * z1], [0, 0, 0, 1], [1, 2 * z1, -1, -2 * z1]])
        P = scipy.linalg.solve_continuous_lyapunov(A.T, -np.diag([0.5, 0.5, 0.0, 0.0]))
        y_star = -(P[2, 1] + P[2, 3]) / P[2, 2]
        assert abs(y_star - analytic.x20_opt_energy_integral(mu, z1, 1.0)) < 1e-9 * abs(y_star)


def test_fig3_case_ii_decays_at_the_slow_mode_rate():
    """Fig. 3 case II (mu = 0.01, zeta1 = 0.1 = sqrt(mu)): the text says the response with
    x20 = x20* decays at 0.05 omega_a (zeta1/2, the rate of Eq. 17). The exact modes of Eqs. 5-6
    decay at 0.0335 and 0.0665 (their mean is zeta1/2 to O(mu)); the printed x20* leaves a part of
    the slower one (Eq. 22's gap, test above), so the late rate is 0.0335, and `jaxdamper
    reproduce` fits 0.0333 to the simulation (its report). The rates are eigenvalues, exact to
    round-off; the assertion leaves 1e-3 for the 4-digit quotation."""
    lam = np.roots(analytic.char_poly_exact(0.01, 0.1))
    rates = sorted({round(-r, 12) for r in lam.real})
    assert abs(rates[0] - 0.0335) < 1e-3 and abs(rates[1] - 0.0665) < 1e-3
    assert rates[0] < 0.7 * 0.05
