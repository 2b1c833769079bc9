"""Section 4: the cantilever with an inner impact damper (Table 1), Eq. 36, Figs. 9-10.

    python experiments/beam.py [--out experiments/results] [--quick]

Scene: Table 1 (l = 0.6 m, rho = 2700, E = 7e10, S = 3.6e-4, I = 2.7e-8; m = 2.1 g,
C_I = 20 N s/m, K_I = 0.8e5 N/m, clamped Kelvin-Voigt: the contact never pulls), clearance
1 mm and modal damping 0.02 (the paper gives neither), an impulse P = 0.05 N s at the tip, the
impact mass at rest in the middle of its clearance (`jd.io.TABLE1_SCENE`).

1. Eq. 36 term by term: the bare beam's frequencies and decay rates and the contact term from
   Table 1, against the printed numbers; the parameters that do reproduce the printed numbers.
2. Modal truncation: tip RMS over 5 ms and 50 ms against the number of modes (1-8).
3. Fig. 9: tip displacement with the damper at x0 = 0.59 m and without it.
4. Fig. 10: FRF of the tip displacement by impulse response and FFT (amplitude-dependent for
   this nonlinear system: stated at P = 0.05 N s), without the damper and with it at
   x0 = 10, 300, 590 mm; the peak reduction at the first two modes.
5. Damper position: tip RMS over 0.2 s against x0 (one vmap of value and forward-mode
   derivative) on 4 modes.

Writes beam.json and beam.png.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np

import jaxdamper as jd
from _common import Stopwatch, parser, pyplot, save_figure, save_json

jd.configure_xla_cpu()  # the CLI's XLA:CPU settings, before the first computation (this times things)

T1 = dict(l=0.6, rho=2700.0, E=7e10, S=3.6e-4, I=2.7e-8)
PAPER = dict(omega=[138.2, 876.5], decay=[4.465, 28.31], contact_decay=4752.0, contact_omega=3938.0)


def scene(x0=0.59, d=1e-3, t1=0.2, modes="auto"):
    return jd.io.table1_scene(t1=t1, structure={"modes": modes}, damper={"x0": x0, "d": d})


def eq36_terms():
    beta = jd.beam.frequency_roots(2)
    w = np.asarray(jd.beam.natural_frequencies(beta, **{k: T1[k] for k in ("l", "rho", "E", "S", "I")}))
    m, C, K = 2.1e-3, 20.0, 0.8e5
    w_in, xi = math.sqrt(K / m), C / (2 * math.sqrt(K * m))
    out = {
        "omega_table1": w.tolist(), "omega_paper": PAPER["omega"],
        "I_that_gives_138.2": T1["I"] * (PAPER["omega"][0] / w[0]) ** 2,
        "omega2_with_that_I": float(w[1] * PAPER["omega"][0] / w[0]),
        "mode_ratio_exact": float((beta[1] / beta[0]) ** 2), "mode_ratio_paper": PAPER["omega"][1] / PAPER["omega"][0],
        "zeta_from_paper_decay": [PAPER["decay"][i] / PAPER["omega"][i] for i in range(2)],
        "contact_decay_table1": xi * w_in, "contact_omega_table1": w_in * math.sqrt(1 - xi**2),
        "contact_decay_paper": PAPER["contact_decay"], "contact_omega_paper": PAPER["contact_omega"],
        "C_I_that_gives_paper": 2 * m * PAPER["contact_decay"],
        "K_I_that_gives_paper": m * (PAPER["contact_decay"] ** 2 + PAPER["contact_omega"] ** 2),
        "xi_contact": xi,
    }
    return out


def main(out, quick):
    res = {"eq36": eq36_terms()}
    e = res["eq36"]
    print(f"Eq. 36: Table 1 gives omega = {e['omega_table1'][0]:.1f}, {e['omega_table1'][1]:.1f} rad/s "
          f"(paper 138.2, 876.5); I = {e['I_that_gives_138.2']:.4g} m^4 gives 138.2 and then "
          f"{e['omega2_with_that_I']:.1f} (the exact ratio {e['mode_ratio_exact']:.4f} vs the paper's "
          f"{e['mode_ratio_paper']:.4f})")
    print(f"        decay rates are zeta = {e['zeta_from_paper_decay'][0]:.5f}, {e['zeta_from_paper_decay'][1]:.5f} "
          "of the printed frequencies (one modal damping ratio for both)")
    print(f"        contact term: Table 1 gives e^-{e['contact_decay_table1']:.1f} t at {e['contact_omega_table1']:.1f} "
          f"rad/s (paper 4752, 3938): C_I = {e['C_I_that_gives_paper']:.3f}, K_I = {e['K_I_that_gives_paper']:.5g} "
          "reproduce the print")

    # 2. modal truncation
    conv = []
    for n in range(1, 9 if not quick else 7):
        rec = {"modes": n}
        for t1 in (0.005, 0.05):
            tr = jd.simulate(scene(t1=t1, modes=n), n_save=2)
            rec[f"rms_tip_{t1}"] = float(tr.rms_tip)
            rec[f"contacts_{t1}"] = int(tr.impacts.count)
        conv.append(rec)
        print(f"{n} modes: tip RMS 5 ms {rec['rms_tip_0.005']:.6e}, 50 ms {rec['rms_tip_0.05']:.6e} "
              f"({rec['contacts_0.05']} contacts)")
    res["convergence"] = conv
    auto = scene().structure.modes
    res["auto_modes"] = auto

    # 3. Fig. 9
    route = jd.Exact(max_events=2048)
    t_fig9 = 0.2
    with_d = jd.simulate(scene(t1=t_fig9), route, n_save=2001)
    bare = jd.simulate(scene(t1=t_fig9, d=10.0), route, n_save=2001)
    res["fig9"] = {"rms_tip_with": float(with_d.rms_tip), "rms_tip_without": float(bare.rms_tip),
                   "contacts": int(with_d.impacts.count),
                   "energy_residual": float(jnp.max(jnp.abs(with_d.energy.residual())))}
    print(f"Fig. 9: tip RMS over {t_fig9} s {res['fig9']['rms_tip_with']:.4e} with the damper, "
          f"{res['fig9']['rms_tip_without']:.4e} without ({res['fig9']['contacts']} contacts)")

    # 4. Fig. 10: impulse response FFT
    T_frf, n_frf = (0.5, 4096) if quick else (1.0, 8192)
    ts = np.arange(n_frf) * (T_frf / n_frf)
    frf = {}
    freqs = np.fft.rfftfreq(n_frf, T_frf / n_frf) * 2 * np.pi
    for label, x0, d in (("without", 0.59, 10.0), ("x0=10mm", 0.01, 1e-3), ("x0=300mm", 0.3, 1e-3),
                         ("x0=590mm", 0.59, 1e-3)):
        sw = Stopwatch()
        tr = jd.simulate(scene(x0=x0, d=d, t1=T_frf), route, ts=jnp.asarray(ts))
        H = np.abs(np.fft.rfft(np.asarray(tr.tip))) * (T_frf / n_frf) / 0.05  # m per N
        frf[label] = H
        print(f"FRF {label}: {int(tr.impacts.count)} contacts, {sw.seconds:.1f} s")
    w_tab = e["omega_table1"]
    peaks = {}
    for label, H in frf.items():
        peaks[label] = []
        for wk in w_tab:
            band = (freqs > 0.7 * wk) & (freqs < 1.3 * wk)
            peaks[label].append(float(H[band].max()))
    red = {k: [1 - v[i] / peaks["without"][i] for i in range(2)] for k, v in peaks.items() if k != "without"}
    res["fig10"] = {"P": 0.05, "window_s": T_frf, "samples": n_frf, "peaks": peaks, "peak_reduction": red}
    for k, v in red.items():
        print(f"Fig. 10 {k}: peak reduction mode 1 {100 * v[0]:.0f}%, mode 2 {100 * v[1]:.0f}% (paper: up to 70%)")

    # 5. damper position: value and gradient of the tip RMS in one vmap
    xs = np.linspace(0.05, 0.6, 12 if quick else 40)
    base = scene(t1=0.2)
    f = jd.objective_fn(base, "rms-tip", jd.Exact(max_events=256))
    # one parameter: forward mode (reverse mode over 40 trajectories would store every event)
    vg = jax.jit(jax.vmap(lambda x: jax.jvp(lambda x: f({"x0": x}), (x,), (jnp.ones(()),))))
    v, g = vg(jnp.asarray(xs))
    res["position"] = {"x0": xs.tolist(), "rms_tip": np.asarray(v).tolist(), "drms_dx0": np.asarray(g).tolist(),
                       "rms_tip_bare": float(bare.rms_tip)}
    i = int(np.argmin(v))
    print(f"position: best x0 = {xs[i]:.3f} m (tip RMS {float(v[i]):.4e}, bare {float(bare.rms_tip):.4e})")

    plt = pyplot()
    fig, ax = plt.subplots(2, 2, figsize=(13, 8))
    ax[0, 0].plot(np.asarray(bare.ts), 1e3 * np.asarray(bare.tip), lw=0.6, color="0.6", label="without damper")
    ax[0, 0].plot(np.asarray(with_d.ts), 1e3 * np.asarray(with_d.tip), lw=0.8, label="damper at x0 = 0.59 m")
    ax[0, 0].set_xlabel("t (s)"), ax[0, 0].set_ylabel("tip (mm)"), ax[0, 0].legend(fontsize=8)
    ax[0, 0].set_title(f"Fig. 9: tip response to a {0.05} N s tip impulse ({auto} modes)")
    for label, H in frf.items():
        ax[0, 1].semilogy(freqs / (2 * np.pi), H, lw=0.8, label=label)
    ax[0, 1].set_xlim(0, 1.3 * w_tab[1] / (2 * np.pi)), ax[0, 1].set_ylim(1e-7, None)
    ax[0, 1].set_xlabel("f (Hz)"), ax[0, 1].set_ylabel("|tip / P| (m/N)"), ax[0, 1].legend(fontsize=8)
    ax[0, 1].set_title("Fig. 10: impulse-response FRF (P = 0.05 N s)")
    n = [c["modes"] for c in conv]
    r5, r50 = (np.array([c[f"rms_tip_{t}"] for c in conv]) for t in (0.005, 0.05))
    ax[1, 0].semilogy(n[:-1], np.abs(r5[:-1] - r5[-1]) / r5[-1], "o-", label="5 ms")
    ax[1, 0].semilogy(n[:-1], np.abs(r50[:-1] - r50[-1]) / r50[-1], "s-", label="50 ms")
    ax[1, 0].axvline(auto, color="0.6", ls=":", label="auto")
    ax[1, 0].set_xlabel("modes"), ax[1, 0].set_ylabel(f"|tip RMS - RMS({n[-1]} modes)| / RMS")
    ax[1, 0].legend(fontsize=8), ax[1, 0].set_title("modal truncation")
    ax[1, 1].plot(xs, 1e3 * np.asarray(v), "o-", ms=3, label="with damper")
    ax[1, 1].axhline(1e3 * float(bare.rms_tip), color="0.6", ls=":", label="without")
    sc_ = 0.02 * (xs[-1] - xs[0])
    for x, y, gg in zip(xs, np.asarray(v), np.asarray(g)):
        ax[1, 1].annotate("", xy=(x + sc_, 1e3 * (y + gg * sc_)), xytext=(x, 1e3 * y),
                          arrowprops=dict(arrowstyle="->", color="C3", lw=0.6))
    ax[1, 1].set_xlabel("x0 (m)"), ax[1, 1].set_ylabel("tip RMS over 0.2 s (mm)"), ax[1, 1].legend(fontsize=8)
    ax[1, 1].set_title("damper position (arrows: AD gradient)")
    fig.tight_layout()
    save_figure(fig, out, "beam.png", dpi=110)
    save_json(out, "beam.json", res)


if __name__ == "__main__":
    a = parser(__doc__).parse_args()
    main(a.out, a.quick)
