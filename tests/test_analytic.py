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


def test_eq21_does_not_join_eq22_but_leading_form_does():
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
