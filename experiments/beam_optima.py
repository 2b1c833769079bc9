"""The SDOF optima carried onto beam modes, and where the mapping breaks.

    python experiments/beam_optima.py [--out experiments/results]

For a target mode k the damper at x0 sees the effective mass ratio mu_eff = m psi_k(x0)^2 / M_k
(`jd.effective_sdof`). On the Table 1 beam (no structural damping, so the integrated energy
converges through the damper alone), with the contact tuned to the target mode
(omega1 = omega_k, d = 0: the linear model of Section 3.1) and the beam started in that mode
alone (qdot_k(0) such that the beam's velocity at x0 is v0 = 1 mm/s; the problem is linear),
the impact mass moving with the beam and displaced by y0, over a horizon of 30 e-folds of the
slowest tuned mode's energy, gradient descent (L-BFGS) on
the integrated structural energy over y0 is compared with the exact SDOF optimum
y0* = -2 zeta1 (1 + mu) v0 / (mu omega) (`analytic.x20_opt_energy_integral`) at mu = mu_eff:

- mode 1 at x0 = 0.59 m, one mode kept (the mapping is exact) and four modes;
- mode 2 at x0 = 0.59 m, four modes (mode 1 lies below the tuned contact);
- mode 2 with the damper approaching mode 2's node (x/l = 0.7834): mu_eff -> 0.

Writes beam_optima.json and beam_optima.png.
"""

import numpy as np

import jaxdamper as jd
from jaxdamper import analytic
from _common import load_json, parser, pyplot, save_figure, save_json

GEO = dict(l=0.6, rho=2700.0, E=7e10, S=3.6e-4, I=2.7e-8)
M_IMPACT = 2.1e-3


def case(mode, x0, zeta1, modes, horizon_decays=30.0):
    beta = jd.beam.frequency_roots(max(modes, mode))
    w = np.asarray(jd.beam.natural_frequencies(beta, *GEO.values()))
    psi0 = float(jd.beam.mode_shape(beta[mode - 1], x0 / GEO["l"]))
    Mk = GEO["rho"] * GEO["S"] * GEO["l"]
    mu = M_IMPACT * psi0**2 / Mk
    v0 = 1e-3
    qdot = np.zeros(mode)
    qdot[mode - 1] = v0 / psi0
    # slowest decay rate of the tuned pair (Eq. 13): omega (zeta1 - sqrt(zeta1^2 - mu)) / 2
    rate = 0.5 * w[mode - 1] * (zeta1 - np.sqrt(max(zeta1**2 - mu, 0.0)))
    t1 = horizon_decays / (2 * rate)
    law = jd.KelvinVoigt(w[mode - 1], zeta1)
    sc = jd.Scene(jd.CantileverBeam(**GEO, zeta=0.0, modes=modes), jd.BeamDamper(M_IMPACT, x0, 0.0, law),
                  jd.BeamInitial(v2=v0, qdot0=qdot), t1=t1)
    f = jd.objective_fn(sc, "energy-integral")
    ref = analytic.x20_opt_energy_integral(mu, zeta1, v0, w[mode - 1])
    res = jd.optimise(f, {"y0": 0.8 * ref}, max_steps=40)
    return dict(mode=mode, x0=x0, zeta1=zeta1, modes=modes, mu_eff=mu, t1=t1, y0_sdof=ref,
                y0_beam=res.optimum["y0"], rel_gap=abs(res.optimum["y0"] - ref) / abs(ref),
                objective=res.value_end, objective_at_sdof=float(f({"y0": ref})), steps=res.steps,
                reason=res.reason)


def main(out):
    recs = []
    node = 0.7834 * GEO["l"]
    todo = [(1, 0.59, z, n) for z in (0.05, 0.117, 0.3) for n in (1, 4)]
    todo += [(2, 0.59, z, 4) for z in (0.05, 0.3)]
    todo += [(2, x0, 0.1, 4) for x0 in (0.55, 0.52, 0.50, 0.49, 0.48)]
    for args in todo:
        recs.append(case(*args))
        r = recs[-1]
        print(f"mode {r['mode']} x0 = {r['x0']:.3f} (node {node:.3f}) zeta1 = {r['zeta1']:.3f} {r['modes']} modes: "
              f"mu_eff = {r['mu_eff']:.4g}, y0 beam {r['y0_beam']:.5g} vs SDOF {r['y0_sdof']:.5g} "
              f"(gap {r['rel_gap']:.2e}; objective {r['objective']:.5g} vs {r['objective_at_sdof']:.5g} at the SDOF y0)",
              flush=True)
    save_json(out, "beam_optima.json", recs)
    plot(recs, node, out)


def plot(recs, node, out):
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    m1 = [r for r in recs if r["mode"] == 1]
    for modes, mk in ((1, "o"), (4, "s")):
        rr = [r for r in m1 if r["modes"] == modes]
        ax[0].semilogy([r["zeta1"] for r in rr], [max(r["rel_gap"], 1e-16) for r in rr], mk + "-",
                       label=f"mode 1, {modes} mode(s) kept")
    rr = [r for r in recs if r["mode"] == 2 and r["x0"] == 0.59]
    ax[0].semilogy([r["zeta1"] for r in rr], [r["rel_gap"] for r in rr], "^-", label="mode 2, 4 modes")
    ax[0].set_xlabel("zeta1"), ax[0].set_ylabel("|y0 beam - y0 SDOF| / |y0 SDOF|"), ax[0].legend(fontsize=8)
    ax[0].set_title("optimal y0 on the beam vs the mapped SDOF optimum")
    rn = [r for r in recs if r["mode"] == 2 and r["zeta1"] == 0.1]
    ax[1].loglog([r["x0"] - node for r in rn], [r["rel_gap"] for r in rn], "o-", label="gap")
    ax[1].loglog([r["x0"] - node for r in rn], [r["mu_eff"] for r in rn], "s--", label="mu_eff (mode 2)")
    ax[1].set_xlabel("x0 - (mode 2's node) (m)"), ax[1].legend(fontsize=8)
    ax[1].set_title("mode 2 near its node (zeta1 = 0.1)")
    fig.tight_layout()
    save_figure(fig, out, "beam_optima.png", dpi=110)


if __name__ == "__main__":
    a = parser(__doc__, quick=False, plot_only=True).parse_args()
    if a.plot_only:
        plot(load_json(a.out, "beam_optima.json"), 0.7834 * GEO["l"], a.out)
    else:
        main(a.out)
