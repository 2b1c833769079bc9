"""The main job: every figure and table of the paper that jaxdamper covers, recomputed, in one
folder with a `report.md` that puts the paper's values and the computed ones side by side.

    jaxdamper reproduce [--out DIR] [--quick] [--quiet]

Sections (each a function of `quick` returning a `Section`): the closed forms of Section 3.1
(Eqs. 13, 21-23) and their recovery by gradient descent; Fig. 3; Figs. 4-5 (restitution and
contact duration, Eqs. 26-27); Fig. 6 (the clearance) with the remedied clearance optimisation;
Section 4 (Eq. 36 against Table 1, Figs. 9-10); and the work-precision chart. `--quick` uses
smaller sweeps and shorter windows (under 5 minutes on 2 cores); the full run prints its time.
The experiments in `experiments/` go deeper into each study; this module is the summary that a
fresh install regenerates.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .. import analytic as an

W = 2 * math.pi


@dataclasses.dataclass
class Section:
    key: str
    title: str
    text: str
    rows: list  # (quantity, paper, computed, note)
    figure: str | None
    data: dict
    seconds: float = 0.0


def _plt():
    from ..plot import _plt as p

    return p()


def _f(x, fmt=".4g"):
    return format(float(x), fmt)


# ---------------------------------------------------------------- the reference scene
def reference(quick, out):
    """The reference scene on the exact route: trajectory, phase plane, energy account."""
    import jaxdamper as jd
    from .. import plot
    from .._trajectory import trajectory_summary

    scene = jd.io.reference_scene()
    (out / "reference_scene.json").write_text(json.dumps(jd.io.scene_to_dict(scene), indent=1))
    traj = jd.simulate(scene, jd.Exact(), n_save=4001)
    plot.trajectory_figure(traj, "reference scene, exact route", out / "trajectory.png")
    plot.energy_figure(traj, "reference scene: energy account", out / "energy.png")
    plot.phase_figure(traj, d=float(scene.damper.d), title="reference scene: phase plane of y", path=out / "phase.png")
    summary = trajectory_summary(traj, scene, "exact")
    brief = {k: summary[k] for k in ("method", "rms_x1", "energy", "impacts")}
    brief["n_impacts"] = len(summary["impacts"])
    (out / "summary.json").write_text(json.dumps(brief, indent=1))
    rows = [("impacts in 20 periods", "-", str(brief["n_impacts"]), "clamped: no; unclamped Kelvin-Voigt"),
            ("RMS of x1 over [0, t1] (m)", "-", f"{brief['rms_x1']:.6g}", "exact integral"),
            ("energy balance residual / E0", "-", f"{abs(brief['energy']['balance_residual']) / float(traj.energy.structural[0]):.1e}",
             "structural + kinetic + contact + dissipated - external work"),
            ("sqrt(E/E0) at t1", "-", f"{brief['energy']['sqrt_E_over_E0']:.4g}", "")]
    text = ("Issue 5's scene 1 (`reference_scene.json`): M = 1, omega = 2 pi, zeta = 0.01, mu = 0.05, "
            "omega1 = 50 omega, zeta1 = 0.1, d = 0.5 v0/omega, masses released together at v0 = 1. Figures: "
            "`trajectory.png`, `phase.png`, `energy.png`.")
    return Section("reference", "The reference scene", text, rows, "trajectory.png", brief)


# ---------------------------------------------------------------- Section 3.1: closed forms
def linear_scene(mu, zeta1, t1, x20=0.0):
    """Section 3.1's tuned linear model: d = 0, unclamped Kelvin-Voigt, omega = omega1 = 1,
    zeta = 0, released from x1 = 0 with v1 = v2 = v0 = 1 and the impact mass at x20."""
    import jaxdamper as jd

    return jd.Scene(jd.SDOF(1.0, 1.0, 0.0), jd.ImpactDamper(mu, 0.0, jd.KelvinVoigt(1.0, zeta1)),
                    jd.InitialState(0.0, 1.0, x20, 1.0), t1=t1)


def slow_rates(mu, zeta1):
    """Decay rates of the exact modes of Eqs. 5-6, slowest first (one per conjugate pair)."""
    lam = np.roots(an.char_poly_exact(mu, zeta1))
    return sorted({round(-r, 12) for r in lam.real})


def closed_forms(quick, out):
    import jaxdamper as jd

    rows, table = [], []
    for case, ratio in (("I", 0.5), ("II", 1.0), ("III", 3.0)):
        for mu in (0.04, 0.01, 0.0025):
            z1 = ratio * math.sqrt(mu)
            ref = an.x20_cancel_slow_exact(mu, z1)
            paper = an.x20_opt_paper(mu, z1, 1.0)
            table.append(dict(case=case, mu=mu, zeta1=z1, modal_optimum=ref, paper=paper, gap=(paper - ref) / ref))
    for case in ("I", "II", "III"):
        t = [r for r in table if r["case"] == case]
        order = float(np.polyfit(np.log([r["mu"] for r in t]), np.log([abs(r["gap"]) for r in t]), 1)[0])
        eq = {"I": "Eq. 21", "II": "Eq. 22", "III": "Eq. 23"}[case]
        rows.append((f"{eq} x20* (case {case}), gap to the exact slow-mode optimum at mu = 0.01",
                     "optimal (perturbation result)",
                     f"{100 * next(r['gap'] for r in t if r['mu'] == 0.01):+.1f}%, gap ~ mu^{order:.2f}",
                     "exact optimum: `analytic.x20_cancel_slow_exact`"))
    ii = [r for r in table if r["case"] == "II"]
    corr = [(an.x20_opt_eq22_corrected(r["mu"], 1.0) - r["modal_optimum"]) / r["modal_optimum"] for r in ii]
    rows.append(("Eq. 22 corrected, -(1 + mu^(1/4)) v0/(sqrt(mu) omega), gap at mu = 0.04, 0.01, 0.0025",
                 "-", ", ".join(f"{100 * g:+.2f}%" for g in corr), "this project's correction"))
    # gradient descent through the simulator recovers the exact optimum (case III, mu = 0.01)
    mu, z1 = 0.01, 0.3
    r = slow_rates(mu, z1)
    t1 = 2 * min(20.0 / (r[1] - r[0]), 9.0 / r[0])
    ref = an.x20_cancel_slow_exact(mu, z1)
    f = jd.objective_fn(linear_scene(mu, z1, t1), "slow-mode")
    res = jd.optimise(lambda p: jnp.log(f(p)), {"x20": 0.9 * ref}, max_steps=40)
    gd = res.optimum["x20"]
    rows.append(("x20* by L-BFGS on the late-time energy (mu = 0.01, zeta1 = 0.3)",
                 f"Eq. 23: {an.x20_opt_paper(mu, z1, 1.0):.5f}", f"{gd:.5f} (exact modal {ref:.5f}, "
                 f"gap {abs(gd - ref) / abs(ref):.1e})", f"{res.steps} steps, {res.reason}"))
    y_ei = an.x20_opt_energy_integral(mu, z1, 1.0)
    rows.append(("y0 minimising the integrated energy", "-", f"-2 zeta1 (1+mu) v0/(mu omega) = {y_ei:.4f}",
                 "exact for every mu, zeta1 (Lyapunov equation)"))
    text = ("Section 3.1's tuned linear model (d = 0, omega = omega1 = 1, v0 = 1). The printed optima are "
            "perturbation results; the exact optimum cancels the slowest exact mode of Eqs. 5-6. Eq. 22's gap "
            "does not shrink at a perturbation order; the corrected form restores it.")
    return Section("closed_forms", "Closed-form optima (Eqs. 13, 21-23)", text, rows, None,
                   {"table": table, "gd": {"x20": gd, "modal": ref, "steps": res.steps}})


def fig3(quick, out):
    import jaxdamper as jd

    mu, t1 = 0.01, (200.0 if quick else 300.0)
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8), sharey=True)
    rows, data = [], []
    for ax, (case, z1) in zip(axes, (("I", 0.05), ("II", 0.1), ("III", 0.3))):
        for x20, lab in ((0.0, "x20 = 0"), (an.x20_opt_paper(mu, z1, 1.0), "x20 = x20* (Eqs. 21-23)")):
            tr = jd.simulate(linear_scene(mu, z1, t1, x20), n_save=1501)
            t, ne = np.asarray(tr.ts), np.asarray(jd.normalised_energy(tr))
            late = t > t1 / 2
            rate = -np.polyfit(t[late], np.log(ne[late]), 1)[0]
            ax.semilogy(t, ne, lw=0.8, label=f"{lab}: rate {rate:.4f}")
            data.append(dict(case=case, zeta1=z1, x20=x20, final=float(ne[-1]), late_rate=float(rate)))
        ax.set_title(f"Fig. 3, case {case}: zeta1 = {z1}, mu = {mu}")
        ax.set_xlabel("omega t"), ax.legend(fontsize=7)
    axes[0].set_ylabel("sqrt(E/E0)")
    fig.tight_layout()
    fig.savefig(out / "fig3.png", dpi=110)
    plt.close(fig)
    by = {(d["case"], d["x20"] != 0.0): d for d in data}
    for case in ("I", "II", "III"):
        a, b = by[(case, False)], by[(case, True)]
        rows.append((f"case {case}: sqrt(E/E0) at omega t = {t1:.0f}, x20 = 0 vs x20*",
                     "x20* lower",
                     f"{a['final']:.3g} vs {b['final']:.3g}", ""))
    rows.append(("case II late decay rate of sqrt(E/E0) with x20*", "0.05 omega (zeta1/2)",
                 f"{by[('II', True)]['late_rate']:.4f} omega", "the slowest exact mode's rate is "
                 f"{slow_rates(mu, 0.1)[0]:.4f}"))
    z = 0.3
    rows.append(("case III late decay rate with x20 = 0", f"(zeta1 - sqrt(zeta1^2 - mu))/2 = "
                 f"{(z - math.sqrt(z * z - mu)) / 2:.5f}", f"{by[('III', False)]['late_rate']:.5f}",
                 f"exact slowest mode {slow_rates(mu, z)[0]:.5f}"))
    text = ("sqrt(E/E0) of the structure for x20 = 0 and the printed optimum, mu = 0.01, on the exact route; "
            "decay rates fitted over the second half of the window.")
    return Section("fig3", "Fig. 3: the impact mass's initial displacement", text, rows, "fig3.png", {"runs": data})


# ---------------------------------------------------------------- Figs. 4-5: restitution
def single_impact(beta, clamped, mu=0.05):
    """One impact at unit approach speed on the exact route (d = 1e-3, structure frequency 1e-5
    of the contact's, so that Eq. 24's neglect of the structure's spring costs O(1e-10)), for
    beta = zeta1 sqrt(1 + mu): (restitution, contact duration)."""
    import jaxdamper as jd

    zeta1 = beta / math.sqrt(1 + mu)
    law = jd.KelvinVoigt(1.0, zeta1)
    scene = jd.Scene(jd.SDOF(1.0, 1e-5, 0.0), jd.ImpactDamper(mu, 1e-3, jd.Clamped(law) if clamped else law),
                     jd.InitialState(0.0, 0.0, 5e-4, 1.0), t1=12.0)
    imp = jd.simulate(scene, jd.Exact(max_events=8), n_save=2).impacts.as_list()[0]
    return -imp["v_rel_after"] / imp["v_rel_before"], imp["t_end"] - imp["t_start"]


def figs4_5(quick, out):
    mu = 0.05
    wn = math.sqrt(1 + mu)
    betas = np.concatenate([np.linspace(0.05, 0.95, 7 if quick else 19), [1.0], np.linspace(1.1, 3.0, 6 if quick else 20)])
    rec = []
    for beta in map(float, betas):
        a, tau = single_impact(beta, True, mu)
        au = single_impact(beta, False, mu)[0] if beta < 0.99 else float("nan")
        rec.append(dict(beta=beta, alpha=a, alpha_eq27=an.restitution_eq27(beta), wn_tau=wn * tau,
                        wn_tau_eq26=wn * an.contact_duration_eq26(beta, wn), alpha_unclamped=au,
                        alpha_unclamped_closed=an.restitution_unclamped(beta)))
    ea = max(abs(r["alpha"] - r["alpha_eq27"]) for r in rec)
    et = max(abs(r["wn_tau"] - r["wn_tau_eq26"]) for r in rec)
    b1 = next(r for r in rec if r["beta"] == 1.0)
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    b = [r["beta"] for r in rec]
    ax[0].plot(b, [r["alpha_eq27"] for r in rec], "k-", label="Eq. 27")
    ax[0].plot(b, [r["alpha"] for r in rec], "o", ms=4, mfc="none", label="simulated, clamped")
    ax[0].plot(b, [r["alpha_unclamped"] for r in rec], "s", ms=3, label="simulated, unclamped")
    ax[0].set_xlabel("beta"), ax[0].set_ylabel("alpha"), ax[0].legend(), ax[0].set_title("Fig. 4")
    ax[1].plot(b, [r["wn_tau_eq26"] for r in rec], "k-", label="Eq. 26")
    ax[1].plot(b, [r["wn_tau"] for r in rec], "o", ms=4, mfc="none", label="simulated, clamped")
    ax[1].set_xlabel("beta"), ax[1].set_ylabel("omega_n tau"), ax[1].legend(), ax[1].set_title("Fig. 5")
    fig.tight_layout()
    fig.savefig(out / "figs4_5.png", dpi=110)
    plt.close(fig)
    rows = [("alpha at beta = 1", "e^-2 = 0.1353", _f(b1["alpha"], ".10f"), "clamped contact"),
            ("max |alpha_sim - Eq. 27| over beta in [0.05, 3]", "-", f"{ea:.1e}", f"{len(rec)} betas"),
            ("max |omega_n tau_sim - Eq. 26|", "-", f"{et:.1e}", "Eq. 26 read as 2 gamma / (omega_n sin gamma)"),
            ("restitution of the unclamped contact at beta = 0.5", "not discussed",
             f"{next(r['alpha_unclamped'] for r in rec if abs(r['beta'] - 0.5) < 0.08):.4f}",
             "exp(-pi beta/sqrt(1-beta^2)): ends at zero penetration, pulls near the end")]
    text = "One impact per beta on the exact route; the clamped Kelvin-Voigt law is the rule behind Eqs. 26-27."
    return Section("figs4_5", "Figs. 4-5: restitution and contact duration", text, rows, "figs4_5.png",
                   {"records": rec})


# ---------------------------------------------------------------- Fig. 6: the clearance
def clearance_scene(mu, d, periods=20.0, *, ratio=50.0, zeta1=0.1):
    """Fig. 6's kind of scene: M = 1, omega = 2 pi, zeta = 0.01, clamped Kelvin-Voigt
    omega1 = `ratio` omega (50), `zeta1` (0.1), both masses released together at v0 = 1. With
    mu = 0.05 and d = 0.5 v0/omega it is the reference scene with a clamped contact, the scene
    of the stability map (`ratio`, `zeta1` varied)."""
    import jaxdamper as jd

    law = jd.Clamped(jd.KelvinVoigt(ratio * W, zeta1))
    return jd.Scene(jd.SDOF(1.0, W, 0.01), jd.ImpactDamper(mu, d, law), jd.InitialState(0.0, 1.0, 0.0, 1.0),
                    t1=periods)


def fig6(quick, out):
    import optax

    import jaxdamper as jd
    from ..plot import clearance_figure

    route = jd.Exact(max_events=768)
    a0 = float(jd.simulate(clearance_scene(0.05, 1e3), route, n_save=2).rms_x1)
    n = 24 if quick else 200
    ratios = np.logspace(-1, math.log10(20.0), n)
    mus = (0.05,) if quick else (0.02, 0.05, 0.1)
    curves, rows = {}, []
    for mu in mus:
        f = jd.objective_fn(clearance_scene(mu, 0.1), "rms", route)
        v, g = jax.jit(jax.vmap(jax.value_and_grad(lambda d: f({"d": d}))))(jnp.asarray(ratios * a0))
        curves[mu] = (np.asarray(v) / a0, np.asarray(g))
        i = int(np.argmin(v))
        rows.append((f"least RMS/A0, mu = {mu}", "about 0.3 (70% reduction) over a wide range",
                     f"{float(v[i]) / a0:.3f} at d/A0 = {ratios[i]:.2f}",
                     f"{int(np.sum(np.asarray(v) / a0 < 0.5))} of {n} clearances below 0.5"))
    # the clearance optimum by gradient descent on the smoothed objective (the remedy for rough RMS)
    f20 = jd.objective_fn(clearance_scene(0.05, 0.1), "rms", route)
    smooth = jd.smoothed_objective(f20, {"d": 0.1}, order=8, relative=True)
    lr, steps = (0.1, 20) if quick else (0.05, 60)
    res = jd.optimise(smooth, {"d": 5.0 * a0}, optimiser=optax.adam(lr), bounds={"d": (0.0, None)}, max_steps=steps)
    marks = {"smoothed Adam": (res.optimum["d"] / a0, res.value_end / a0)}
    if not quick:  # the naive optimisation, for comparison (its own compilation: full run only)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", jd.RoughGradientWarning)
            naive = jd.optimise(f20, {"d": 5.0 * a0}, bounds={"d": (0.0, None)}, max_steps=30)
        rows.append(("clearance optimum from d/A0 = 5 (mu = 0.05), naive L-BFGS on the RMS", "-",
                     f"d/A0 = {naive.optimum['d'] / a0:.2f}, RMS/A0 {naive.value_end / a0:.3f}",
                     "flagged rough by `optimise`" if caught else "a local wiggle (not flagged at the start)"))
        marks["naive L-BFGS"] = (naive.optimum["d"] / a0, naive.value_end / a0)
    rows.append((f"clearance optimum from d/A0 = 5 (mu = 0.05), Adam (lr {lr}) on the 10% log-normally smoothed RMS",
                 "-", f"d/A0 = {res.optimum['d'] / a0:.2f}, smoothed RMS/A0 {res.value_end / a0:.3f}",
                 f"{res.steps} steps; `experiments/clearance.py`: 14.5-14.9 from three starts"))
    clearance_figure(ratios, curves, a0, path=out / "fig6.png", marks=marks)
    text = (f"RMS of x1 over 20 periods against d/A0 (A0 = {a0:.4f} m: the RMS without the damper), one vmap of "
            "value and gradient per mass ratio on the exact route; arrows are the AD gradient. The raw RMS is "
            "rough in d at this horizon, so the optimum is found on its smoothed version.")
    return Section("fig6", "Fig. 6: the clearance", text, rows, "fig6.png",
                   {"A0": a0, "d_over_A0": ratios.tolist(),
                    "rms_over_A0": {str(k): v[0].tolist() for k, v in curves.items()},
                    "smoothed_optimum_d_over_A0": res.optimum["d"] / a0})


# ---------------------------------------------------------------- Section 4: the beam
PAPER_EQ36 = dict(omega=[138.2, 876.5], decay=[4.465, 28.31], contact_decay=4752.0, contact_omega=3938.0)


def eq36_terms():
    """Eq. 36 term by term from Table 1, and the parameters that reproduce the printed numbers."""
    from .. import _beam as B

    beta = B.frequency_roots(2)
    w = np.asarray(B.natural_frequencies(beta, l=0.6, rho=2700.0, E=7e10, S=3.6e-4, I=2.7e-8))
    m, C, K = 2.1e-3, 20.0, 0.8e5
    w_in, xi = math.sqrt(K / m), C / (2 * math.sqrt(K * m))
    P = PAPER_EQ36
    return {
        "omega_table1": w.tolist(), "omega_paper": P["omega"],
        "I_that_gives_138.2": 2.7e-8 * (P["omega"][0] / w[0]) ** 2,
        "omega2_with_that_I": float(w[1] * P["omega"][0] / w[0]),
        "zeta_from_paper_decay": [P["decay"][i] / P["omega"][i] for i in range(2)],
        "contact_decay_table1": xi * w_in, "contact_omega_table1": w_in * math.sqrt(1 - xi**2),
        "C_I_that_gives_paper": 2 * m * P["contact_decay"],
        "K_I_that_gives_paper": m * (P["contact_decay"] ** 2 + P["contact_omega"] ** 2),
    }


def beam_scene(x0=0.59, d=1e-3, t1=0.2, modes="auto"):
    import jaxdamper as jd

    return jd.io.table1_scene(t1=t1, structure={"modes": modes}, damper={"x0": x0, "d": d})


def frf(x0, d, window, samples, P=0.05):
    """|FFT of the tip's impulse response| / P (m/N) of the Table 1 beam, and the frequencies
    (rad/s): the FRF of this nonlinear system at the impulse P (amplitude-dependent)."""
    import jaxdamper as jd

    ts = np.arange(samples) * (window / samples)
    tr = jd.simulate(beam_scene(x0=x0, d=d, t1=window), jd.Exact(max_events=2048), ts=jnp.asarray(ts))
    H = np.abs(np.fft.rfft(np.asarray(tr.tip))) * (window / samples) / P
    return np.fft.rfftfreq(samples, window / samples) * 2 * np.pi, H, int(tr.impacts.count)


def beam_section(quick, out):
    import jaxdamper as jd

    e = eq36_terms()
    rows = [("bare-beam frequencies (rad/s)", "138.2, 876.5",
             f"{e['omega_table1'][0]:.1f}, {e['omega_table1'][1]:.1f}",
             f"from Table 1; I = {e['I_that_gives_138.2']:.3g} (not 2.7e-8) gives 138.2 and "
             f"{e['omega2_with_that_I']:.1f}"),
            ("decay rates 4.465, 28.31 1/s as damping ratios", "-",
             f"{e['zeta_from_paper_decay'][0]:.4f}, {e['zeta_from_paper_decay'][1]:.4f}",
             "one modal damping ratio of both printed frequencies"),
            ("contact term", "e^-4752 t at 3938 rad/s",
             f"e^-{e['contact_decay_table1']:.0f} t at {e['contact_omega_table1']:.0f} rad/s",
             f"C_I = {e['C_I_that_gives_paper']:.2f}, K_I = {e['K_I_that_gives_paper']:.0f} reproduce the print")]
    t9 = 0.2
    route = jd.Exact(max_events=2048)
    with_d = jd.simulate(beam_scene(t1=t9), route, n_save=2001)
    bare = jd.simulate(beam_scene(t1=t9, d=10.0), route, n_save=2001)
    rows.append(("Fig. 9: tip RMS over 0.2 s, damper at 0.59 m / without", "numerical and experimental coincide",
                 f"{float(with_d.rms_tip) / float(bare.rms_tip):.3f} ({int(with_d.impacts.count)} contacts)",
                 f"{beam_scene().structure.modes} modes, P = 0.05 N s at the tip, d = 1 mm, zeta = 0.02 (assumed)"))
    window, samples = (0.5, 4096) if quick else (1.0, 8192)
    curves = {}
    for label, x0, d in (("without", 0.59, 10.0), ("x0 = 10 mm", 0.01, 1e-3), ("x0 = 300 mm", 0.3, 1e-3),
                         ("x0 = 590 mm", 0.59, 1e-3)):
        w, H, nc = frf(x0, d, window, samples)
        curves[label] = H
    peaks = {k: [float(H[(w > 0.7 * wk) & (w < 1.3 * wk)].max()) for wk in e["omega_table1"]] for k, H in curves.items()}
    for k in ("x0 = 10 mm", "x0 = 300 mm", "x0 = 590 mm"):
        red = [1 - peaks[k][i] / peaks["without"][i] for i in range(2)]
        rows.append((f"Fig. 10: FRF peak reduction, {k} (modes 1, 2)", "up to 70% (measured)",
                     f"{100 * red[0]:.0f}%, {100 * red[1]:.0f}%", f"impulse response over {window} s, FFT"))
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(13, 4.2))
    ax[0].plot(np.asarray(bare.ts), 1e3 * np.asarray(bare.tip), lw=0.6, color="0.6", label="without damper")
    ax[0].plot(np.asarray(with_d.ts), 1e3 * np.asarray(with_d.tip), lw=0.8, label="damper at x0 = 0.59 m")
    ax[0].set_xlabel("t (s)"), ax[0].set_ylabel("tip (mm)"), ax[0].legend(fontsize=8)
    ax[0].set_title("Fig. 9: tip response to a 0.05 N s tip impulse")
    from ..plot import frf_axes

    frf_axes(ax[1], w, curves, xmax=1.3 * e["omega_table1"][1])
    ax[1].set_title(f"Fig. 10: impulse-response FRF (P = 0.05 N s, {window} s)")
    fig.tight_layout()
    fig.savefig(out / "figs9_10.png", dpi=110)
    plt.close(fig)
    text = ("Table 1 beam, assumed modes chosen by the band (`modes: auto`), clamped Kelvin-Voigt contact "
            "(Table 1's contact damping ratio 0.77 makes the unclamped contact pull the mass back and stick). The "
            "paper gives neither the clearance nor the beam's damping: 1 mm and 0.02 are this project's choice. "
            "Fig. 11 (liquid in the clearance) is out of scope.")
    return Section("beam", "Section 4: the cantilever beam (Eq. 36, Figs. 9-10)", text, rows, "figs9_10.png",
                   {"eq36": e, "fig10_peaks": peaks})


# ---------------------------------------------------------------- work-precision
def work_precision(quick, out):
    from . import bench

    records, targets = bench.run(out, size="tiny" if quick else "quick", log=lambda *a: None)
    rows = []
    sp = targets.get("exact_vs_fastest_scipy_at_rms_err_1e-10")
    if sp:
        rows.append(("exact route vs the fastest scipy method at RMS error <= 1e-10 (scene 1)", "-",
                     f"{sp['speedup']:.1f}x ({sp['exact_ms']:.1f} ms vs {sp['scipy']} {sp['scipy_ms']:.1f} ms)",
                     "issue 5 target 100x"))
    for k in ("grad_exact_forward", "grad_exact_reverse"):
        if k in targets:
            rows.append((f"value_and_grad / forward, exact route ({k.split('_')[-1]} mode)", "-",
                         f"{targets[k]['ratio']:.1f}x", "target 4x"))
    text = ("Error against the exact route versus wall time per trajectory (after compilation), one line per "
            "method, on scene 1; `jaxdamper bench` runs the full benchmark (three scenes, every method and tolerance).")
    if not bench.have_scipy():
        text += (" **scipy is not installed, so the scipy baselines are left out of this chart** "
                 "(`pip install 'jaxdamper[baseline]'` adds them).")
    return Section("work_precision", "Speed against accuracy", text, rows, "work_precision.png",
                   {"targets": targets, "n_records": len(records)})


# ---------------------------------------------------------------- forced response
def forced_response(quick, out):
    """Beyond the paper: the reference damper under a harmonic load. A steady state by shooting,
    the frequency response by continuation against the bare structure and a tuned mass damper
    of the same mass, and a peak-minimising design (the TMD's exact H-infinity tuning)."""
    import numpy as np

    import jaxdamper as jd
    from .. import analytic, plot

    F = 0.2
    seed = {"x1": 0.0, "v1": 1.0, "x2": 0.0, "v2": 1.0}
    scene = jd.io.reference_scene(forcing={"kind": "harmonic", "F": F, "Omega": 4.5}, initial=seed)
    ss = jd.periodic(scene)
    band = (4.0, 5.2)
    fr = jd.frequency_response(scene, np.linspace(*band, 13 if quick else 49))
    static = F / W**2
    grid = np.linspace(*band, 400)
    bare = static / np.abs(1 - (grid / W) ** 2 + 2j * 0.01 * grid / W)
    mu = float(scene.damper.mu)
    f_dh, z_dh = analytic.den_hartog_tmd(mu)
    X1, _ = analytic.tmd_frf(1.0, W, 0.01, mu, f_dh * W, z_dh, F, grid)
    fig = plot.frf_figure(fr, scene)
    ax = fig.axes[0]
    ax.plot(grid, bare / static, color="0.6", lw=1.0, label="bare structure")
    ax.plot(grid, np.abs(X1) / static, color="C2", lw=1.0, label="TMD, same mass (Den Hartog)")
    ax.legend(fontsize=8)
    fig.savefig(out / "forced_response.png", dpi=120)
    _plt().close(fig)
    stable_peak = float(np.max(fr.amplitude_x1[fr.stable]) / static) if fr.stable.any() else float("nan")
    # a peak-minimising design with a closed form to hold it against: the same-mass TMD on an
    # undamped primary, tuned by the minimax of the frequency-response peak (frf-peak)
    tmd = jd.Scene(jd.SDOF(M=1.0, omega=W, zeta=0.0), jd.ImpactDamper(mu=mu, d=0.0, contact=jd.KelvinVoigt(f_dh * W, z_dh)),
                   jd.InitialState(), t1=1.0, forcing=jd.Harmonic(F=1.0, Omega=W))
    res = jd.minimise_peak(tmd, {"omega1": f_dh * W, "zeta1": z_dh}, (0.7 * W, 1.3 * W),
                           bounds={"zeta1": (0.0, 1.0), "omega1": (0.0, None)}, n=31, seeds=[np.zeros(4)],
                           both_ends=False)
    f_opt, z_opt, H_opt = analytic.hinf_tmd_optimum(mu)
    kinds = ", ".join(sorted({b["kind"] for b in fr.bifurcations})) or "none"
    rows = [
        ("steady state at Omega = 4.5 rad/s: impacts per period, stable", "-",
         f"{ss.impacts_per_period}, {ss.stable} (|multiplier| max {abs(ss.multipliers[0]):.3f})", "shooting, exact route"),
        ("  amplitude of x1 (m)", "-", _f(ss.amplitude_x1, ".6g"), f"bare structure: {_f(bare[np.argmin(abs(grid - 4.5))], '.6g')}"),
        (f"frequency response over [{band[0]}, {band[1]}] rad/s: points, branches", "-",
         f"{len(fr.Omega)}, {len(fr.branch_ends)}", f"bifurcations: {kinds}"),
        ("  largest stable amplitude k/F in the band", "-", _f(stable_peak), f"bare structure: {_f(np.max(bare) / static)}"),
        ("TMD minimax (frf-peak), undamped primary: peak k/F", "-", f"{res.value_end:.9g}",
         f"exact H-infinity (Nishihara-Asami): {H_opt:.9g}"),
        ("  f = omega1/omega, zeta1", "-", f"{res.optimum['omega1'] / W:.6f}, {res.optimum['zeta1']:.6f}",
         f"exact: {f_opt:.6f}, {z_opt:.6f}; Den Hartog: {f_dh:.6f}, {z_dh:.6f}"),
    ]
    text = ("Not in the paper: the reference damper (scene 1's structure and damper) under F = 0.2 N cos(Omega t), "
            "started rattling. Steady states by Newton on the stroboscopic map with the monodromy matrix from "
            "forward-mode differentiation of the exact route; the curve by pseudo-arclength continuation, stable "
            "parts solid and unstable dotted. Below the resonance two stable orbits coexist: the impact mass at "
            "rest in the clearance and the symmetric two-impact orbit. The design row minimises the peak of a "
            "tuned mass damper of the same mass by SQP on the epigraph problem, with gradients by the implicit "
            "function theorem. Figure: `forced_response.png`; the longer study is "
            "`python experiments/forced_response.py`.")
    data = {"steady": ss.as_dict(), "frf": fr.as_dict(),
            "tmd_minimax": {"optimum": res.optimum, "peak": res.value_end, "exact_peak": H_opt}}
    return Section("forced_response", "Forced response (beyond the paper)", text, rows, "forced_response.png", data)


SECTIONS = (reference, closed_forms, fig3, figs4_5, fig6, beam_section, forced_response, work_precision)


def markdown_table(rows):
    """Rows (quantity, paper, computed, note) as a markdown table (a `|` in a cell is escaped)."""
    esc = lambda x: str(x).replace("|", "\\|")  # noqa: E731
    lines = ["| quantity | paper | computed | note |", "|---|---|---|---|"]
    return "\n".join(lines + ["| " + " | ".join(esc(x) for x in r) + " |" for r in rows])


def report(sections, quick, seconds):
    lines = ["# jaxdamper: the paper, recomputed", "",
             f"Generated by `jaxdamper reproduce{' --quick' if quick else ''}` in {seconds:.0f} s "
             f"(jax {jax.__version__}, {jax.devices()[0].platform}). Paper: \"Inner mass impact damper for "
             "attenuating structure vibration\"; equation numbers are its own.", ""]
    for s in sections:
        lines += [f"## {s.title}", "", s.text, "", markdown_table(s.rows)]
        if s.figure:
            lines += ["", f"![{s.key}]({s.figure})"]
        lines += ["", f"*{s.seconds:.0f} s*", ""]
    return "\n".join(lines)


def run(out, quick=False, quiet=False, only=None):
    """Run every section (or those named in `only`), write figures, `results.json` and
    `report.md` into `out`; returns the sections."""
    from tqdm.auto import tqdm

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fns = [f for f in SECTIONS if only is None or f.__name__ in only]
    t0 = time.perf_counter()
    done = []
    bar = tqdm(fns, disable=quiet, file=sys.stderr, unit="section", desc="reproduce")
    for fn in bar:
        bar.set_postfix_str(fn.__name__)
        ts = time.perf_counter()
        s = fn(quick, out)
        s.seconds = time.perf_counter() - ts
        done.append(s)
    total = time.perf_counter() - t0
    (out / "results.json").write_text(json.dumps(
        {s.key: {"title": s.title, "rows": s.rows, "data": s.data, "seconds": s.seconds} for s in done}, indent=1,
        default=float))
    (out / "report.md").write_text(report(done, quick, total))
    return done, total
