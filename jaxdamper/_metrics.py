"""Scalar metrics of a trajectory (plain functions, differentiable)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from ._trajectory import Trajectory, safe_sqrt


def _e0(traj: Trajectory):
    """The initial structural energy, refused with a message where it is zero (0/0 otherwise)."""
    e0 = traj.energy.structural[0]
    return eqx.error_if(
        e0, ~(e0 > 0) & ~jnp.isnan(e0),  # NaN is a failed solve's (throw=False): it propagates
        "energy metrics are normalised by the initial structural energy E0, which is 0 here (the "
        "structure starts at rest: a forced scene, or v1 = x1 = 0): use the rms objective, or start the "
        "structure moving",
    )


def rms(traj: Trajectory):
    r"""RMS of $x_1$ over [0, t1], $\sqrt{\int_0^{t_1} x_1^2 dt / t_1}$ (exact integral)."""
    return traj.rms_x1


def rms_tip(traj: Trajectory):
    r"""RMS of the output displacement (a beam's tip $W(l)$; $x_1$ on an SDOF) over [0, t1]."""
    return traj.rms_tip


def normalised_energy(traj: Trajectory):
    r"""$\sqrt{E(t)/E_0}$ at the save times, $E = M(\dot x_1^2 + \omega^2 x_1^2)/2$ (Fig. 3)."""
    return safe_sqrt(traj.energy.structural / _e0(traj))


def energy_integral(traj: Trajectory):
    r"""$\int_0^{t_1} E(t)/E_0\,dt$ with $E$ the structural energy."""
    return traj.int_energy / _e0(traj)


def decay_rate(traj: Trajectory):
    r"""Mean exponential decay rate of $\sqrt{E/E_0}$ in 1/s: the least-squares slope of
    $-\log\sqrt{E/E_0}$ against $t$ over the saved times."""
    t = traj.ts
    ln = jnp.log(normalised_energy(traj))
    tm, lm = jnp.mean(t), jnp.mean(ln)
    return -jnp.sum((t - tm) * (ln - lm)) / jnp.sum((t - tm) ** 2)


def final_energy(traj: Trajectory):
    r"""$E(t_1)/E_0$ (the last save time must be t1, as `simulate`'s default saves are)."""
    return traj.energy.structural[-1] / _e0(traj)


OBJECTIVES = {
    "rms": rms,
    "rms-tip": rms_tip,
    "energy-integral": energy_integral,
    "final-energy": final_energy,
}
# "slow-mode" is a scene-level objective (it restarts the simulation): see
# `jaxdamper.objective_fn` and `jaxdamper.late_energy`.
