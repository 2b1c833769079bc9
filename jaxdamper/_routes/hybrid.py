r"""The hybrid route: diffrax between `diffrax.Event`s, restarted by a bounded loop.

Each regime (free flight, contact with either wall) is a smooth ODE solved by diffrax with
adaptive steps. The solve stops where a switching function changes sign (a `diffrax.Event`
with a root finder, so the event time is located on the dense output and differentiated by
the implicit function theorem). A fixed-length `lax.scan` over `max_segments` restarts the
solve in the next regime after applying the reset (identity, or the restitution rule of
Eqs. 3-4), so reverse-mode gradients flow through every switch. Works for every contact law
and every forcing. The energy account and the integrals of x1^2 and E are integrated alongside
the state: y = (x1, v1, x2, v2, D_struct, D_contact, W_ext, int x1^2, int E).
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx

from .._contact import Clamped, HuntCrossley, KelvinVoigt, Restitution
from .._model import FREE, LEFT, RIGHT, restitution_matrix
from .._trajectory import EnergyAccount, Trajectory
from .base import AbstractRoute
from .exact import impacts_from_events

_SIGN = jnp.array([0.0, 1.0, -1.0])


def _release(law, delta, ddelta, m):
    """A function whose sign is that of the (unclamped) force; the contact of a clamped law
    is active while min(delta, release) > 0."""
    if isinstance(law, KelvinVoigt):
        return delta + (law.damping(m) / law.stiffness(m)) * ddelta
    if isinstance(law, HuntCrossley):
        return jnp.where(law.chi > 0, 1.0 / jnp.where(law.chi > 0, law.chi, 1.0) + ddelta, 1.0)
    raise NotImplementedError(type(law).__name__)


class _System(eqx.Module):
    """Vector field and switching functions of a scene, for diffrax."""

    scene: object

    def guard_phi(self, y, s):
        """phi_s: positive while in contact with wall s (min of penetration and release)."""
        law = self.scene.damper.contact
        m = self.scene.m
        delta = s * (y[2] - y[0]) - 0.5 * self.scene.damper.d
        if isinstance(law, Clamped):
            ddelta = s * (y[3] - y[1])
            return jnp.minimum(delta, _release(law.law, delta, ddelta, m))
        return delta

    def guards(self, y, r):
        """Guard values l (2,): the regime holds while every valid guard is > 0."""
        phr, phl = self.guard_phi(y, 1.0), self.guard_phi(y, -1.0)
        free = jnp.stack([-phr, -phl])
        right = jnp.stack([phr, jnp.ones(())])
        left = jnp.stack([phl, jnp.ones(())])
        return jnp.stack([free, right, left])[r]

    def contact_force(self, y, r):
        """Compressive contact force (>= 0 when clamped) and the wall sign in regime r."""
        law = self.scene.damper.contact
        s = _SIGN[r]
        delta = s * (y[2] - y[0]) - 0.5 * self.scene.damper.d
        ddelta = s * (y[3] - y[1])
        if isinstance(law, Restitution):
            return jnp.zeros(()), s, delta, ddelta
        inner = law.law if isinstance(law, Clamped) else law
        F = inner.force(jnp.maximum(delta, 0.0), ddelta, self.scene.m)
        return jnp.where(r == FREE, 0.0, F), s, delta, ddelta

    def potential(self, y, r):
        law = self.scene.damper.contact
        _, s, delta, _ = self.contact_force(y, r)
        if isinstance(law, Restitution):
            return jnp.zeros(())
        return jnp.where(r == FREE, 0.0, law.potential(jnp.maximum(delta, 0.0), self.scene.m))

    def __call__(self, t, y, r):
        sc = self.scene
        st = sc.structure
        M, m = st.M, sc.m
        F, s, delta, ddelta = self.contact_force(y, r)
        f_ext = sc.forcing(t)
        a1 = (-st.c * y[1] - st.k * y[0] + f_ext + s * F) / M
        a2 = -s * F / m
        law = sc.damper.contact
        if isinstance(law, Restitution):
            elastic = jnp.zeros(())
        else:
            dV = jax.grad(lambda dl: law.potential(dl, m))(jnp.maximum(delta, 0.0))
            elastic = jnp.where(r == FREE, 0.0, dV)
        diss_contact = (F - elastic) * ddelta
        e_s = 0.5 * M * (y[1] ** 2 + st.omega**2 * y[0] ** 2)
        return jnp.stack(
            [y[1], a1, y[3], a2, st.c * y[1] ** 2, diss_contact, f_ext * y[1], y[0] ** 2, e_s]
        )


def _energy_terms(system, y, r):
    sc = system.scene
    e_s = 0.5 * sc.structure.M * (y[..., 1] ** 2 + sc.structure.omega**2 * y[..., 0] ** 2)
    ke2 = 0.5 * sc.m * y[..., 3] ** 2
    return e_s, ke2


class Hybrid(AbstractRoute):
    """diffrax between switching events, with a bounded restart loop.

    **Arguments:**
    - `solver`: a diffrax solver (default `Tsit5()`).
    - `rtol`, `atol`: tolerances of the PID step-size controller (defaults 1e-8, 1e-10:
      about 1e-7 relative error in x1 over the reference scene; tighten for references).
    - `max_steps`: step limit per segment (default 4096).
    - `max_segments`: static bound on the number of segments (switches + 1) in [0, t1].
    - `adjoint`: a diffrax adjoint (default `RecursiveCheckpointAdjoint()`; `ForwardMode()` is
      cheaper for a few parameters).
    - `root_rtol`, `root_atol`: tolerances of the event root finder (Newton on the dense output).
    - `dtmax`: largest step; `"auto"` (the default) is a tenth of the contact period
      2 pi/(omega1 sqrt(1 + mu)) for the Kelvin-Voigt family and none for the other laws; `None`
      is no bound. Events are seen only as sign changes between step ends, so a re-contact that
      starts and ends inside one free-flight step is missed. Without a bound this happened
      silently: a shallow re-contact after a slow exit (`tests/test_properties.py`), and with
      heavy contact damping (zeta1 >= 0.5, where the clamped contact releases while still
      penetrated and touches again within a fraction of the contact period) whole contacts
      were lost at rtol 1e-6 with 1e-2 errors in the RMS (`experiments/stability_map.py`). The
      second failure is fixed by watching guards that start a segment at zero (`run`), not by
      the bound; the bound covers the first (a dip inside a long free-flight step). The exact
      route's graze check has neither gap.
    """

    solver: diffrax.AbstractSolver = diffrax.Tsit5()
    rtol: float = 1e-8
    atol: float = 1e-10
    max_steps: int = eqx.field(static=True, default=4096)
    max_segments: int = eqx.field(static=True, default=256)
    adjoint: diffrax.AbstractAdjoint = diffrax.RecursiveCheckpointAdjoint()
    root_rtol: float = 1e-12
    root_atol: float = 1e-14
    dtmax: float | str | None = "auto"

    def __check_init__(self):
        for name in ("rtol", "atol"):
            v = getattr(self, name)
            if not isinstance(v, jax.core.Tracer) and not (0 < float(v) < 1):
                raise ValueError(f"Argument `{name}` must be in (0, 1), but is {v}.")
        if self.max_steps < 1 or self.max_segments < 1:
            raise ValueError("Arguments `max_steps` and `max_segments` must be >= 1.")
        if isinstance(self.dtmax, str):
            if self.dtmax != "auto":
                raise ValueError(f"Argument `dtmax` must be a step in s, None or 'auto', but is {self.dtmax!r}.")
        elif self.dtmax is not None and not isinstance(self.dtmax, jax.core.Tracer) and not float(self.dtmax) > 0:
            raise ValueError(f"Argument `dtmax` must be > 0 (s), None or 'auto', but is {self.dtmax}.")

    def step_bound(self, scene):
        """The dtmax this route uses on `scene` (resolves "auto")."""
        if not isinstance(self.dtmax, str):
            return self.dtmax
        law = scene.damper.contact
        inner = law.law if isinstance(law, Clamped) else law
        if not isinstance(inner, KelvinVoigt):
            return None
        return 0.1 * 2 * jnp.pi / (inner.omega1 * jnp.sqrt(1.0 + scene.damper.mu))

    def supports(self, scene):
        if scene.is_beam:
            return "the hybrid route handles SDOF structures; a beam runs on the exact route (Kelvin-Voigt or restitution contact)"
        return None

    def run(self, scene, ts):
        system = _System(scene)
        law = scene.damper.contact
        restitution = isinstance(law, Restitution)
        t1 = scene.t1
        y0 = jnp.concatenate([scene.initial.as_array(), jnp.zeros(5)])
        # initial regime: inside a contact if its guard is positive (or zero and entering)
        phr, phl = system.guard_phi(y0, 1.0), system.guard_phi(y0, -1.0)
        dy = system(0.0, y0, jnp.asarray(FREE))
        dphr = jax.jvp(lambda y: system.guard_phi(y, 1.0), (y0,), (dy,))[1]
        dphl = jax.jvp(lambda y: system.guard_phi(y, -1.0), (y0,), (dy,))[1]
        r0 = jnp.where((phr > 0) | ((phr == 0) & (dphr > 0)), RIGHT,
                       jnp.where((phl > 0) | ((phl == 0) & (dphl > 0)), LEFT, FREE))
        if restitution:
            t1 = eqx.error_if(t1, r0 != FREE, "The initial state penetrates a wall (|x2 - x1| > d/2), "
                              "which the rigid-wall restitution rule cannot start from.")
            r0 = jnp.asarray(FREE)
        if restitution:
            reset = restitution_matrix(scene.damper.mu, law.alpha, y0.shape[0])
        target = jnp.array([[RIGHT, LEFT], [FREE, FREE], [FREE, FREE]])

        term = diffrax.ODETerm(lambda t, y, a: system(t, y, a[0]))
        controller = diffrax.PIDController(rtol=self.rtol, atol=self.atol, dtmax=self.step_bound(scene))
        root = optx.Newton(rtol=self.root_rtol, atol=self.root_atol)

        # A guard that starts a segment at zero and rising (a clamped contact released by its
        # force while still penetrated) is watched as (l(t) - l(t0)) max(1, tau/(t - t0))
        # instead: the same roots after t0, but none at t0 itself and a positive start value
        # l'(t0) tau, so that a re-contact inside the first step (l back to <= 0 before the step
        # ends) is a sign change too. With l itself, diffrax compares sign(0) with the step end
        # and the re-contact is lost (experiments/stability_map.py: whole sticking phases missed
        # at zeta1 >= 0.5). Beyond tau (1e-6 of the structure's period) the watched function is
        # l - l(t0), with the scale the root finder's |f| < atol test expects.
        scale0 = 0.5 * scene.damper.d + jnp.abs(scene.initial.v1 - scene.initial.v2) / scene.structure.omega + 1e-300
        tau = 1e-6 * 2 * jnp.pi / scene.structure.omega

        def cond(g):
            def fn(t, y, args, **kw):
                r, ts0, l0, dl0, watch = args
                ell = system.guards(y, r)[g]
                dt = t - ts0
                lifted = (ell - l0[g]) * jnp.maximum(1.0, tau / jnp.where(dt > 0, dt, 1.0))
                return jnp.where(watch[g], jnp.where(dt > 0, lifted, tau * dl0[g]), ell)
            return fn

        event = diffrax.Event([cond(0), cond(1)], root_finder=root, direction=False)
        guard_valid = jnp.array([[True, True], [True, False], [True, False]])

        def step(carry, _):
            t0, y, r, done = carry
            ell = system.guards(y, r)
            dy = system(t0, y, r)
            dell = jax.jvp(lambda yy: system.guards(yy, r), (y,), (dy,))[1]
            immediate = (ell <= 0) & (dell < 0) & guard_valid[r] & ~done
            watch = (jnp.abs(ell) <= 1e-10 * scale0) & (dell > 0)
            imm_any = jnp.any(immediate)
            t_end = jnp.where(done | imm_any, t0, t1)
            sol = diffrax.diffeqsolve(
                term, self.solver, t0, t_end, None, y, args=(r, t0, ell, dell, watch),
                saveat=diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=jnp.clip(ts, t0, t_end)),
                                            diffrax.SubSaveAt(t1=True)]),
                stepsize_controller=controller, adjoint=self.adjoint, event=event,
                max_steps=self.max_steps, throw=False,
            )
            ys_save, y_end = sol.ys[0], sol.ys[1][-1]
            t_ev = sol.ts[1][-1]
            mask = jnp.stack(sol.event_mask) if sol.event_mask is not None else jnp.zeros(2, bool)
            fired = jnp.where(imm_any, immediate, mask & guard_valid[r]) & ~done
            hit = jnp.any(fired) & ~done
            g = jnp.argmax(fired)
            failed = (sol.result != diffrax.RESULTS.successful) & (
                sol.result != diffrax.RESULTS.event_occurred) & ~done
            # reset
            rn = jnp.where(hit, target[r, g], r)
            if restitution:
                y_plus = jnp.where(hit, reset @ y_end, y_end)
                rn = jnp.where(hit, FREE, r)
            else:
                y_plus = y_end
            # energy removed at the switch (clamped release, restitution) is booked as contact loss
            Hm = sum(_energy_terms(system, y_end, r)) + system.potential(y_end, r)
            Hp = sum(_energy_terms(system, y_plus, rn)) + system.potential(y_plus, rn)
            y_plus = y_plus.at[5].add(jnp.where(hit, Hm - Hp, 0.0))
            t_e = jnp.where(imm_any, t0, t_ev)
            in_seg = (ts >= t0) & (ts <= t_e) & ~done
            new_done = done | ~hit
            out = dict(t=jnp.where(hit, t_e, jnp.inf), ym=y_end, yp=y_plus, rfrom=r, rto=rn, hit=hit,
                       failed=failed, ys=ys_save, in_seg=in_seg, r=r)
            return (jnp.where(hit, t_e, t0), y_plus, rn, new_done), out

        init = (jnp.zeros(()), y0, r0, jnp.asarray(False))
        (t_last, y_last, r_last, done), out = jax.lax.scan(step, init, None, length=self.max_segments)
        any_failed = jnp.any(out["failed"])
        t1 = eqx.error_if(
            t1, any_failed,
            "Hybrid route: a segment solve failed (step limit or divergence). Raise "
            "Hybrid(max_steps=...), loosen rtol/atol, or use an implicit solver such as "
            "diffrax.Kvaerno5() for a stiff contact.",
        )
        t1 = eqx.error_if(
            t1, ~done,
            f"Hybrid route: more than max_segments={self.max_segments} segments in [0, t1]. Pass "
            "Hybrid(max_segments=...) larger or shorten t1 (an inelastic restitution rule with "
            "the mass resting on a wall chatters without end).",
        )
        # combine the saves: the latest segment that contains each save time wins
        seg_idx = jnp.max(jnp.where(out["in_seg"], jnp.arange(self.max_segments)[:, None], -1), axis=0)
        seg_idx = jnp.clip(seg_idx, 0, self.max_segments - 1)
        Y = out["ys"][seg_idx, jnp.arange(ts.shape[0])]
        R = out["r"][seg_idx]
        e_s, ke2 = _energy_terms(system, Y, R)
        pe = jax.vmap(system.potential)(Y, R)
        energy = EnergyAccount(e_s, ke2, pe, Y[:, 4], Y[:, 5], Y[:, 6])
        valid = out["hit"]
        impacts = impacts_from_events(
            restitution, out["t"], out["ym"], out["yp"], out["rfrom"], out["rto"], valid, r0, y0
        )
        int_x1, int_e = y_last[7], y_last[8]
        return Trajectory(
            ts=ts, x1=Y[:, 0], v1=Y[:, 1], x2=Y[:, 2], v2=Y[:, 3], impacts=impacts, energy=energy,
            int_x1_sq=int_x1, int_energy=int_e, t1=t1, n_events=jnp.sum(valid), int_energy_ts=Y[:, 8],
        )


