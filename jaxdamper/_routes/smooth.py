r"""The smooth route: one diffrax solve of a regularised vector field.

The contact is smoothed over a width $\varepsilon$ (a length, m): with
$\sigma = \mathrm{sigmoid}(\delta/\varepsilon)$ and $\delta_+ = \varepsilon\log(1 + e^{\delta/\varepsilon})$
(softplus), the force of a wall is $F_\varepsilon = \sigma\,F_{law}(\delta_+, \dot\delta)$;
a clamped law's $\max(0, F)$ becomes $\varepsilon_F\,\mathrm{softplus}(F/\varepsilon_F)$ with
$\varepsilon_F$ the law's force at penetration $\varepsilon$. As $\varepsilon \to 0$ the field
tends to the piecewise one. Measured on the reference scene over 5 periods (Kelvin-Voigt,
rtol 1e-10), the error in x1 against the exact route falls from 2.6e-4 to 1.3e-6 to 1.1e-8
(relative to max|x1|) as eps/d goes 1e-3, 1e-4, 1e-5: about second order in eps
(`tests/test_routes.py` asserts an order above 1.5). The solve has no events, so `impacts` is
empty and the step size must resolve every contact: use it where one smooth solve is what you
want (e.g. a smooth objective for continuation), not as a reference.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from .._contact import Clamped, HuntCrossley, KelvinVoigt, Restitution
from .._trajectory import EnergyAccount, Impacts, Trajectory
from .base import AbstractRoute


class Smooth(AbstractRoute):
    """One `diffeqsolve` of the contact smoothed over a width `eps`.

    **Arguments:**
    - `eps`: smoothing width in m, > 0 (required: it sets the model error, first order in eps).
    - `solver`: a diffrax solver (default `Tsit5()`).
    - `rtol`, `atol`: PID tolerances (defaults 1e-8, 1e-10).
    - `max_steps`: step limit of the one solve (default 200000).
    - `max_eps_ratio`: largest allowed ratio of `eps` to the mean penetration during contact
      (default 0.05; `None` turns the check off). The model error grows like (eps/delta)^2
      (measured on the reference scene: relative error about 0.1 (eps/delta)^2, i.e. 2.5e-4 at
      the default), and the penetration delta ~ v/omega1 shrinks as the contact stiffens, so an
      eps chosen from the clearance alone can be silently too wide for a stiff contact
      (`experiments/stability_map.py`). The route measures the mean penetration (two extra
      integrals of the solve) and raises rather than return that.
    """

    eps: float
    solver: diffrax.AbstractSolver = diffrax.Tsit5()
    rtol: float = 1e-8
    atol: float = 1e-10
    max_steps: int = eqx.field(static=True, default=200_000)
    max_eps_ratio: float | None = eqx.field(static=True, default=0.05)

    def __check_init__(self):
        if not isinstance(self.eps, jax.core.Tracer) and not float(self.eps) > 0:
            raise ValueError(f"Argument `eps` must be > 0 (a length in m), but is {self.eps}.")
        if self.max_eps_ratio is not None and not self.max_eps_ratio > 0:
            raise ValueError(f"Argument `max_eps_ratio` must be > 0 or None, but is {self.max_eps_ratio}.")

    def supports(self, scene):
        if scene.is_beam:
            return "the smooth route handles SDOF structures; a beam runs on the exact route"
        if isinstance(scene.damper.contact, Restitution):
            return "the smooth route needs a contact force; the restitution rule has none (use Exact)"
        return None

    def run(self, scene, ts):
        law = scene.damper.contact
        clamped = isinstance(law, Clamped)
        inner = law.law if clamped else law
        m = scene.m
        eps = self.eps
        st = scene.structure
        half_d = 0.5 * scene.damper.d
        if isinstance(inner, KelvinVoigt):
            eps_f = inner.stiffness(m) * eps
        elif isinstance(inner, HuntCrossley):
            eps_f = inner.K * eps**inner.n
        else:  # pragma: no cover - guarded by supports()
            raise NotImplementedError(type(inner).__name__)

        def wall(y, s):
            delta = s * (y[2] - y[0]) - half_d
            dd = s * (y[3] - y[1])
            sig = jax.nn.sigmoid(delta / eps)
            dplus = eps * jax.nn.softplus(delta / eps)
            F = inner.force(dplus, dd, m)
            if clamped:
                F = eps_f * jax.nn.softplus(F / eps_f)
            F = sig * F
            dV = jax.grad(lambda x: inner.potential(x, m))(dplus) * sig * dd
            return F, F * dd - dV, inner.potential(dplus, m), sig, sig * dplus

        def field(t, y, args):
            Fr, pr, _, sr, pnr = wall(y, 1.0)
            Fl, pl, _, sl, pnl = wall(y, -1.0)
            f_ext = scene.forcing(t)
            fc = Fr - Fl
            a1 = (-st.c * y[1] - st.k * y[0] + f_ext + fc) / st.M
            a2 = -fc / m
            e_s = 0.5 * st.M * (y[1] ** 2 + st.omega**2 * y[0] ** 2)
            return jnp.stack([y[1], a1, y[3], a2, st.c * y[1] ** 2, pr + pl, f_ext * y[1], y[0] ** 2, e_s,
                              sr + sl, pnr + pnl])

        y0 = jnp.concatenate([scene.initial.as_array(), jnp.zeros(7)])
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(field), self.solver, 0.0, scene.t1, None, y0,
            saveat=diffrax.SaveAt(ts=ts, t1=True),
            stepsize_controller=diffrax.PIDController(rtol=self.rtol, atol=self.atol),
            max_steps=self.max_steps, throw=False,
        )
        t1 = eqx.error_if(
            scene.t1, sol.result != diffrax.RESULTS.successful,
            f"Smooth route: the solve failed (step limit max_steps={self.max_steps} or divergence). "
            "Raise Smooth(max_steps=...), widen eps, or use the exact or hybrid route.",
        )
        Y, y_end = sol.ys[:-1], sol.ys[-1]
        if self.max_eps_ratio is not None:
            # mean penetration while in contact, weighted by the smoothed indicator; a solve
            # with (almost) no contact has nothing to check
            in_contact = y_end[9]
            mean_pen = y_end[10] / jnp.where(in_contact > 0, in_contact, 1.0)
            ratio = eps / jnp.where(mean_pen > 0, mean_pen, jnp.inf)
            touched = in_contact > 1e-12  # seconds of (smoothed) contact
            t1 = eqx.error_if(
                t1, touched & (ratio > self.max_eps_ratio),
                f"Smooth route: eps is too wide for this contact: it exceeds {self.max_eps_ratio} of the mean "
                "penetration during contact (the model error grows like (eps/penetration)^2; a stiff contact "
                "penetrates little). Lower eps below a twentieth of the penetration, use the exact or hybrid route, or pass "
                "Smooth(max_eps_ratio=None) to accept the model error.",
            )
        pe = jax.vmap(lambda y: wall(y, 1.0)[2] + wall(y, -1.0)[2])(Y)
        e_s = 0.5 * st.M * (Y[:, 1] ** 2 + st.omega**2 * Y[:, 0] ** 2)
        energy = EnergyAccount(e_s, 0.5 * m * Y[:, 3] ** 2, pe, Y[:, 4], Y[:, 5], Y[:, 6])
        nan = jnp.full(1, jnp.nan)
        impacts = Impacts(nan, nan, jnp.zeros(1, int), nan, nan, jnp.zeros(1, bool))
        return Trajectory(
            ts=ts, x1=Y[:, 0], v1=Y[:, 1], x2=Y[:, 2], v2=Y[:, 3], impacts=impacts, energy=energy,
            int_x1_sq=y_end[7], int_energy=y_end[8], t1=t1, n_events=jnp.zeros((), int),
            int_energy_ts=Y[:, 8],
        )
