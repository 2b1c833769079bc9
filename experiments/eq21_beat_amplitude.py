"""Eq. 21 against the exact optimum of the objective it is said to minimise, the beat amplitude.

    python experiments/eq21_beat_amplitude.py [--out experiments/results]

Eq. 16a writes the leading-order response of the tuned linear model (Eqs. 5-6, omega = omega1 =
1, zeta = 0, x1(0) = 0, v1(0) = v2(0) = v0 = 1, y(0) = y0) for zeta1 < sqrt(mu) as a beat,
A cos(nu t/2 - theta) e^{-zeta1 t/2} sin t, and Eq. 21 is the y0 that minimises its amplitude A.
In the full model x1 is a sum of two modes of nearly equal frequency, x1 = 2 Re(c1 e^{l1 t} +
c2 e^{l2 t}) (l1, l2 the eigenvalues with positive imaginary part); their beat has amplitude
|c1| + |c2| (the largest value of the envelope e^{-Re(l) t}|c1 e^{i Im(l1) t} + c2 e^{i Im(l2) t}|
when the decay rates are equal, which is the A of Eq. 16a at leading order: the slow flow's
|c1| + |c2| is sqrt(v0^2 + (mu y0 + zeta1 v0)^2/nu^2) exactly). The exact optimum is the y0 that
minimises |c1| + |c2|, from the exact eigenvectors (convex in y0; bounded Brent to 1e-12).

Both readings of Eq. 21 are compared with it: as printed, -(zeta1 + mu/2) v0/(mu omega_a), and
without the mu/2 term, -zeta1 v0/(mu omega_a), at zeta1/sqrt(mu) = 0.25, 0.5, 0.75, 0.9 and
mu = 0.04 ... 1.5625e-4, with the order of each relative gap in mu fitted over the four
smallest mu. Also the exact optimum of the slow-mode objective (`analytic.x20_cancel_slow_exact`)
for contrast, with both readings' gaps to it and their orders.

Eq. 22's domain (zeta1 = sqrt(mu)): in the paper's simplified model, Eq. 11 (the contact's
dashpot does not act back on the main mass: no 2 mu zeta1 s^3 term), zeta1 = sqrt(mu) is an
exact double root, all four roots have real part -zeta1/2, and the optimum is the y0 that
removes the secular t e^{st} term; it is computed as the mode cancellation of the numerical
eigenvectors (the two branches of the defective pair agree to 1e-7). In the full model the
optimum at zeta1 = sqrt(mu) is given per objective: slow mode, beat amplitude, integrated
energy. Writes eq21_beat_amplitude.json and prints the tables.
"""

import math

import numpy as np
from scipy.optimize import minimize_scalar

from jaxdamper import analytic
from _common import parser, save_json

RATIOS = (0.25, 0.5, 0.75, 0.9)
MUS = (0.04, 0.01, 0.0025, 6.25e-4, 1.5625e-4)


def beat_amplitude_coefficients(mu, zeta1, v0=1.0):
    """(alpha, beta), complex pairs: c_k = alpha_k + beta_k y0 for the two upper modes."""
    A = np.array([[0, 1, 0, 0], [-1 - mu, -2 * mu * zeta1, mu, 2 * mu * zeta1], [0, 0, 0, 1],
                  [1, 2 * zeta1, -1, -2 * zeta1]], dtype=float)
    lam, V = np.linalg.eig(A)
    W = np.linalg.inv(V)
    up = np.flatnonzero(lam.imag > 0)
    assert len(up) == 2
    z_a = np.array([0.0, v0, 0.0, v0])  # z0 = z_a + y0 z_b
    z_b = np.array([0.0, 0.0, 1.0, 0.0])
    alpha = np.array([V[0, k] * (W[k] @ z_a) for k in up])
    beta = np.array([V[0, k] * (W[k] @ z_b) for k in up])
    return alpha, beta


def beat_optimum_exact(mu, zeta1, v0=1.0):
    alpha, beta = beat_amplitude_coefficients(mu, zeta1, v0)
    f = lambda y: float(np.sum(np.abs(alpha + beta * y)))  # noqa: E731
    y_lead = -zeta1 * v0 / mu
    span = 2.0 * abs(y_lead) + 2.0 / math.sqrt(mu)
    res = minimize_scalar(f, bounds=(y_lead - span, y_lead + span), method="bounded",
                          options={"xatol": 1e-12 * (abs(y_lead) + 1), "maxiter": 2000})
    return float(res.x)


def simplified_double_root_optimum(mu, v0=1.0):
    """The y0 that cancels the leading (double-root) term of Eq. 11's model at zeta1 = sqrt(mu)."""
    z1 = math.sqrt(mu)
    A = np.array([[0, 1, 0, 0], [-1 - mu, 0, mu, 0], [0, 0, 0, 1], [1, 2 * z1, -1, -2 * z1]], dtype=float)
    lam, V = np.linalg.eig(A)
    W = np.linalg.inv(V)
    ys = []
    for k in np.flatnonzero(lam.imag > 0):
        a, b = (W[k][1] + W[k][3]) * v0, W[k][2]
        ys.append(-np.real(a * np.conj(b)) / abs(b) ** 2)
    return float(np.mean(ys)), float(abs(ys[0] - ys[1]) / abs(np.mean(ys))), float(np.max(-lam.real) - np.min(-lam.real))


def main(out):
    rows, orders = [], {}
    for r in RATIOS:
        gp, gl, sp, sl = [], [], [], []
        for mu in MUS:
            z1 = r * math.sqrt(mu)
            ref = beat_optimum_exact(mu, z1)
            printed = analytic.x20_opt_eq21(mu, z1, 1.0)
            lead = analytic.x20_opt_leading(mu, z1, 1.0)
            slow = analytic.x20_cancel_slow_exact(mu, z1)
            row = dict(ratio=r, mu=mu, zeta1=z1, exact_beat=ref, eq21_printed=printed, eq21_without=lead,
                       gap_printed=abs(printed - ref) / abs(ref), gap_without=abs(lead - ref) / abs(ref),
                       slow_mode_exact=slow, slow_gap_printed=abs(printed - slow) / abs(slow),
                       slow_gap_without=abs(lead - slow) / abs(slow))
            rows.append(row)
            gp.append(row["gap_printed"])
            gl.append(row["gap_without"])
            sp.append(row["slow_gap_printed"])
            sl.append(row["slow_gap_without"])
        lm = np.log(np.array(MUS[1:]))
        orders[str(r)] = dict(printed=float(np.polyfit(lm, np.log(gp[1:]), 1)[0]),
                              without=float(np.polyfit(lm, np.log(gl[1:]), 1)[0]),
                              slow_printed=float(np.polyfit(lm, np.log(sp[1:]), 1)[0]),
                              slow_without=float(np.polyfit(lm, np.log(sl[1:]), 1)[0]))
    eq22 = []
    for mu in MUS:
        y_s, spread, rate_spread = simplified_double_root_optimum(mu)
        z1 = math.sqrt(mu)
        eq22.append(dict(mu=mu, eq22=analytic.x20_opt_eq22(mu, 1.0), simplified=y_s, branch_spread=spread,
                         simplified_rate_spread=rate_spread,
                         gap_simplified=abs(analytic.x20_opt_eq22(mu, 1.0) - y_s) / abs(y_s),
                         full_slow_mode=analytic.x20_cancel_slow_exact(mu, z1), full_beat=beat_optimum_exact(mu, z1),
                         full_energy_integral=analytic.x20_opt_energy_integral(mu, z1, 1.0)))
    save_json(out, "eq21_beat_amplitude.json", {"rows": rows, "orders": orders, "eq22": eq22})
    print("zeta1/sqrt(mu)  mu         exact beat y0*   gap with mu/2   gap without   (slow-mode y0*)")
    for row in rows:
        print(f"{row['ratio']:5.2f}  {row['mu']:10.4g}  {row['exact_beat']:14.6f}  {row['gap_printed']:13.3e}  "
              f"{row['gap_without']:12.3e}   ({row['slow_mode_exact']:.4f})")
    for r, o in orders.items():
        print(f"ratio {r}: order in mu of the gap, with mu/2 {o['printed']:.2f}, without {o['without']:.2f}; "
              f"to the slow-mode optimum {o['slow_printed']:.2f} and {o['slow_without']:.2f}")
    print("Eq. 22 (zeta1 = sqrt(mu)): mu, Eq. 22, simplified model (gap), full model: slow mode, beat, energy integral")
    for e in eq22:
        print(f"{e['mu']:10.4g}  {e['eq22']:9.3f}  {e['simplified']:10.4f} ({e['gap_simplified']:.2e})  "
              f"{e['full_slow_mode']:9.3f}  {e['full_beat']:9.3f}  {e['full_energy_integral']:9.3f}")


if __name__ == "__main__":
    main(parser(__doc__, quick=False).parse_args().out)
