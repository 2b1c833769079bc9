"""The forced response of an impact damper: frequency response, peak against clearance, design.

    python experiments/forced_response.py [--quick] [--out experiments/results]   # forced_response.{json,png}

Structure: the reference SDOF (M = 1 kg, omega = 2 pi rad/s, zeta = 0.01) under F = 0.2 N.
Damper: mu = 0.05, Kelvin-Voigt contact omega1 = 50 omega, zeta1 = 0.5.
1. The frequency response of the impact damper at d = 0.04 m over [0.8, 1.2] omega (all branches
   the seeds reach, stable and unstable, bifurcations), beside the bare structure and a tuned
   mass damper of the same mass (the exact H-infinity tuning for this damped primary, found by
   `jd.minimise_peak` on the linear limit; its curve is the closed form `analytic.tmd_frf`).
2. The peak over the band, normalised by F/k, against the clearance, with dP/dd from the
   implicit function theorem (arrows), the peak of the stable orbits only, the parts of the
   band with no periodic orbit found (`gaps`), and the bifurcations of each curve.
3. The clearance that minimises the peak (`jd.minimise_peak` over d from the best grid point).
"""

from __future__ import annotations

import math

import numpy as np

import jaxdamper as jd
from jaxdamper import analytic, plot
from _common import Stopwatch, parser, pyplot, save_figure, save_json

jd.configure_xla_cpu()  # the CLI's XLA:CPU settings, before the first computation (this times things)

W = 2 * math.pi
F = 0.2
MU = 0.05


def damper_scene(d, zeta1=0.5):
    return jd.Scene(jd.SDOF(M=1.0, omega=W, zeta=0.01),
                    jd.ImpactDamper(mu=MU, d=d, contact=jd.KelvinVoigt(50 * W, zeta1)),
                    jd.InitialState(), t1=1.0, forcing=jd.Harmonic(F=F, Omega=W))


def tmd_scene(f, zeta1):
    return jd.Scene(jd.SDOF(M=1.0, omega=W, zeta=0.01),
                    jd.ImpactDamper(mu=MU, d=0.0, contact=jd.KelvinVoigt(f * W, zeta1)),
                    jd.InitialState(), t1=1.0, forcing=jd.Harmonic(F=F, Omega=W))


def curve_dict(fr):
    out = fr.as_dict()
    out["Omega_over_omega"] = (np.asarray(fr.Omega) / W).tolist()
    out["amplitude_over_static"] = (np.asarray(fr.amplitude_x1) * W**2 / F).tolist()
    return out


def main(out, quick=False):
    band = (0.8 * W, 1.2 * W)
    n = 21 if quick else 41
    res = {"structure": "M = 1 kg, omega = 2 pi rad/s, zeta = 0.01, F = 0.2 N",
           "damper": "mu = 0.05, Kelvin-Voigt omega1 = 50 omega, zeta1 = 0.5", "band_over_omega": [0.8, 1.2]}
    total = Stopwatch()
    # the TMD of the same mass, H-infinity tuned for this damped primary
    f_dh, z_dh = analytic.den_hartog_tmd(MU)
    tmd = jd.minimise_peak(tmd_scene(f_dh, z_dh), {"omega1": f_dh * W, "zeta1": z_dh}, band,
                           bounds={"zeta1": (0.0, 1.0), "omega1": (0.0, None)}, n=31,
                           seeds=[np.zeros(4)], both_ends=False)
    f_t, z_t = tmd.optimum["omega1"] / W, tmd.optimum["zeta1"]
    res["tmd"] = {"f": f_t, "zeta1": z_t, "peak_over_static": tmd.value_end, "converged": tmd.converged,
                  "den_hartog_peak_over_static": tmd.value_start}
    print(f"TMD: f = {f_t:.6f}, zeta1 = {z_t:.6f}, peak {tmd.value_end:.4f} k/F "
          f"({total.seconds:.0f} s)", flush=True)
    # 1. the impact damper's frequency response at d = 0.04
    d0 = 0.04
    sw = Stopwatch()
    fr = jd.frequency_response(damper_scene(d0), np.linspace(*band, n), max_points=150)
    res["frf"] = {"d": d0, "seconds": sw.seconds, **curve_dict(fr)}
    print(f"FRF at d = {d0}: {len(fr.Omega)} points, {len(fr.branch_ends)} branches, "
          f"{res['frf']['seconds']:.0f} s", flush=True)
    # 2. peak against clearance
    ds = np.linspace(0.02, 0.32, 4 if quick else 11)
    rows = []
    for d in ds:
        sw = Stopwatch()
        try:
            sc = damper_scene(float(d))
            frd = jd.frequency_response(sc, np.linspace(*band, n), max_points=150)
            peaks, _ = jd.band_peaks(sc, band, ("d",), fr=frd)
            stable, _ = jd.band_peaks(sc, band, ("d",), fr=frd, stable_only=True)
        except Exception as err:  # noqa: BLE001 - recorded, not hidden
            rows.append({"d": float(d), "error": str(err).splitlines()[0]})
            print(f"d = {d:.4f}: {rows[-1]['error']}", flush=True)
            continue
        top = max(peaks, key=lambda p: p.value)
        top_s = max(stable, key=lambda p: p.value) if stable else None
        rows.append({"d": float(d), "gaps_over_omega": (np.asarray(frd.gaps()) / W).tolist(),
                     "stable_peak_over_static": None if top_s is None else top_s.value,
                     "stable_peak_Omega_over_omega": None if top_s is None else top_s.Omega / W,
                     "peak_over_static": top.value, "dpeak_dd": top.gradient["d"],
                     "Omega_over_omega": top.Omega / W, "impacts_per_period": top.steady.impacts_per_period,
                     "stable": top.steady.stable, "at_band_end": top.at_band_end,
                     "peaks": [{"Omega_over_omega": p.Omega / W, "value": p.value, "dvalue_dd": p.gradient["d"],
                                "stable": p.steady.stable} for p in peaks],
                     "bifurcations": [{"kind": b["kind"], "Omega_over_omega": b["Omega"] / W} for b in frd.bifurcations],
                     "seconds": sw.seconds})
        print(f"d = {d:.4f}: peak {top.value:.4f} k/F at {top.Omega / W:.4f} omega, dP/dd = {top.gradient['d']:.4g}; "
              f"stable peak {rows[-1]['stable_peak_over_static']}; gaps {rows[-1]['gaps_over_omega']} "
              f"({rows[-1]['seconds']:.0f} s)", flush=True)
    res["peak_vs_clearance"] = rows
    # 3. the clearance minimising the peak, from the best grid point
    ok = [r for r in rows if "peak_over_static" in r and not r["gaps_over_omega"]]  # a gap: the peak is undefined
    if ok and not quick:
        best = min(ok, key=lambda r: r["peak_over_static"])
        sw = Stopwatch()
        opt = jd.minimise_peak(damper_scene(best["d"]), {"d": best["d"]}, band, bounds={"d": (0.0, None)},
                               n=n, max_steps=8, max_points=150)
        res["optimum"] = {"d": opt.optimum["d"], "peak_over_static": opt.value_end, "start_d": best["d"],
                          "start_peak": opt.value_start, "converged": opt.converged, "reason": opt.reason,
                          "steps": opt.steps, "seconds": sw.seconds}
        print(f"optimum: d = {opt.optimum['d']:.5f}, peak {opt.value_end:.4f} k/F ({opt.reason})", flush=True)
    res["seconds"] = total.seconds
    save_json(out, "forced_response.json", res)
    figure(res, fr, out)


def figure(res, fr, out):
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6))
    ax = axes[0]
    grid = np.linspace(0.8, 1.2, 801) * W
    bare = F / np.abs(W**2 - grid**2 + 2j * 0.01 * W * grid)
    X1, _ = analytic.tmd_frf(1.0, W, 0.01, MU, res["tmd"]["f"] * W, res["tmd"]["zeta1"], F, grid)
    ax.plot(grid / W, bare * W**2 / F, color="0.6", lw=1.0, label="bare structure")
    ax.plot(grid / W, np.abs(X1) * W**2 / F, color="C2", lw=1.2, label="TMD, same mass (H-inf tuned)")
    Wn = dataclass_scaled(fr)
    plot.frf_figure(Wn, None, ax=ax, label=f"impact damper, d = {res['frf']['d']} m", normalise=False)
    for a, b in fr.gaps():
        ax.axvspan(a / W, b / W, color="0.9", zorder=0)
    ax.set_xlabel(r"$\Omega/\omega$ (grey: no periodic orbit found)")
    ax.set_ylabel(r"$\max|x_1|\,k/F$")
    ax.set_ylim(0, min(60, 1.15 * float(np.max(bare * W**2 / F))))
    ax.legend(fontsize=7)
    ax = axes[1]
    ok = [r for r in res["peak_vs_clearance"] if "peak_over_static" in r]
    d = np.array([r["d"] for r in ok])
    P = np.array([r["peak_over_static"] for r in ok])
    g = np.array([r["dpeak_dd"] for r in ok])
    ax.plot(d, P, "o-", color="C0", ms=4, label="peak over the band (all orbits)")
    Ps = np.array([np.nan if r.get("stable_peak_over_static") is None else r["stable_peak_over_static"] for r in ok])
    ax.plot(d, Ps, "s--", color="C1", ms=4, lw=0.8, label="peak of the stable orbits")
    gapped = [r["d"] for r in ok if r.get("gaps_over_omega")]
    if gapped:
        ax.plot(gapped, [P[list(d).index(g)] for g in gapped], "x", color="k", ms=7,
                label="band has gaps (no periodic orbit found)")
    span = 0.25 * (d.max() - d.min()) / max(len(d), 1)
    for di, Pi, gi in zip(d, P, g):
        ax.annotate("", xy=(di + span, Pi + gi * span), xytext=(di, Pi),
                    arrowprops=dict(arrowstyle="->", color="C3", lw=1.0))
    if "optimum" in res:
        ax.plot(res["optimum"]["d"], res["optimum"]["peak_over_static"], "*", color="C3", ms=12, label="minimax optimum")
    ax.axhline(res["tmd"]["peak_over_static"], color="C2", ls="--", lw=0.8, label="TMD of the same mass")
    ax.set_xlabel("clearance d (m)")
    ax.set_ylabel(r"peak $\max|x_1|\,k/F$")
    ax.set_title("arrows: dP/dd by the implicit function theorem", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, out, "forced_response.png", dpi=120)


def dataclass_scaled(fr):
    """The curve with Omega in units of omega and amplitudes in units of F/k (for the figure)."""
    import dataclasses

    bif = [dict(b, Omega=b["Omega"] / W, amplitude_x1=b["amplitude_x1"] * W**2 / F) for b in fr.bifurcations]
    return dataclasses.replace(fr, Omega=np.asarray(fr.Omega) / W, amplitude_x1=np.asarray(fr.amplitude_x1) * W**2 / F,
                               bifurcations=bif)


if __name__ == "__main__":
    a = parser(__doc__).parse_args()
    main(a.out, a.quick)
