"""Eqs. 21-23 against numerical optima: which objective they minimise, and at what order.

    python experiments/closed_form_optima.py [--out experiments/results] [--quick]

Linear tuned model of Section 3.1 (d = 0, unclamped Kelvin-Voigt, omega = omega1 = 1, zeta = 0,
x1 = 0, v1 = v2 = v0 = 1, y0 = x20). For zeta1/sqrt(mu) = 0.5, 1, 3 (the paper's cases I-III)
and mu = 0.04, 0.01, 0.0025 (and 6.25e-4 unless --quick):

- the exact modal optimum (`analytic.x20_cancel_slow_exact`: least amplitude of the slowest
  exact mode), which the late-time energy is minimised by as the horizon grows, and the closed
  forms as printed (Eqs. 21-23), the leading-order form and the corrected Eq. 22: relative gaps
  and their fitted order in mu;
- the `slow-mode` optimum by L-BFGS through the simulator (window [t1/2, t1] with
  t1/2 = min(20/separation, 9/sigma_slow): float64 resolves the late state only while it is
  above ~1e-16 of the initial one, so where the slowest and next modes decay at close rates
  (case I, and case II at small mu) the window cannot isolate the slow mode and the GD optimum
  keeps a bias, reported as `gd_vs_modal`);
- `energy-integral` optimum over [0, 10/sigma_slow] for comparison (a different objective);
- Fig. 3: sqrt(E/E0) for x20 = 0 and x20 = x20* (Eqs. 21-23) at mu = 0.01;
- joint (zeta1, x20) optimisation of the slow-mode objective, and what the pre-deflection costs.

Writes closed_form_optima.json and closed_form_optima.png.
"""

import math

import numpy as np

import jaxdamper as jd
from jaxdamper import analytic as an
from jaxdamper.paper.reproduce import linear_scene, slow_rates
from _common import parser, pyplot, save_figure, save_json


rates = slow_rates  # decay rates of the exact modes, slowest first (shared with `jaxdamper reproduce`)


def numeric_optimum(mu, z1, objective, t1, x0):
    f = jd.objective_fn(linear_scene(mu, z1, t1), objective)
    res = jd.optimise(lambda p: jnp_log(f(p)), {"x20": x0}, max_steps=40)
    return res.optimum["x20"], res.steps, res.reason


def jnp_log(x):
    import jax.numpy as jnp

    return jnp.log(x)


def order(mus, gaps):
    return float(np.polyfit(np.log(mus), np.log(np.abs(gaps)), 1)[0])


def main(out, quick):
    mus = [0.04, 0.01, 0.0025] + ([] if quick else [0.000625])
    cases = {"I": 0.5, "II": 1.0, "III": 3.0}
    table = []
    for case, ratio in cases.items():
        for mu in mus:
            z1 = ratio * math.sqrt(mu)
            r = rates(mu, z1)
            sep = r[1] - r[0]
            t1 = 2 * min(20.0 / sep, 9.0 / r[0])
            ref = an.x20_cancel_slow_exact(mu, z1)
            x_sm, steps, reason = numeric_optimum(mu, z1, "slow-mode", t1, 0.9 * ref)
            x_ei, _, _ = numeric_optimum(mu, z1, "energy-integral", 10.0 / r[0], 0.9 * ref)
            forms = {"paper": an.x20_opt_paper(mu, z1, 1.0), "leading": an.x20_opt_leading(mu, z1, 1.0)}
            if case == "II":
                forms["eq22_corrected"] = an.x20_opt_eq22_corrected(mu, 1.0)
            table.append(dict(case=case, mu=mu, zeta1=z1, rates=r[:2], t1=t1, modal_optimum=ref,
                              slow_mode_optimum=x_sm, slow_mode_steps=steps, energy_integral_optimum=x_ei,
                              closed_forms=forms,
                              gap_to_modal={k: (v - ref) / ref for k, v in forms.items()},
                              gd_vs_modal=(x_sm - ref) / ref, energy_integral_vs_modal=(x_ei - ref) / ref,
                              energy_integral_exact=an.x20_opt_energy_integral(mu, z1, 1.0)))
            print(f"case {case} mu={mu}: modal {ref:.6f}, GD slow-mode {x_sm:.6f} ({(x_sm - ref) / ref:+.1e}), "
                  f"GD energy-integral {x_ei:.6f}; " + ", ".join(f"{k} {(v - ref) / ref:+.2e}" for k, v in forms.items()))
    orders = {}
    for case in cases:
        rows = [t for t in table if t["case"] == case]
        for k in rows[0]["gap_to_modal"]:
            orders[f"{case} {k}"] = order([t["mu"] for t in rows], [t["gap_to_modal"][k] for t in rows])
    print("orders of the gap in mu:", {k: round(v, 2) for k, v in orders.items()})

    # Fig. 3 and the joint optimisation at mu = 0.01
    plt = pyplot()
    mu = 0.01
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.8))
    fig3 = []
    for ax, (case, z1) in zip(axes, (("I", 0.05), ("II", 0.1), ("III", 0.3))):
        for x20, lab in ((0.0, "x20 = 0"), (an.x20_opt_paper(mu, z1, 1.0), "x20 = x20* (paper)")):
            tr = jd.simulate(linear_scene(mu, z1, 300.0, x20), n_save=1501)
            ne = np.asarray(jd.normalised_energy(tr))
            ax.semilogy(np.asarray(tr.ts), ne, lw=0.8, label=lab)
            fig3.append(dict(case=case, zeta1=z1, x20=x20, final_sqrt_E=float(ne[-1])))
        ax.set_title(f"Fig. 3, case {case}: zeta1 = {z1}")
        ax.set_xlabel("omega t")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("sqrt(E/E0)")
    joint = []
    for z1 in (0.1, 0.2, 0.3, 0.5, 1.0):
        ref = an.x20_cancel_slow_exact(mu, z1)
        stored = 0.5 * mu * 1.0 * ref**2  # contact spring k1 y0^2 / 2 = m omega1^2 y0^2 / 2
        joint.append(dict(zeta1=z1, x20=ref, slow_rate=rates(mu, z1)[0] if z1 > 0.1 else None,
                          stored_over_E0=stored / 0.5))
    # gradient descent on both: the slow rate after cancelling falls as zeta1 grows, so the
    # slow-mode objective keeps pushing zeta1 up to its bound
    f = jd.objective_fn(linear_scene(mu, 0.3, 200.0), "slow-mode")
    res = jd.optimise(lambda p: jnp_log(f(p)), {"zeta1": 0.3, "x20": an.x20_cancel_slow_exact(mu, 0.3)},
                      bounds={"zeta1": (0.0, 2.0)}, max_steps=60)
    axes[3].plot([j["zeta1"] for j in joint], [j["stored_over_E0"] for j in joint], "o-")
    axes[3].set_xlabel("zeta1"), axes[3].set_ylabel("pre-deflection energy / E0")
    axes[3].set_title("cost of the optimal pre-deflection")
    fig.tight_layout()
    save_figure(fig, out, "closed_form_optima.png", dpi=110)
    print("joint optimum (zeta1 in (0, 2)):", res.optimum, res.reason)
    print("pre-deflection energy / E0 at the modal optimum:", {j["zeta1"]: round(j["stored_over_E0"], 2) for j in joint})
    save_json(out, "closed_form_optima.json",
              {"table": table, "orders": orders, "fig3": fig3, "joint_optimum": res.optimum,
               "joint_reason": res.reason, "pre_deflection": joint})


if __name__ == "__main__":
    a = parser(__doc__).parse_args()
    main(a.out, a.quick)
