"""The result of a simulation: saved states, impacts and the energy account."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ._results import RESULTS


class EnergyAccount(eqx.Module):
    r"""Energy terms at the save times (each an array shaped like `Trajectory.ts`), in J.

    - `structural`: $E = M(\dot x_1^2 + \omega^2 x_1^2)/2$ (the paper's E of Fig. 3).
    - `impact_kinetic`: $m\dot x_2^2/2$.
    - `contact_potential`: elastic energy stored in an active contact.
    - `dissipated_structure`: $\int_0^t c\,\dot x_1^2\,dt$.
    - `dissipated_contact`: energy lost in the contacts: the dashpot's $\int c_1\dot\delta^2 dt$,
      elastic energy abandoned when a clamped contact releases, and the kinetic energy removed
      by restitution resets.
    - `external_work`: $\int_0^t F(t)\dot x_1\,dt$.

    The balance `structural + impact_kinetic + contact_potential + dissipated_structure +
    dissipated_contact - external_work` is constant; `residual` gives its drift from t = 0.
    """

    structural: jnp.ndarray
    impact_kinetic: jnp.ndarray
    contact_potential: jnp.ndarray
    dissipated_structure: jnp.ndarray
    dissipated_contact: jnp.ndarray
    external_work: jnp.ndarray

    @property
    def total(self):
        return (
            self.structural
            + self.impact_kinetic
            + self.contact_potential
            + self.dissipated_structure
            + self.dissipated_contact
            - self.external_work
        )

    def residual(self):
        """Drift of the energy balance from t = 0, relative to the initial mechanical energy."""
        e0 = self.structural[0] + self.impact_kinetic[0] + self.contact_potential[0]
        return (self.total - self.total[0]) / jnp.where(e0 > 0, e0, 1.0)


class Impacts(eqx.Module):
    """Contacts found in [0, t1], in fixed-size arrays with a `valid` mask (jit-friendly).

    A contact starts when the impact mass reaches a wall (`t_start`) and ends when it leaves it
    (`t_end`, NaN if still in contact at t1); for the restitution rule both are the reset time.
    `wall` is +1 (right, y > d/2) or -1 (left). `v_rel_before` and `v_rel_after` are
    $\\dot y = \\dot x_2 - \\dot x_1$ at the start and the end of the contact.
    """

    t_start: jnp.ndarray
    t_end: jnp.ndarray
    wall: jnp.ndarray
    v_rel_before: jnp.ndarray
    v_rel_after: jnp.ndarray
    valid: jnp.ndarray

    @property
    def count(self):
        return jnp.sum(self.valid)

    def as_list(self):
        """The valid impacts as a list of dicts (outside jit)."""
        out = []
        for i in range(int(self.valid.shape[0])):
            if bool(self.valid[i]):
                out.append(
                    {
                        "t_start": float(self.t_start[i]),
                        "t_end": float(self.t_end[i]),
                        "wall": int(self.wall[i]),
                        "v_rel_before": float(self.v_rel_before[i]),
                        "v_rel_after": float(self.v_rel_after[i]),
                    }
                )
        return out


def safe_sqrt(x):
    """sqrt with value and gradient 0 at 0 (jnp.sqrt's gradient is inf there, and inf * 0 makes
    the gradient of an RMS of a structure at rest NaN)."""
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), jnp.where(jnp.isnan(x), jnp.nan, 0.0))


class Trajectory(eqx.Module):
    r"""Saved states at `ts`, the impacts and the energy account.

    On a beam, `x1`/`v1` are the beam's displacement and velocity at the damper, $W(x_0)$,
    and `tip` the tip displacement $W(l)$.

    `rms_x1` and `energy_integral` are exact integrals over [0, t1] on the exact route (and
    quadratures of the ODE on the others), not sample averages. `int_energy_ts` is the running
    integral of the structural energy, $\int_0^t E\,dt$, at the save times.

    `result` is the trajectory's status (`jaxdamper.RESULTS`; `RESULTS.successful` unless the
    route failed, in which case, with `throw=False`, every value but `ts` is NaN).
    """

    ts: jnp.ndarray
    x1: jnp.ndarray
    v1: jnp.ndarray
    x2: jnp.ndarray
    v2: jnp.ndarray
    impacts: Impacts
    energy: EnergyAccount
    int_x1_sq: jnp.ndarray
    int_energy: jnp.ndarray
    t1: jnp.ndarray
    n_events: jnp.ndarray
    int_energy_ts: jnp.ndarray
    x_tip: jnp.ndarray | None = None
    int_tip_sq: jnp.ndarray | None = None
    result: RESULTS = eqx.field(default_factory=lambda: RESULTS.successful)

    @property
    def y(self):
        return self.x2 - self.x1

    @property
    def tip(self):
        """The output displacement: a beam's tip, $x_1$ on an SDOF structure."""
        return self.x1 if self.x_tip is None else self.x_tip

    @property
    def rms_tip(self):
        r"""RMS of the output displacement over [0, t1] (a beam's tip; $x_1$ on an SDOF)."""
        return self.rms_x1 if self.int_tip_sq is None else safe_sqrt(self.int_tip_sq / self.t1)

    @property
    def rms_x1(self):
        r"""$\sqrt{\frac{1}{t_1}\int_0^{t_1} x_1^2\,dt}$."""
        return safe_sqrt(self.int_x1_sq / self.t1)


def trajectory_summary(traj, scene, route_name):
    """A trajectory as plain JSON data: saved states, impacts, RMS and the final energy account
    (the contract of `jaxdamper simulate --json`; `route_name` is recorded as `method`)."""

    e = traj.energy
    energy = {
        "structural": float(e.structural[-1]),
        "impact_kinetic": float(e.impact_kinetic[-1]),
        "contact_potential": float(e.contact_potential[-1]),
        "dissipated_structure": float(e.dissipated_structure[-1]),
        "dissipated_contact": float(e.dissipated_contact[-1]),
        "external_work": float(e.external_work[-1]),
        "sqrt_E_over_E0": float(np.sqrt(e.structural[-1] / e.structural[0])) if e.structural[0] > 0 else None,
        "balance_residual": float(e.residual()[-1]),
    }
    return {
        "method": route_name,
        "t": np.asarray(traj.ts).tolist(),
        "x1": np.asarray(traj.x1).tolist(),
        "v1": np.asarray(traj.v1).tolist(),
        "x2": np.asarray(traj.x2).tolist(),
        "v2": np.asarray(traj.v2).tolist(),
        "impacts": traj.impacts.as_list(),
        "rms_x1": float(traj.rms_x1),
        "energy": energy,
    }
