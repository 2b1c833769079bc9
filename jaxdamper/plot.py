"""Figures (matplotlib, imported lazily: simulating does not need it)."""

from __future__ import annotations

import numpy as np


def _plt():
    import sys

    import matplotlib

    if "ipykernel" not in sys.modules:  # scripts and the CLI draw off-screen; notebooks keep inline
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def trajectory_figure(traj, title="", path=None):
    """x1 and y = x2 - x1 against time, impacts marked, with the clearance walls."""
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    t = np.asarray(traj.ts)
    axes[0].plot(t, np.asarray(traj.x1), lw=1.0, label="$x_1$")
    axes[0].set_ylabel("$x_1$ (m)")
    axes[1].plot(t, np.asarray(traj.y), lw=1.0, color="C1", label="$y = x_2 - x_1$")
    imp = traj.impacts.as_list()
    for i in imp:
        axes[0].axvline(i["t_start"], color="0.8", lw=0.5, zorder=0)
    axes[1].set_ylabel("$y$ (m)")
    axes[1].set_xlabel("t (s)")
    axes[0].set_title(title or f"{len(imp)} impacts")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig


def energy_figure(traj, title="", path=None):
    """sqrt(E/E0) on a log axis and the energy account (which closes)."""
    plt = _plt()
    e = traj.energy
    t = np.asarray(traj.ts)
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    e0 = float(e.structural[0]) or float(np.max(e.structural)) or 1.0  # a structure at rest: scale by the peak
    ratio = np.sqrt(np.asarray(e.structural) / e0)
    axes[0].semilogy(t, ratio, lw=1.0)
    axes[0].set_ylabel(r"$\sqrt{E/E_0}$")
    terms = {
        "structural": e.structural,
        "impact kinetic": e.impact_kinetic,
        "contact potential": e.contact_potential,
        "dissipated (structure)": e.dissipated_structure,
        "dissipated (contact)": e.dissipated_contact,
        "external work": -np.asarray(e.external_work),
    }
    axes[1].stackplot(t, *[np.asarray(v) for v in terms.values()], labels=list(terms), alpha=0.8)
    axes[1].plot(t, np.asarray(e.total), "k--", lw=1.0, label="balance")
    axes[1].set_ylabel("energy (J)")
    axes[1].set_xlabel("t (s)")
    axes[1].legend(fontsize=7, loc="center right")
    axes[0].set_title(title or "energy account")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig


def phase_figure(traj, d=None, title="", path=None):
    """Phase plane of the relative motion y = x2 - x1 (y against y'), the clearance walls dashed."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    y = np.asarray(traj.x2) - np.asarray(traj.x1)
    yd = np.asarray(traj.v2) - np.asarray(traj.v1)
    ax.plot(y, yd, lw=0.6)
    if d is not None:
        for s in (-0.5, 0.5):
            ax.axvline(s * float(d), color="0.5", ls="--", lw=0.8)
    ax.set_xlabel("$y = x_2 - x_1$ (m)"), ax.set_ylabel("$\\dot y$ (m/s)")
    ax.set_title(title or "phase plane of y")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig


def clearance_figure(ratios, curves, a0, path=None, marks=None, arrows=12):
    """RMS/A0 against d/A0 (log axis), one line per mass ratio, with AD-gradient arrows at
    `arrows` clearances (in log-d coordinates: the arrow's slope is d * dRMS/dd / A0)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for k, (v, g) in curves.items():
        (line,) = ax.semilogx(ratios, v, lw=1, label=f"mu = {k}")
        idx = np.unique(np.linspace(0, len(ratios) - 1, arrows).astype(int))
        for i in idx:
            slope = ratios[i] * a0 * g[i] / a0  # d(RMS/A0)/d(ln d)
            dl = 0.12
            dy = np.clip(slope * dl, -0.15, 0.15)
            ax.annotate("", xy=(ratios[i] * np.exp(dl), v[i] + dy), xytext=(ratios[i], v[i]),
                        arrowprops=dict(arrowstyle="->", color=line.get_color(), lw=0.7))
    ax.axhline(0.3, color="0.6", ls=":", lw=1, label="70% reduction (paper)")
    for (lab, (x, y)), mk in zip((marks or {}).items(), ("x", "*", "o", "s")):
        ax.plot(x, y, mk, ms=10, label=lab)
    ax.set_xlabel("d / A0"), ax.set_ylabel("RMS(x1) / A0"), ax.legend(fontsize=8)
    ax.set_title("Fig. 6: RMS against clearance (arrows: the local AD slope, clipped)")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig


def frf_axes(ax, omega, curves, xmax=None):
    """FRF magnitudes (dict label -> |H|) against f in Hz on a log axis."""
    for label, H in curves.items():
        ax.semilogy(np.asarray(omega) / (2 * np.pi), H, lw=0.8, label=label)
    if xmax is not None:
        ax.set_xlim(0, xmax / (2 * np.pi))
    ax.set_ylim(1e-7, None)
    ax.set_xlabel("f (Hz)"), ax.set_ylabel("|tip / P| (m/N)"), ax.legend(fontsize=8)
    return ax


def work_precision_figure(records, path=None):
    """Error in RMS(x1) against ms per trajectory, log-log, one panel per scene and one line per
    method (records of `jaxdamper.bench`)."""
    plt = _plt()
    names = sorted({r["scene"] for r in records})
    fig, axes = plt.subplots(1, len(names), figsize=(6.5 * len(names), 5), squeeze=False)
    for ax, sname in zip(axes[0], names):
        rs = [r for r in records if r["scene"] == sname and r["err_rms"] is not None]
        for m in sorted({r["method"] for r in rs}):
            pts = sorted((r["ms_per_trajectory"], max(r["err_rms"], 1e-16)) for r in rs if r["method"] == m)
            style = "*" if m == "jaxdamper exact" else ("o-" if m.startswith("jaxdamper") else "s--")
            ax.loglog([p[0] for p in pts], [p[1] for p in pts], style, ms=9 if "exact" in m else 4, lw=1, label=m)
        ax.set_xlabel("ms per trajectory (after compilation)"), ax.set_ylabel("relative error in RMS(x1)")
        ax.set_title(sname), ax.legend(fontsize=6)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig


def orbit_figure(traj, ss, scene, path=None):
    """A steady state over one period: x1 and y against time, and the phase plane of y."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    t, y, ydot = np.asarray(traj.ts), np.asarray(traj.y), np.asarray(traj.v2) - np.asarray(traj.v1)
    half = 0.5 * float(scene.damper.d)
    axes[0].plot(t, np.asarray(traj.x1), lw=1.2, label="$x_1$")
    axes[0].plot(t, y, lw=1.0, label="$y = x_2 - x_1$")
    for s in (-half, half):
        axes[0].axhline(s, color="0.6", lw=0.6, ls="--")
    axes[0].plot([ss.t_amplitude], [np.sign(np.interp(ss.t_amplitude, t, np.asarray(traj.x1))) * ss.amplitude_x1],
                 "k.", ms=6, label="amplitude")
    axes[0].set_xlabel("t (s) over one period")
    axes[0].set_ylabel("m")
    axes[0].legend(fontsize=8)
    axes[1].plot(y, ydot, lw=1.0, color="C1")
    for s in (-half, half):
        axes[1].axvline(s, color="0.6", lw=0.6, ls="--")
    axes[1].set_xlabel("$y$ (m)")
    axes[1].set_ylabel(r"$\dot y$ (m/s)")
    mods = ", ".join(f"{abs(m):.3g}" for m in ss.multipliers)
    fig.suptitle(f"Omega = {ss.Omega:.5g} rad/s: {ss.impacts_per_period} impacts per period, "
                 f"{'stable' if ss.stable else 'unstable'} (|multipliers| {mods})", fontsize=10)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig


_BIF_MARKERS = {"saddle-node": ("o", "C3"), "period-doubling": ("s", "C4"), "neimark-sacker": ("D", "C2"),
                "grazing": ("v", "k"), "branch-point": ("^", "C1")}


def frf_figure(fr, scene=None, path=None, ax=None, label="impact damper", normalise=True):
    """Amplitude of x1 against Omega: stable parts solid, unstable dotted, bifurcations marked.
    With `normalise`, divided by the static deflection F/k."""
    plt = _plt()
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(8, 4.8))
    else:
        fig = ax.figure
    scale = 1.0
    if normalise and scene is not None:
        st = scene.structure
        scale = float(st.M) * float(st.omega) ** 2 / abs(float(scene.forcing.F))
    W, A = np.asarray(fr.Omega), np.asarray(fr.amplitude_x1) * scale
    first = True
    for b in np.unique(fr.branch):
        idx = np.nonzero(fr.branch == b)[0]
        w, a, st_ = W[idx], A[idx], np.asarray(fr.stable)[idx]
        for stable, style in ((True, "-"), (False, ":")):
            aa = np.where(st_ == stable, a, np.nan)
            # join each run to its neighbour so the curve has no gaps at a change of stability
            edge = np.zeros_like(st_, bool)
            edge[1:] |= (st_[1:] == stable) & (st_[:-1] != stable)
            aa = np.where(np.roll(edge, -1) & ~(st_ == stable), a, aa)
            ax.plot(w, aa, style, color="C0", lw=1.4,
                    label=(f"{label} (stable)" if stable else f"{label} (unstable)") if first else None)
        first = False
    seen = set()
    for e in fr.bifurcations:
        m, c = _BIF_MARKERS.get(e["kind"], ("x", "k"))
        ax.plot(e["Omega"], e["amplitude_x1"] * scale, m, color=c, ms=6, mfc="none",
                label=e["kind"] if e["kind"] not in seen else None)
        seen.add(e["kind"])
    ax.set_xlabel(r"$\Omega$ (rad/s)")
    ax.set_ylabel(r"$\max|x_1|\,k/F$" if scale != 1.0 else r"$\max|x_1|$ (m)")
    ax.legend(fontsize=8)
    if own:
        fig.tight_layout()
        if path is not None:
            fig.savefig(path, dpi=120)
            plt.close(fig)
    return fig


def sweep_figure(out: dict, names, metric: str, path=None):
    """The result of `jaxdamper sweep` (its JSON object): the metric against one varied parameter
    (failed members left out and marked), or a map over two (failed members blank)."""
    plt = _plt()
    value = np.asarray(out[metric], dtype=float)
    failed = np.array([s != "ok" for s in out["status"]])
    if len(names) == 1:
        fig, ax = plt.subplots(figsize=(6.4, 4.0))
        x = np.asarray(out[names[0]])
        ax.plot(x[~failed], value[~failed], "-", lw=1.2)
        if failed.any():
            ax.plot(x[failed], np.full(failed.sum(), np.nanmin(value) if np.isfinite(value).any() else 0.0), "rx",
                    label=f"{failed.sum()} failed (see status)")
            ax.legend(fontsize=8)
        ax.set_xlabel(names[0])
        ax.set_ylabel(metric)
    else:
        a, b = (np.unique(np.asarray(out[k])) for k in names)
        grid = np.where(failed, np.nan, value).reshape(a.size, b.size)
        fig, ax = plt.subplots(figsize=(6.4, 4.8))
        mesh = ax.pcolormesh(b, a, grid, shading="nearest")
        fig.colorbar(mesh, ax=ax, label=metric)
        ax.set_xlabel(names[1])
        ax.set_ylabel(names[0])
    ax.set_title(f"{metric} over {len(value)} members", fontsize=9)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig
