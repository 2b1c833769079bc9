r"""The smooth route: one diffrax solve of a regularised vector field.

The contact is smoothed over a width $\varepsilon$ (a length, m): with
$\sigma = \mathrm{sigmoid}(\delta/\varepsilon)$ and $\delta_+ = \varepsilon\log(1 + e^{\delta/\varepsilon})$
(softplus), the force of a wall is $F_\varepsilon = \sigma\,F_{law}(\delta_+, \dot\delta)$;
a clamped law's $\max(0, F)$ becomes $\varepsilon_F\,\mathrm{softplus}(F/\varepsilon_F)$ with
$\varepsilon_F$ the law's force at penetration $\varepsilon$. As $\varepsilon \to 0$ the field
tends to the piecewise one. Measured on the reference scene over 5 periods (Kelvin-Voigt,
rtol 1e-10, `python experiments/smooth_convergence.py`), the error in x1 against the exact
route falls from 2.6e-4 to 1.3e-6 to 1.2e-8 (relative to max|x1|) as eps/d goes 1e-3, 1e-4,
1e-5: second order in eps (`tests/test_contact.py::test_smooth_route_converges_as_eps_shrinks`
asserts an order above 1.5). The solve has no events, so `impacts` is empty and the step size
must resolve every contact: use it where one smooth solve is what you want (e.g. a smooth
objective for continuation), not as a reference.

Gradients need a smaller eps than values. A value depends on each contact through its
impulse, which the smoothing changes by $O((\varepsilon/\delta)^2)$ on a contact of peak
penetration $\delta$; a derivative also sees where the smoothed contact begins and ends, and a
shallow contact (the tail of a chatter sequence, a graze) with $\delta$ not far above
$\varepsilon$ is resolved on the scale $\varepsilon$, not the exact model's. Measured with
`python experiments/smooth_gradients.py` on a scene whose chatter sequence ends with a
contact 4e-5 m deep (omega = 5, zeta = 0.015, mu = 0.06, d = 0.07, omega1 = 200, zeta1 = 0.15,
v0 = 1, t1 = 4, rtol 1e-10): the values are within 3e-4 of the exact route's for every eps/d
from 1e-3 to 3e-6, while the gradient of RMS(x1) in (d, x20, zeta1) is off by up to 590% at
eps/d = 1e-3 (dRMS/dzeta1 of the wrong sign), 14-65% at 1e-4, 0.06-2.3% at 3e-5 and 0.16-0.34%
at 1e-5 (below that the solve's own error at rtol 1e-10 takes over: 1-3% at 3e-6, 0.03% at
rtol 1e-12). The gradient's error follows eps over the shallowest contact's peak penetration,
not the mean penetration that bounds the value error. The route therefore measures a soft
maximum over contacts of that ratio, $R = (\tfrac12\int \lvert d\sigma/dt\rvert
(\varepsilon/p)^4\,dt)^{1/4}$, where $\lvert d\sigma/dt\rvert$ integrates to two over each contact
and $p$ is the peak penetration the approach would reach were the contact conservative and the
structure still ($V(p) = V(\lvert\delta\rvert) + m\dot\delta^2/2$; $p = \lvert\dot\delta\rvert/\omega_1$
at the wall for Kelvin-Voigt), so that $R \approx (\sum_c (\varepsilon/p_c)^4)^{1/4}$ lies
between the largest $\varepsilon/p_c$ and $N^{1/4}$ times it. Measured: R = 0.91, 0.30,
0.098, 0.033 at eps/d = 1e-3, 1e-4, 3e-5, 1e-5 on that scene (largest relative gradient error
87%, 22%, 0.62%, 0.16%, relative to the largest gradient component), and 0.053 at eps/d = 3e-4
on the reference scene over one period (error 8e-6). A derivative of the route's output
(forward or reverse mode) raises where R > `max_grad_eps_ratio` (default 0.05: errors below
0.5% on both scenes); values are never refused by this check.
"""

from __future__ import annotations

import dataclasses

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from .._results import RESULTS, record
from .._scene import SDOF
from .._contact import Clamped, HuntCrossley, KelvinVoigt, Restitution
from .._trajectory import EnergyAccount, Impacts, Trajectory
from .base import AbstractRoute


_Q = 4.0  # the power of the soft maximum over contacts of eps/peak penetration
_DEFAULT_GRAD_RATIO = 0.05
_GRAD_MSG = (
    "Smooth route: the gradient cannot be trusted here: eps exceeds {} of the peak penetration of "
    "the shallowest contact (a soft maximum over contacts). The value is fine, but its derivative "
    "resolves the shallow contact on the scale eps, not the exact model's. Lower eps, use the exact "
    "or hybrid route for gradients, or pass Smooth(max_grad_eps_ratio=None) to accept it."
)


def _refuse_gradient_jvp(msg, primals, tangents):
    x, bad = primals
    dx, _ = tangents
    return eqx.error_if(x, bad, msg), dx


_refuse_gradient = jax.custom_jvp(lambda x, bad, msg: x, nondiff_argnums=(2,))
_refuse_gradient.defjvp(_refuse_gradient_jvp)


def smooth_contact_ratios(scene, route: "Smooth"):
    """The smooth route's two checks on a scene, without enforcing them: a dict with
    `mean_ratio` (eps over the mean penetration during contact, what `max_eps_ratio` bounds),
    `grad_ratio` (the soft maximum over contacts of eps over the contact's peak penetration,
    what `max_grad_eps_ratio` bounds) and `steps` (accepted steps of the solve)."""
    route = dataclasses.replace(route, max_eps_ratio=None, max_grad_eps_ratio=None)
    ts = jnp.stack([jnp.zeros(()), jnp.asarray(scene.t1)])
    sol, _, _, _, mean_ratio, grad_ratio = eqx.filter_jit(route._solve)(scene, ts)
    return {"mean_ratio": mean_ratio, "grad_ratio": grad_ratio, "steps": sol.stats["num_accepted_steps"]}


class Smooth(AbstractRoute):
    """One `diffeqsolve` of the contact smoothed over a width `eps`.

    **Arguments:**
    - `eps`: smoothing width in m, > 0 (required: it sets the model error, second order in eps).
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
    - `max_grad_eps_ratio`: largest allowed soft maximum over contacts of `eps` over a
      contact's peak penetration, checked only when the output is differentiated (default
      0.05; `None` turns the check off). Gradients resolve a shallow contact on the scale eps
      and need a smaller eps than values (see the module docstring for the measurement and
      the measure). `jd.smooth_contact_ratios(scene, route)` returns both
      ratios without enforcing them.
    """

    eps: float
    solver: diffrax.AbstractSolver = diffrax.Tsit5()
    rtol: float = 1e-8
    atol: float = 1e-10
    max_steps: int = eqx.field(static=True, default=200_000)
    max_eps_ratio: float | None = eqx.field(static=True, default=0.05)
    max_grad_eps_ratio: float | None = eqx.field(static=True, default=_DEFAULT_GRAD_RATIO)
    throw: bool = eqx.field(static=True, default=True)

    def __check_init__(self):
        if not isinstance(self.eps, jax.core.Tracer) and not float(self.eps) > 0:
            raise ValueError(f"Argument `eps` must be > 0 (a length in m), but is {self.eps}.")
        if self.max_eps_ratio is not None and not self.max_eps_ratio > 0:
            raise ValueError(f"Argument `max_eps_ratio` must be > 0 or None, but is {self.max_eps_ratio}.")
        if self.max_grad_eps_ratio is not None and not self.max_grad_eps_ratio > 0:
            raise ValueError(
                f"Argument `max_grad_eps_ratio` must be > 0 or None, but is {self.max_grad_eps_ratio}.")

    def supports(self, scene):
        if not isinstance(scene.structure, SDOF):
            return f"the smooth route handles SDOF structures; {scene.structure.label} runs on the exact route"
        if isinstance(scene.damper.contact, Restitution):
            return "the smooth route needs a contact force; the restitution rule has none (use Exact)"
        return None

    def run(self, scene, ts):
        sol, y_end, t1, result, _, grad_ratio = self._solve(scene, ts)
        Y = sol.ys[:-1]
        if self.max_grad_eps_ratio is not None:
            # values pass untouched; a derivative (jvp, hence grad) of anything the solve
            # returns meets the check
            Y = _refuse_gradient(Y, grad_ratio > self.max_grad_eps_ratio, _GRAD_MSG.format(self.max_grad_eps_ratio))
            y_end = _refuse_gradient(y_end, grad_ratio > self.max_grad_eps_ratio,
                                     _GRAD_MSG.format(self.max_grad_eps_ratio))
        m = scene.m
        wall = self._wall(scene)
        st = scene.structure
        pe = jax.vmap(lambda y: wall(y, 1.0)[2] + wall(y, -1.0)[2])(Y)
        e_s = 0.5 * st.M * (Y[:, 1] ** 2 + st.omega**2 * Y[:, 0] ** 2)
        energy = EnergyAccount(e_s, 0.5 * m * Y[:, 3] ** 2, pe, Y[:, 4], Y[:, 5], Y[:, 6])
        nan = jnp.full(1, jnp.nan)
        impacts = Impacts(nan, nan, jnp.zeros(1, int), nan, nan, jnp.zeros(1, bool))
        return self.finish(Trajectory(
            ts=ts, x1=Y[:, 0], v1=Y[:, 1], x2=Y[:, 2], v2=Y[:, 3], impacts=impacts, energy=energy,
            int_x1_sq=y_end[7], int_energy=y_end[8], t1=t1, n_events=jnp.zeros((), int),
            int_energy_ts=Y[:, 8],
        ), result)

    def _wall(self, scene):
        law = scene.damper.contact
        clamped = isinstance(law, Clamped)
        inner = law.law if clamped else law
        m = scene.m
        eps = self.eps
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
            # the gradient check's integrand, on a state it does not differentiate: the peak
            # penetration this approach would reach were the contact conservative and the
            # structure still, V(p) = V(|delta|) + m ddelta^2/2, and |d sigma/dt| (which
            # integrates to 2 over a contact) weighted by (eps/p)^q, so that the integral is
            # twice the sum of (eps/peak)^q over the contacts
            dl, ddl = jax.lax.stop_gradient(delta), jax.lax.stop_gradient(dd)
            if isinstance(inner, KelvinVoigt):
                p_loc = jnp.sqrt(dl**2 + ddl**2 / inner.omega1**2)
            else:
                n1 = inner.n + 1.0
                p_loc = (jnp.abs(dl) ** n1 + 0.5 * n1 * m * ddl**2 / inner.K) ** (1.0 / n1)
            s_l = jax.nn.sigmoid(dl / eps)
            graze = s_l * (1.0 - s_l) * jnp.abs(ddl) / eps * (eps / (p_loc + 1e-6 * eps)) ** _Q
            graze = jax.lax.stop_gradient(graze)
            return F, F * dd - dV, inner.potential(dplus, m), sig, sig * dplus, graze

        return wall

    def _solve(self, scene, ts):
        m = scene.m
        st = scene.structure
        eps = self.eps
        wall = self._wall(scene)

        def field(t, y, args):
            Fr, pr, _, sr, pnr, gr = wall(y, 1.0)
            Fl, pl, _, sl, pnl, gl = wall(y, -1.0)
            f_ext = scene.forcing(t)
            fc = Fr - Fl
            a1 = (-st.c * y[1] - st.k * y[0] + f_ext + fc) / st.M
            a2 = -fc / m
            e_s = 0.5 * st.M * (y[1] ** 2 + st.omega**2 * y[0] ** 2)
            return jnp.stack([y[1], a1, y[3], a2, st.c * y[1] ** 2, pr + pl, f_ext * y[1], y[0] ** 2, e_s,
                              sr + sl, pnr + pnl, gr + gl])

        y0 = jnp.concatenate([scene.initial.as_array(), jnp.zeros(8)])
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(field), self.solver, 0.0, scene.t1, None, y0,
            saveat=diffrax.SaveAt(ts=ts, t1=True),
            stepsize_controller=diffrax.PIDController(rtol=self.rtol, atol=self.atol),
            max_steps=self.max_steps, throw=False,
        )
        t1, result = record(
            self.throw, scene.t1, RESULTS.successful, sol.result != diffrax.RESULTS.successful, RESULTS.solve_failed,
            f"Smooth route: the solve failed (step limit max_steps={self.max_steps} or divergence). "
            "Raise Smooth(max_steps=...), widen eps, or use the exact or hybrid route.",
        )
        y_end = sol.ys[-1]
        # mean penetration while in contact, weighted by the smoothed indicator; a solve
        # with (almost) no contact has nothing to check
        in_contact = y_end[9]
        mean_pen = y_end[10] / jnp.where(in_contact > 0, in_contact, 1.0)
        touched = in_contact > 1e-12  # seconds of (smoothed) contact
        mean_ratio = jnp.where(touched, eps / jnp.where(mean_pen > 0, mean_pen, jnp.inf), 0.0)
        grad_ratio = jnp.where(touched, (0.5 * y_end[11]) ** (1.0 / _Q), 0.0)
        if self.max_eps_ratio is not None:
            t1, result = record(
                self.throw, t1, result, mean_ratio > self.max_eps_ratio, RESULTS.eps_too_wide,
                f"Smooth route: eps is too wide for this contact: it exceeds {self.max_eps_ratio} of the mean "
                "penetration during contact (the model error grows like (eps/penetration)^2; a stiff contact "
                "penetrates little). Lower eps below a twentieth of the penetration, use the exact or hybrid route, or pass "
                "Smooth(max_eps_ratio=None) to accept the model error.",
            )
        return sol, y_end, t1, result, jax.lax.stop_gradient(mean_ratio), jax.lax.stop_gradient(grad_ratio)
