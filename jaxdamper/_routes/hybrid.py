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

from .._results import RESULTS, record
from .._scene import SDOF
from .._contact import Clamped, HuntCrossley, KelvinVoigt, Restitution, unclamped
from .._model import FREE, LEFT, RIGHT, restitution_matrix
from .._trajectory import EnergyAccount, Trajectory
from .base import AbstractRoute
from .exact import impacts_from_events

_SIGN = (0.0, 1.0, -1.0)  # a tuple, not an array: no computation at import (configure_xla_cpu)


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

    def free_reach(self, t0, t1, y0, y1):
        """Per wall (right, left): the free-flight guard l = d/2 - s (x2 - x1) at both ends
        (l0, l1), and how far forwards from t0 (u0) and backwards from t1 (u1) it provably
        stays positive (see `_GuardedController`)."""
        sc = self.scene
        st = sc.structure
        M, k, c = st.M, st.k, st.c
        h = t1 - t0
        E = jnp.maximum(0.5 * (M * y0[1] ** 2 + k * y0[0] ** 2), 0.5 * (M * y1[1] ** 2 + k * y1[0] ** 2))
        F = sc.forcing.bound(t0, t1)
        # sqrt(2 E) within the step: in free flight dE/dt = F v1 - c v1^2 <= |F| sqrt(2 E/M), so
        # sqrt(2 E(t)) <= sqrt(2 E(t0)) + (t - t0) |F|/sqrt(M) (unforced: sqrt(2 E) exactly)
        root2E = jnp.sqrt(2.0 * E) + h * F / jnp.sqrt(M)
        G = (F + jnp.sqrt(c**2 / M + k) * root2E) / M + 1e-300
        s = jnp.array([1.0, -1.0])
        half = 0.5 * sc.damper.d

        def reach(ell, slope):
            # first positive root of ell + slope u - G u^2 / 2 (ell >= 0), without cancellation
            ell = jnp.maximum(ell, 0.0)
            root = jnp.sqrt(slope**2 + 2.0 * G * ell)
            return jnp.where(slope > 0, (slope + root) / G, 2.0 * ell / jnp.maximum(root - slope, 1e-300))

        l0 = half - s * (y0[2] - y0[0])
        l1 = half - s * (y1[2] - y1[0])
        u0 = reach(l0, -s * (y0[3] - y0[1]))
        u1 = reach(l1, s * (y1[3] - y1[1]))
        return l0, l1, u0, u1

    def contact_force(self, y, r):
        """Compressive contact force (>= 0 when clamped) and the wall sign in regime r."""
        law = self.scene.damper.contact
        s = jnp.asarray(_SIGN)[r]
        delta = s * (y[2] - y[0]) - 0.5 * self.scene.damper.d
        ddelta = s * (y[3] - y[1])
        if isinstance(law, Restitution):
            return jnp.zeros(()), s, delta, ddelta
        F = unclamped(law).force(self._depth(delta), ddelta, self.scene.m)
        return jnp.where(r == FREE, 0.0, F), s, delta, ddelta

    def _depth(self, delta):
        """The penetration a contact regime's force sees. Kelvin-Voigt is linear, so the regime
        keeps its own smooth (linear) force past delta = 0, where the event ends it; clamping
        at 0 put a kink inside the step that crosses the contact's end, and the error control
        rejected steps down to ~1e-6 s at every contact's end (about 15 rejections a contact
        at rtol 1e-9) before the crossing step was accepted. Hunt-Crossley's delta^n needs
        the clamp."""
        return delta if isinstance(unclamped(self.scene.damper.contact), KelvinVoigt) else jnp.maximum(delta, 0.0)

    def potential(self, y, r):
        law = self.scene.damper.contact
        _, s, delta, _ = self.contact_force(y, r)
        if isinstance(law, Restitution):
            return jnp.zeros(())
        return jnp.where(r == FREE, 0.0, law.potential(self._depth(delta), self.scene.m))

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
            dV = jax.grad(lambda dl: law.potential(dl, m))(self._depth(delta))
            elastic = jnp.where(r == FREE, 0.0, dV)
        diss_contact = (F - elastic) * ddelta
        e_s = 0.5 * M * (y[1] ** 2 + st.omega**2 * y[0] ** 2)
        return jnp.stack(
            [y[1], a1, y[3], a2, st.c * y[1] ** 2, diss_contact, f_ext * y[1], y[0] ** 2, e_s]
        )


class _BracketState(eqx.Module):
    lower: jax.Array
    upper: jax.Array
    neg_lower: jax.Array  # sign of the watched value at `lower`
    leaf: jax.Array  # which event's value is root-found (the first that changes sign)
    step: jax.Array  # size of the last update
    f: jax.Array


class _BracketedNewton(optx.AbstractRootFinder):
    """Newton on the event's value over diffrax's dense output, kept inside the bracket
    [lower, upper] (the step over which the sign changed) and falling back to bisection where
    a Newton step would leave it (Numerical Recipes' rtsafe). optimistix's plain Newton, which
    diffrax's events use by default, starts at the step's end and can walk off a curved guard:
    on the reference scene at rtol 1e-3 (0.1 s free-flight steps over a shallow re-contact)
    it ran out of iterations, and the segment failed. Its derivative is the implicit-function
    one of `optx.root_find`, whatever the iterations were. The values of events that did not
    trigger are zero (diffrax's convention), so the first value that changes sign over the
    bracket is the one solved."""

    rtol: float
    atol: float
    norm = staticmethod(optx.max_norm)

    def _value(self, fn, y, args, leaf):
        out, aux = fn(y, args)
        vals = jnp.stack([jnp.asarray(v, jnp.float64) for v in jax.tree.leaves(out)])
        return vals[leaf], vals, aux

    def init(self, fn, y, args, options, f_struct, aux_struct, tags):
        lo = jnp.asarray(options["lower"], jnp.float64)
        hi = jnp.asarray(options["upper"], jnp.float64)
        _, v_lo, _ = self._value(fn, lo, args, 0)
        _, v_hi, _ = self._value(fn, hi, args, 0)
        change = (v_lo < 0) != (v_hi < 0)
        leaf = jnp.argmax(change)
        return _BracketState(lo, hi, v_lo[leaf] < 0, leaf, jnp.asarray(jnp.inf), jnp.asarray(jnp.inf))

    def step(self, fn, y, args, options, state, tags):
        def value(t):
            v, _, aux = self._value(fn, t, args, state.leaf)
            return v, aux

        f, df, aux = jax.jvp(value, (y,), (jnp.ones_like(y),), has_aux=True)
        same = (f < 0) == state.neg_lower
        lo = jnp.where(same, y, state.lower)
        hi = jnp.where(same, state.upper, y)
        y_newton = y - f / jnp.where(df != 0, df, 1.0)
        inside = (df != 0) & (y_newton > lo) & (y_newton < hi)
        y_new = jnp.where(inside, y_newton, 0.5 * (lo + hi))
        y_new = jnp.where(f == 0, y, y_new)
        return y_new, _BracketState(lo, hi, state.neg_lower, state.leaf, jnp.abs(y_new - y), f), aux

    def terminate(self, fn, y, args, options, state, tags):
        scale = self.atol + self.rtol * jnp.abs(y)
        # optimistix's Newton's test (a small update and |f| < atol), or a bracket collapsed to
        # round-off (where |f| cannot get below atol). A bracket of the tolerance's width is
        # not enough: at one event of the reference scene it stopped with |f| = 2.4e-14, above
        # atol, 1.3e-13 s from optimistix's Newton root
        tiny = 8 * jnp.finfo(jnp.float64).eps * jnp.maximum(jnp.abs(y), 1e-300)
        done = ((state.step < scale) & (jnp.abs(state.f) < self.atol)) | (state.upper - state.lower <= tiny) | (state.f == 0)
        return done, optx.RESULTS.successful

    def postprocess(self, fn, y, aux, args, options, state, tags, result):
        return y, aux, {}


class _GuardedController(diffrax.AbstractAdaptiveStepSizeController):
    r"""A PID controller that also rejects free-flight steps which could step over a contact.

    diffrax sees an event only as a sign change of the guard between step ends, so a contact
    that begins and ends inside one step is lost. In free flight the impact mass coasts
    ($\ddot x_2 = 0$) and the free-flight guard of wall s, $\ell_s = d/2 - s(x_2 - x_1)$,
    has $|\ddot\ell_s| = |\ddot x_1| \le G$ with

    $$G = \big(F_{\max} + \sqrt{c^2/M + k}\,\sqrt{2E_{\max}}\big)/M,$$

    $E = \tfrac12(M v_1^2 + k x_1^2)$ (Cauchy-Schwarz on $c|v_1| + k|x_1|$), $F_{\max}$ the
    forcing's bound over the step (`AbstractForcing.bound`) and
    $\sqrt{2E_{\max}} = \sqrt{2E} + hF_{\max}/\sqrt M$ with $E$ the larger end energy: in
    free flight $\dot E = F v_1 - c v_1^2 \le F_{\max}\sqrt{2E/M}$, so $\sqrt{2E}$ grows by
    at most $F_{\max}/\sqrt M$ per second from $t_0$. (Before, $E_{\max}$ was
    $E + 2hF_{\max}\sqrt{2E/M}$, first order in the step: below the bound where the structure is
    nearly at rest at both ends, $\sqrt{2E/M} < hF_{\max}/(2M)$.) The check is rigorous where
    $F_{\max}$ is a true bound: `NoForcing`, `Harmonic`, a `TimeFunction` given `bound=`; for a
    `TimeFunction` without one it is a heuristic (the default bound samples $|F|$ at three
    points of the step). Taylor's theorem from each end
    then keeps $\ell_s > 0$ within $u_0$ of the start and within $u_1$ of the end, the first
    positive roots of $\ell + \ell' u - G u^2/2$ (forwards from $t_0$, backwards from $t_1$):
    a step with both ends outside the wall and $u_0 + u_1 \ge h$ cannot contain a contact. A
    step that fails this is rejected and retried with $\max(u_0, h/2)$. A step whose end has
    crossed is left to the event, whose root finder keeps to the step (`_BracketedNewton`),
    unless it went past the root by more than the start's height ($\ell_1 < -\ell_0$): then
    it is retried with 1.5 times the linear estimate of the crossing time: the event time is
    found on the dense output, one order less accurate than the step's end, and Newton starts
    at the step's end, so a crossing step that ends near its root is both the more accurate
    and the cheaper to solve. (Its effect on scene 1's RMS error is below that scene's
    conditioning floor, ~1e-11: event times perturbed by 1e-14 s at the first impact move by
    1e-8 s by the last.)
    This replaces a fixed step bound in free flight (the old `dtmax="auto"`, a tenth of the
    contact period everywhere: 10^4 steps over the reference scene's 20 s) by one that binds
    only near a wall. Guard values within `ell_floor` of zero count as at the wall. Step
    decisions carry no gradient, as in diffrax's PID controller.
    """

    pid: diffrax.PIDController
    system: object
    dt_contact: object = None  # step bound inside contact regimes (None: none)
    dt_free: object = None  # step bound in free flight (None: none)
    ell_floor: object = 0.0  # guard values below this count as at the wall

    @property
    def rtol(self):
        return self.pid.rtol

    @property
    def atol(self):
        return self.pid.atol

    @property
    def norm(self):
        return self.pid.norm

    def wrap(self, direction):
        return eqx.tree_at(lambda c: c.pid, self, self.pid.wrap(direction))

    def _bound(self, r):
        return jnp.where(r == FREE, jnp.inf if self.dt_free is None else self.dt_free,
                         jnp.inf if self.dt_contact is None else self.dt_contact)

    def init(self, terms, t0, t1, y0, dt0, args, func, error_order):
        t_next, state = self.pid.init(terms, t0, t1, y0, dt0, args, func, error_order)
        return t0 + jnp.minimum(t_next - t0, self._bound(args[0])), state

    def adapt_step_size(self, t0, t1, y0, y1_candidate, args, y_error, error_order, controller_state):
        keep, next_t0, next_t1, jump, state, result = self.pid.adapt_step_size(
            t0, t1, y0, y1_candidate, args, y_error, error_order, controller_state)
        r = args[0]
        h = t1 - t0
        l0, l1, u0, u1 = jax.lax.stop_gradient(self.system.free_reach(t0, t1, y0, y1_candidate))
        # a contact could hide inside the step (a start at the wall, as after a contact, is
        # checked; an end within round-off of it is left alone, or a mass coasting along the
        # wall would be rejected without end)
        dip = (l0 > -self.ell_floor) & (l1 > self.ell_floor) & (u0 + u1 < h)
        # crossed, and past the root by more than the start's height (a start within round-off
        # of the wall is not retried: the root is at the start, and retries would never end)
        deep = (l0 > self.ell_floor) & (l1 < -l0)
        retry = jnp.where(dip, jnp.maximum(u0, 0.5 * h), jnp.where(deep, 1.5 * h * l0 / (l0 - l1), jnp.inf))
        unsafe = jnp.any(dip | deep) & (r == FREE) & keep
        keep_step = keep & ~unsafe
        dt = jnp.where(unsafe, jnp.min(retry), next_t1 - next_t0)
        dt = jax.lax.stop_gradient(jnp.minimum(dt, self._bound(r)))
        next_t0 = jnp.where(keep_step, t1, t0)
        state = jax.tree.map(lambda new, old: jnp.where(unsafe, old, new), state, controller_state)
        return keep_step, next_t0, next_t0 + dt, jump, state, result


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
      2 pi/(omega1 sqrt(1 + mu)) inside contacts for the Kelvin-Voigt family, and no bound in
      free flight or for the other laws; a number bounds every step; `None` is no bound.
      Events are seen only as sign changes between step ends, so a contact that starts and
      ends inside one free-flight step would be missed: every free-flight step is therefore
      checked against a curvature bound on the guard and rejected if a contact could hide in
      it (`_GuardedController`), whatever `dtmax` is; the check is rigorous for no forcing,
      `Harmonic` and a `TimeFunction` given `bound=`, and a heuristic for a `TimeFunction`
      without one (see `TimeFunction`). Before that check, `dtmax="auto"`
      bounded free flight too, at 10^4 steps over the reference scene's 20 s. With heavy
      contact damping (zeta1 >= 0.5) a clamped contact releases while still penetrated and
      touches again within a fraction of the contact period; that is caught by watching
      guards that start a segment at zero (`run`). The exact route's graze check has neither
      gap.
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
    throw: bool = eqx.field(static=True, default=True)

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
        inner = unclamped(scene.damper.contact)
        if not isinstance(inner, KelvinVoigt):
            return None
        return 0.1 * 2 * jnp.pi / (inner.omega1 * jnp.sqrt(1.0 + scene.damper.mu))

    def supports(self, scene):
        if not isinstance(scene.structure, SDOF):
            return (f"the hybrid route handles SDOF structures; {scene.structure.label} runs on the exact route "
                    "(Kelvin-Voigt or restitution contact)")
        d = scene.damper.d
        if isinstance(scene.damper.contact, KelvinVoigt) and not isinstance(d, jax.core.Tracer) and float(d) == 0.0:
            # both walls at y = 0 with the linear law: a switch at every zero of y, and from y = 0
            # with equal velocities the event logic left the mass coasting, a wrong trajectory
            return ("the hybrid route needs a clearance d > 0 with the Kelvin-Voigt law (at d = 0 it is "
                    "the linear limit, one linear system, which the exact route solves)")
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
            t1, result = record(self.throw, t1, RESULTS.successful, r0 != FREE, RESULTS.initial_penetration,
                                "The initial state penetrates a wall (|x2 - x1| > d/2), "
                                "which the rigid-wall restitution rule cannot start from.")
            r0 = jnp.asarray(FREE)
        else:
            result = RESULTS.successful
        if restitution:
            reset = restitution_matrix(scene.damper.mu, law.alpha, y0.shape[0])
        target = jnp.array([[RIGHT, LEFT], [FREE, FREE], [FREE, FREE]])

        term = diffrax.ODETerm(lambda t, y, a: system(t, y, a[0]))
        scale0 = 0.5 * scene.damper.d + jnp.abs(scene.initial.v1 - scene.initial.v2) / scene.structure.omega + 1e-300
        tau = 1e-6 * 2 * jnp.pi / scene.structure.omega
        if isinstance(self.dtmax, str):
            dt_free, dt_contact = None, self.step_bound(scene)
        else:
            dt_free = dt_contact = self.dtmax
        pid = diffrax.PIDController(rtol=self.rtol, atol=self.atol, step_ts=scene.forcing.knots())
        controller = _GuardedController(pid, system,
                                        dt_contact=dt_contact, dt_free=dt_free, ell_floor=1e-10 * scale0)
        root = _BracketedNewton(rtol=self.root_rtol, atol=self.root_atol)

        # A guard that starts a segment at zero and rising (a clamped contact released by its
        # force while still penetrated) is watched as (l(t) - l(t0)) max(1, tau/(t - t0))
        # instead: the same roots after t0, but none at t0 itself and a positive start value
        # l'(t0) tau, so that a re-contact inside the first step (l back to <= 0 before the step
        # ends) is a sign change too. With l itself, diffrax compares sign(0) with the step end
        # and the re-contact is lost (experiments/stability_map.py: whole sticking phases missed
        # at zeta1 >= 0.5). Beyond tau (1e-6 of the structure's period) the watched function is
        # l - l(t0), with the scale the root finder's |f| < atol test expects.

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
        t1, result = record(
            self.throw, t1, result, any_failed, RESULTS.segment_failed,
            "Hybrid route: a segment solve failed (step limit or divergence). Raise "
            "Hybrid(max_steps=...), loosen rtol/atol, or use an implicit solver such as "
            "diffrax.Kvaerno5() for a stiff contact.",
        )
        t1, result = record(
            self.throw, t1, result, ~done, RESULTS.max_segments_reached,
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
        return self.finish(Trajectory(
            ts=ts, x1=Y[:, 0], v1=Y[:, 1], x2=Y[:, 2], v2=Y[:, 3], impacts=impacts, energy=energy,
            int_x1_sq=int_x1, int_energy=int_e, t1=t1, n_events=jnp.sum(valid), int_energy_ts=Y[:, 8],
        ), result)


