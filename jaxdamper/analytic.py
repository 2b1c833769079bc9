r"""The paper's closed forms, each citing its equation, and corrected forms beside them.

This module imports nothing from the simulator; the tests hold the two against each other.
Notation: $\mu = m/M$, $\zeta_1$ the contact damping ratio, $\omega_a$ the average frequency of the
tuned pair, $\beta = \zeta_1\sqrt{1+\mu}$, $\omega_n = \omega_1\sqrt{1+\mu}$.

Where the paper and the computation disagree (see the README's table):
- Eq. 11 is not the characteristic polynomial of Eqs. 5-6 with $\omega = \omega_1 = \omega_a$,
  $\zeta = 0$: it drops the term $2\mu\zeta_1\omega_a s^3$ (`char_poly_exact` keeps it).
- Eq. 13's real parts are $-\omega_a(\zeta_1 \pm \sqrt{\zeta_1^2-\mu})/2$; the text after Eq. 14
  says the real parts are "$\omega_a\zeta/2$" (sign and symbol misprinted).
- Eqs. 21-23 against the exact slow-mode optimum (`x20_cancel_slow_exact`, what the late-time
  energy is minimised by): Eq. 23 holds at second order (gap ~ mu); Eq. 21 as printed at
  ~mu^0.6 (its mu/2 term beats the leading-order -zeta1/mu, ~mu^0.5); Eq. 22 does *not* hold at
  its claimed order: at the double root the neglected O(mu) terms split the eigenvalue by a
  square root and the gap falls only like mu^0.2-0.3. `x20_opt_eq22_corrected` adds the
  mu^(1/4) term (coefficient fitted, ~1.0) and falls like mu^0.8. The O(1) jump between Eqs. 21
  and 22 at zeta1 = sqrt(mu) is the same singularity.
"""

from __future__ import annotations

import math

import numpy as np


# ----------------------------------------------------------------------------- Eqs. 11-13
def char_poly_eq11(mu, zeta1, omega_a=1.0):
    """Coefficients (highest power first) of d(s) as printed, Eq. 11:
    $(s^2+\\omega_a^2)(s^2+2\\zeta_1\\omega_a s+\\omega_a^2)+\\mu\\omega_a^2 s^2$."""
    w = omega_a
    return np.polymul([1, 0, w**2], [1, 2 * zeta1 * w, w**2]) + np.array([0, 0, mu * w**2, 0, 0])


def char_poly_exact(mu, zeta1, omega=1.0, omega1=1.0, zeta=0.0):
    """Characteristic polynomial of the linear system of Eqs. 5-6 (contact held, d = 0):
    $(s^2+2\\zeta\\omega s+\\omega^2)(s^2+2\\zeta_1\\omega_1 s+\\omega_1^2)+\\mu s^2(2\\zeta_1\\omega_1 s+\\omega_1^2)$."""
    p = np.polymul([1, 2 * zeta * omega, omega**2], [1, 2 * zeta1 * omega1, omega1**2])
    return p + mu * np.array([0, 2 * zeta1 * omega1, omega1**2, 0, 0])


def roots_eq13(mu, zeta1, omega_a=1.0):
    """The perturbation roots of Eq. 13, $\\omega_a(-(\\zeta_1 \\pm \\sqrt{\\zeta_1^2-\\mu})/2 \\pm j)$,
    sorted by (sign of imaginary part, |imaginary part|, real part)."""
    r = np.sqrt(complex(zeta1**2 - mu))
    out = [omega_a * (-(zeta1 + sg * r) / 2 + sj * 1j) for sg in (1, -1) for sj in (1, -1)]
    return _sort(np.array(out))


def roots_exact(mu, zeta1, omega=1.0, omega1=1.0, zeta=0.0):
    """Roots of `char_poly_exact`, sorted like `roots_eq13`."""
    return _sort(np.roots(char_poly_exact(mu, zeta1, omega, omega1, zeta)))


def _sort(r):
    return np.array(sorted(r, key=lambda z: (z.imag > 0, abs(z.imag), z.real)))


# ----------------------------------------------------------------------------- Eqs. 15-18
def response_eq15(t, mu, zeta1, v0, y0, omega_a=1.0):
    """Eq. 15-16 as printed, for $\\zeta_1 < \\sqrt\\mu$, $x_{10} = 0$, $\\dot x_{10} = v_0$."""
    nu = math.sqrt(mu - zeta1**2)
    A = math.sqrt((v0 / omega_a) ** 2 + (mu * y0 + (zeta1 + mu / 2) * v0 / omega_a) ** 2 / nu**2)
    theta = math.atan((mu * omega_a * y0 / v0 + zeta1 + mu / 2) / nu)
    t = np.asarray(t)
    return A * np.cos(0.5 * nu * omega_a * t - theta) * np.exp(-0.5 * zeta1 * omega_a * t) * np.sin(omega_a * t)


def envelope_amplitude_eq16a(mu, zeta1, v0, y0, omega_a=1.0):
    """The amplitude A of Eq. 16a (its derivative in y0 is the closed-form check of gradients)."""
    nu2 = mu - zeta1**2
    return math.sqrt((v0 / omega_a) ** 2 + (mu * y0 + (zeta1 + mu / 2) * v0 / omega_a) ** 2 / nu2)


def response_eq17(t, mu, v0, y0, omega_a=1.0):
    """Eq. 17 as printed ($\\zeta_1 = \\sqrt\\mu$)."""
    t = np.asarray(t)
    s = math.sqrt(mu)
    return ((v0 + s * v0 + mu * omega_a * y0) / 2 * t) * np.exp(-0.5 * s * omega_a * t) * np.sin(omega_a * t)


def response_eq18(t, mu, zeta1, v0, y0, omega_a=1.0):
    """Eq. 18 as printed ($\\zeta_1 > \\sqrt\\mu$)."""
    t = np.asarray(t)
    r = math.sqrt(zeta1**2 - mu)
    fast = (-mu * y0 + (-zeta1 + r) * v0 / omega_a) * np.exp(-(zeta1 + r) / 2 * omega_a * t)
    slow = (mu * y0 + (zeta1 + r) * v0 / omega_a) * np.exp(-(zeta1 - r) / 2 * omega_a * t)
    return (fast + slow) * np.sin(omega_a * t) / (2 * r)


def slow_flow_response(t, mu, zeta1, v0, y0, omega_a=1.0):
    """Leading-order (two-timing) solution of Eqs. 5-6, tuned, $\\zeta = 0$, $x_{10} = 0$,
    $\\dot x_{10} = v_0$, $y(0) = y_0$, $\\dot y(0) = 0$: $x_1 \\approx \\mathrm{Re}(a(t)e^{j\\omega_a t})$
    with $\\dot a = -j\\mu\\omega_a b/2$, $\\dot b = -j\\omega_a a/2 - \\zeta_1\\omega_a b$, $a(0) = -jv_0/\\omega_a$,
    $b(0) = y_0$. Its eigenvalues are exactly Eq. 13's real parts."""
    t = np.asarray(t, dtype=float)
    w = omega_a
    L = np.array([[0, -0.5j * mu * w], [-0.5j * w, -zeta1 * w]])
    lam, V = np.linalg.eig(L)
    c = np.linalg.solve(V, np.array([-1j * v0 / w, y0]))
    a = (V[0] * c) @ np.exp(np.outer(lam, t))
    return np.real(a * np.exp(1j * w * t))


# ----------------------------------------------------------------------------- Eqs. 21-23
def x20_opt_eq21(mu, zeta1, v0, omega_a=1.0):
    """Eq. 21 as printed ($\\zeta_1 < \\sqrt\\mu$): $-(\\zeta_1 + \\mu/2)\\dot x_{10}/(\\mu\\omega_a)$."""
    return -(zeta1 + mu / 2) * v0 / (mu * omega_a)


def x20_opt_eq22(mu, v0, omega_a=1.0):
    """Eq. 22 ($\\zeta_1 = \\sqrt\\mu$): $-\\dot x_{10}/(\\sqrt\\mu\\,\\omega_a)$."""
    return -v0 / (math.sqrt(mu) * omega_a)


def x20_opt_eq23(mu, zeta1, v0, omega_a=1.0):
    """Eq. 23 ($\\zeta_1 > \\sqrt\\mu$): $-(\\zeta_1 + \\sqrt{\\zeta_1^2-\\mu})\\dot x_{10}/(\\mu\\omega_a)$,
    which cancels the slowly decaying term of Eq. 18."""
    return -(zeta1 + math.sqrt(zeta1**2 - mu)) * v0 / (mu * omega_a)


def x20_opt_paper(mu, zeta1, v0, omega_a=1.0):
    """Eqs. 21-23 as printed, chosen by the case."""
    if math.isclose(zeta1, math.sqrt(mu), rel_tol=1e-12):
        return x20_opt_eq22(mu, v0, omega_a)
    if zeta1 < math.sqrt(mu):
        return x20_opt_eq21(mu, zeta1, v0, omega_a)
    return x20_opt_eq23(mu, zeta1, v0, omega_a)


def x20_opt_eq22_corrected(mu, v0, omega_a=1.0):
    r"""Eq. 22 with its next term, $-(1 + \mu^{1/4})\dot x_{10}/(\sqrt\mu\,\omega_a)$.

    At $\zeta_1 = \sqrt\mu$ the slow flow has a double eigenvalue; the neglected O(mu)
    terms split it by a square root, so the optimum moves by O(mu^(1/4)) relative and Eq. 22
    converges only like mu^(1/4) (measured 0.21-0.29). The coefficient 1 of the mu^(1/4) term is
    fitted to the exact slow-mode optimum (`x20_cancel_slow_exact`, 1.01 at mu = 6.25e-4), not
    derived; with it the gap falls like mu^0.8 (experiments/closed_form_optima.py)."""
    return -(1 + mu**0.25) * v0 / (math.sqrt(mu) * omega_a)


def x20_opt_energy_integral(mu, zeta1, v0, omega=1.0):
    r"""Exact minimiser of the integrated structural energy $\int_0^\infty E\,dt$ over $y_0$ for
    the tuned linear system ($\omega_1 = \omega$, $\zeta = 0$, $x_{10} = 0$, $\dot x_{10} =
    \dot x_{20} = v_0$): $y_0^* = -2\zeta_1(1+\mu)v_0/(\mu\omega)$, for every mu and zeta1 (not a
    perturbation result). Found by gradient descent on the `energy-integral` objective
    (experiments/closed_form_optima.py) and confirmed against the Lyapunov-equation value of the
    quadratic form to round-off (tests/test_analytic.py). Not one of the paper's forms: it is
    about twice Eq. 21 and differs from Eqs. 22-23, which minimise the late-time energy."""
    return -2 * zeta1 * (1 + mu) * v0 / (mu * omega)


def x20_opt_leading(mu, zeta1, v0, omega_a=1.0):
    """Leading-order optimum from `slow_flow_response`, continuous across the three cases:
    $-\\zeta_1 v_0/(\\mu\\omega_a)$ for $\\zeta_1 \\le \\sqrt\\mu$ (minimum envelope amplitude; at
    $\\zeta_1 = \\sqrt\\mu$ it is Eq. 22) and Eq. 23 above."""
    if zeta1 <= math.sqrt(mu):
        return -zeta1 * v0 / (mu * omega_a)
    return x20_opt_eq23(mu, zeta1, v0, omega_a)


def x20_cancel_slow_exact(mu, zeta1, v0=1.0, omega=1.0, omega1=1.0, zeta=0.0):
    """Exact reference for Eqs. 21-23 (not a closed form): the y0 that minimises the amplitude
    of the slowest-decaying eigenmode of the linear system of Eqs. 5-6 for x1(0) = 0,
    v1(0) = v2(0) = v0, from its numerical left eigenvectors. It is what the late-time energy
    (the `slow-mode` objective) is minimised by as the horizon grows."""
    w, w1 = omega, omega1
    A = np.array([
        [0, 1, 0, 0],
        [-(w**2) - mu * w1**2, -2 * zeta * w - 2 * mu * zeta1 * w1, mu * w1**2, 2 * mu * zeta1 * w1],
        [0, 0, 0, 1],
        [w1**2, 2 * zeta1 * w1, -(w1**2), -2 * zeta1 * w1],
    ])
    lam, V = np.linalg.eig(A)
    left = np.linalg.inv(V)[np.argmax(lam.real)]  # (x1, v1, x2, v2) weights of the slowest mode
    # x2(0) = x1(0) + y0 = y0, so the (complex) modal coefficient is c = a + b y0; a real y0
    # cannot zero it in general, and the late-time energy ~ |c|^2 is least at
    # y0 = -Re(a conj(b)) / |b|^2
    a, b = (left[1] + left[3]) * v0, left[2]
    return float(-np.real(a * np.conj(b)) / abs(b) ** 2)


# ----------------------------------------------------------------------------- Eqs. 3-4
def restitution_reset(v1, v2, mu, alpha):
    """Velocities after an instantaneous impact, Eq. 3 (momentum kept, Eq. 4 restitution)."""
    v1p = ((1 - mu * alpha) * v1 + mu * (1 + alpha) * v2) / (1 + mu)
    v2p = ((1 + alpha) * v1 + (mu - alpha) * v2) / (1 + mu)
    return v1p, v2p


# ----------------------------------------------------------------------------- Eqs. 24-27
def beta_of(zeta1, mu):
    """$\\beta = \\zeta_1\\sqrt{1+\\mu}$ (Section 3.2)."""
    return zeta1 * math.sqrt(1 + mu)


def omega_n_of(omega1, mu):
    """$\\omega_n = \\omega_1\\sqrt{1+\\mu}$."""
    return omega1 * math.sqrt(1 + mu)


def contact_duration_eq26(beta, omega_n=1.0):
    """Eq. 26: duration of a clamped Kelvin-Voigt contact, $2\\gamma/(\\omega_n\\sin\\gamma)$ with
    $\\gamma = \\arccos\\beta$ ($\\beta < 1$), $2\\gamma'/(\\omega_n\\sinh\\gamma')$, $\\gamma' = \\mathrm{arccosh}\\,\\beta$
    ($\\beta > 1$), $2/\\omega_n$ at $\\beta = 1$."""
    if beta < 1:
        g = math.acos(beta)
        return 2 * g / (omega_n * math.sin(g)) if g > 0 else 2 / omega_n
    if beta > 1:
        g = math.acosh(beta)
        return 2 * g / (omega_n * math.sinh(g))
    return 2 / omega_n


def restitution_eq27(beta):
    """Eq. 27: $\\alpha = e^{-2\\gamma/\\tan\\gamma}$ ($\\beta<1$), $e^{-2\\gamma'/\\tanh\\gamma'}$ ($\\beta>1$),
    $e^{-2}$ at $\\beta = 1$."""
    if beta < 1:
        g = math.acos(beta)
        return math.exp(-2 * g / math.tan(g)) if g > 0 else math.exp(-2)
    if beta > 1:
        g = math.acosh(beta)
        return math.exp(-2 * g / math.tanh(g))
    return math.exp(-2.0)


def dalpha_dbeta_eq27(beta, h=1e-6):
    """Derivative of Eq. 27 in closed form: with $\\gamma = \\arccos\\beta$,
    $d\\alpha/d\\beta = \\alpha\\cdot 2(\\cot\\gamma - \\gamma/\\sin^2\\gamma)/\\sin\\gamma$ (underdamped),
    and the hyperbolic analogue for $\\beta > 1$."""
    a = restitution_eq27(beta)
    if beta < 1:
        g = math.acos(beta)
        dln_dg = -2 * (1 / math.tan(g) - g / math.sin(g) ** 2)
        return a * dln_dg * (-1 / math.sin(g))
    if beta > 1:
        g = math.acosh(beta)
        dln_dg = -2 * (1 / math.tanh(g) - g / math.sinh(g) ** 2)
        return a * dln_dg * (1 / math.sinh(g))
    return -a * 4.0 / 3.0  # the limit of both forms at beta = 1: d ln(alpha)/d beta -> -4/3


def beta_from_restitution(alpha, tol=1e-14):
    """Inverse of Eq. 27 (alpha decreases monotonically in beta), by bisection on log(alpha)."""
    if not 0 < alpha < 1:
        raise ValueError(f"Argument `alpha` must be in (0, 1), but is {alpha}.")
    lo, hi = 0.0, 1.0
    while restitution_eq27(hi) > alpha:
        hi *= 2
    target = math.log(alpha)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if math.log(restitution_eq27(mid)) > target:
            lo = mid
        else:
            hi = mid
        if hi - lo < tol:
            break
    return 0.5 * (lo + hi)


def restitution_unclamped(beta):
    """Restitution of the unclamped Kelvin-Voigt contact, which ends at zero penetration
    ($\\omega_d\\tau = \\pi$): $e^{-\\pi\\beta/\\sqrt{1-\\beta^2}}$; 0 for $\\beta \\ge 1$ (the
    overdamped contact never returns to zero penetration)."""
    if beta >= 1:
        return 0.0
    return math.exp(-math.pi * beta / math.sqrt(1 - beta**2))


def contact_duration_unclamped(beta, omega_n=1.0):
    """Duration of the unclamped contact, $\\pi/(\\omega_n\\sqrt{1-\\beta^2})$; inf for $\\beta \\ge 1$."""
    if beta >= 1:
        return math.inf
    return math.pi / (omega_n * math.sqrt(1 - beta**2))
