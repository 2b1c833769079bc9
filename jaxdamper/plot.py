"""Figures (matplotlib, imported lazily: simulating does not need it)."""

from __future__ import annotations

import numpy as np


def _plt():
    import matplotlib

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
    ratio = np.sqrt(np.asarray(e.structural) / float(e.structural[0]))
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
