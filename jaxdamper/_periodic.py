r"""Steady states of a harmonically forced scene: periodic orbits by shooting, Floquet multipliers.

A periodic orbit of period $T = 2\pi k/\Omega$ (the forcing period, or $k$ of them for a
subharmonic) is a fixed point of the stroboscopic map $z \mapsto \Phi_T(z)$, with
$z = (x_1, \dot x_1, x_2, \dot x_2)$ at $t = 0$ (the forcing's phase at $t = 0$ is the scene's).
Newton's method solves $\Phi_T(z) - z = 0$ with the Jacobian $J = \partial\Phi_T/\partial z$ by
forward-mode differentiation of the route. On the exact route the switching times are
differentiated by the implicit function theorem, so $J$ is the true monodromy matrix, saltation
at every switch included, and its eigenvalues are the Floquet multipliers.

With no impact in the orbit the impact mass coasts: $(x_2, \dot x_2)$ contribute a Jordan block
at multiplier 1 (the mass rests anywhere in the clearance). Newton then takes least-squares
steps, the resting place is kept from the guess, and those two multipliers are reported but
left out of `stable` (they are neutral, not unstable).
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._model import FREE, H, U, V1, W, linear_model
from ._routes.base import AbstractRoute
from ._routes.exact import Exact, forms_read
from ._routes.exact._tables import _MAX_LEVELS
from ._scene import SDOF, Harmonic, Scene
from ._simulate import _checked


class PeriodicOrbitError(RuntimeError):
    """A steady state could not be found; the message names the cause and the fix."""


# ---------------------------------------------------------------------------- the period map
def _scene_at(scene: Scene, z, Omega, T):
    return eqx.tree_at(
        lambda s: (s.initial.x1, s.initial.v1, s.initial.x2, s.initial.v2, s.t1, s.forcing.Omega),
        scene,
        (z[0], z[1], z[2], z[3], T, Omega),
    )


def _accel_x1(scene: Scene, zs, ts):
    """$\\ddot x_1$ at states `zs` (N, 4) and times `ts`: the regime's vector field, the regime
    read from the state by the model's own guards (contact on a wall while both pieces of its
    free-flight guard are positive)."""
    model = linear_model(scene)
    f = scene.forcing
    amp = f.F / scene.structure.M
    ph = f.Omega * ts + f.phase
    n = model.n
    zf = jnp.zeros((zs.shape[0], n)).at[:, :4].set(zs).at[:, H].set(0.5 * scene.damper.d)
    zf = zf.at[:, U].set(amp * jnp.cos(ph)).at[:, W].set(amp * jnp.sin(ph))
    regime = jnp.zeros(zs.shape[0], dtype=jnp.int32)
    for wall, guard in ((1, 0), (2, 1)):
        vals = jnp.einsum("pn,tn->tp", model.pieces[FREE, guard], zf)
        regime = jnp.where(jnp.min(vals, axis=-1) > 0, wall, regime)
    dz = jnp.einsum("tij,tj->ti", model.A[regime], zf)
    return dz[:, V1]


def _orbit_reads(tr):
    """What the period map reads of a trajectory: the states, the impacts, the RMS and the
    switch count (so its exact route integrates x1^2 alone: `_Problem.make`, `forms_read`)."""
    return tr.x1, tr.v1, tr.x2, tr.v2, tr.impacts, tr.rms_x1, tr.n_events


def _flow(route, scene, z, Omega, k, frac):
    """The orbit from `z` over one period, sampled at `frac * T` and at T (the last row)."""
    T = 2.0 * jnp.pi * k / Omega
    s = _scene_at(scene, z, Omega, T)
    ts = jnp.concatenate([frac * T, T[None]])
    x1, v1, x2, v2, imp, rms, n_events = _orbit_reads(route.run(_checked(s), ts))
    zs = jnp.stack([x1, v1, x2, v2], axis=-1)
    entered = imp.valid & (imp.t_start > 0)  # contacts begun inside (0, T]: one per contact per period
    aux = dict(
        zs=zs[:-1],
        a1=_accel_x1(s, zs[:-1], ts[:-1]),
        ts=ts[:-1],
        rms=rms,
        contacts=jnp.sum(entered),
        t_impact=jnp.where(entered, imp.t_start, -1.0),
        speed_impact=jnp.where(entered, jnp.abs(imp.v_rel_before), jnp.inf),
        n_events=n_events,
        T=T,
    )
    return zs[-1], aux


@eqx.filter_jit
def _flow_jit(route, scene, z, Omega, k, frac):
    return _flow(route, scene, z, Omega, k, frac)


@eqx.filter_jit
def _jac_jit(route, scene, z, Omega, k, frac):
    """(zT, dzT/dz, dzT/dOmega, aux) in one forward-mode pass with five tangents."""
    def f(z, Om):
        zT, aux = _flow(route, scene, z, Om, k, frac)
        return (zT, aux["zs"][:, 0]), (zT, aux)

    ((J, dOm), (dx_dz, dx_dOm)), (zT, aux) = jax.jacfwd(f, argnums=(0, 1), has_aux=True)(z, Omega)
    aux = dict(aux, dx1_dz=dx_dz, dx1_dOmega=dx_dOm)  # x1 at the samples against z and Omega
    return zT, J, dOm, aux


# ---------------------------------------------------------------------------- the problem
@dataclasses.dataclass
class _Problem:
    """A forced scene prepared for shooting: its route (sized for one period), subharmonic order
    and sampling, the scales of the residual. Host-side; the jitted work is `_flow_jit`/`_jac_jit`."""

    scene: Scene
    route: AbstractRoute
    k: int
    frac: jnp.ndarray

    @classmethod
    def make(cls, scene: Scene, route=None, subharmonic: int = 1, samples: int = 64):
        if not isinstance(scene, Scene):
            raise TypeError(f"Argument `scene` must be a Scene, but is {type(scene).__name__}.")
        if not isinstance(scene.structure, SDOF):
            raise NotImplementedError(f"Steady states are computed for SDOF structures; this scene's is {scene.structure.label}.")
        if not isinstance(scene.forcing, Harmonic):
            raise ValueError(
                "A steady state needs harmonic forcing: the scene's `forcing` must be "
                f"Harmonic(F, Omega, phase), but is {type(scene.forcing).__name__}."
            )
        k = int(subharmonic)
        if k != subharmonic or k < 1:
            raise ValueError(f"Argument `subharmonic` must be an integer >= 1, but is {subharmonic!r}.")
        if route is None:
            route = Exact(max_events=32 * k)
        if not isinstance(route, AbstractRoute):
            raise TypeError(f"Argument `route` must be a route (Exact, Hybrid), but is {type(route).__name__}.")
        reason = route.supports(scene)
        if reason is not None:
            raise NotImplementedError(reason)
        # prepared for the period, not the scene's t1: the replay's tables sized to reach 8
        # periods (continuation to Omega/8 before they are grown, in `_call`)
        eight_periods = 16.0 * math.pi * k / float(scene.forcing.Omega)
        route = route.prepare(eqx.tree_at(lambda s: s.t1, scene, eight_periods))
        from ._routes.hybrid import Hybrid

        if not isinstance(route, (Exact, Hybrid)):
            raise NotImplementedError(
                f"Steady states need a route with forward-mode derivatives, Exact or Hybrid, not "
                f"{type(route).__name__}."
            )
        if isinstance(route, Exact) and route.forms is None:  # the one integral the map reads
            route = dataclasses.replace(route, forms=forms_read(_orbit_reads))
        if isinstance(route, Hybrid):  # a diffrax route: the Jacobian is taken in forward mode
            import diffrax

            route = dataclasses.replace(route, adjoint=diffrax.ForwardMode())
        frac = jnp.linspace(0.0, 1.0, int(samples) * k + 1)[:-1]
        return cls(scene, route, k, frac)

    @property
    def Omega(self):
        return float(self.scene.forcing.Omega)

    def with_Omega(self, Omega):
        return dataclasses.replace(self, scene=eqx.tree_at(lambda s: s.forcing.Omega, self.scene,
                                                           jnp.asarray(float(Omega))))

    def _call(self, fn, z, Omega, frac=None):
        frac = self.frac if frac is None else frac
        while True:
            try:
                return fn(self.route, self.scene, jnp.asarray(z, dtype=jnp.float64),
                          jnp.asarray(Omega, dtype=jnp.float64), self.k, frac)
            except Exception as err:  # noqa: BLE001 - the route's traced checks raise at run time
                if ("tables reach" in str(err) and isinstance(self.route, Exact)
                        and self.route.table_levels < _MAX_LEVELS):
                    # a period longer than the replay's tables reach (a lower Omega): one more level
                    self.route = dataclasses.replace(self.route, levels=self.route.table_levels + 1)
                    continue
                if "max_events" in str(err) and isinstance(self.route, Exact) and self.route.events < 4096:
                    # more switches per period than the buffer holds: grow it and retry
                    self.route = dataclasses.replace(self.route, max_events=2 * self.route.events)
                    continue
                if "max_events" in str(err):
                    raise PeriodicOrbitError(
                        f"More than {self.route.events} switches in one period at Omega = "
                        f"{float(Omega):.6g}: a chattering sequence (the impact mass settles on a "
                        "wall). Use a Kelvin-Voigt contact for this scene, or change the guess."
                    ) from err
                raise

    def flow(self, z, Omega=None, frac=None):
        zT, aux = self._call(_flow_jit, z, self.Omega if Omega is None else Omega, frac)
        return np.asarray(zT), jax.tree_util.tree_map(np.asarray, aux)

    def jac(self, z, Omega=None, frac=None):
        zT, J, dOm, aux = self._call(_jac_jit, z, self.Omega if Omega is None else Omega, frac)
        return np.asarray(zT), np.asarray(J), np.asarray(dOm), jax.tree_util.tree_map(np.asarray, aux)

    def scale(self, z, Omega=None):
        """Per-component scales of the state: a length L and a velocity L * Omega."""
        Om = self.Omega if Omega is None else float(Omega)
        st = self.scene.structure
        F = abs(float(self.scene.forcing.F))
        L = max(F / (float(st.M) * max(float(st.omega) ** 2, Om**2)), 0.5 * float(self.scene.damper.d),
                float(np.max(np.abs(np.asarray(z)[[0, 2]]))), 1e-300)
        return np.array([L, L * Om, L, L * Om])


# ---------------------------------------------------------------------------- the result
@dataclasses.dataclass(frozen=True)
class SteadyState:
    r"""A periodic orbit of a harmonically forced scene.

    - `state0`: $(x_1, \dot x_1, x_2, \dot x_2)$ at $t = 0$, the start of the period (the
      forcing's phase there is the scene's).
    - `Omega`, `period`: the forcing frequency and the orbit's period $2\pi k/\Omega$.
    - `subharmonic`: $k$.
    - `amplitude_x1`, `t_amplitude`: $\max_t |x_1(t)|$ over the orbit and where it is reached (a
      zero of $\dot x_1$ solved by Newton on the exact flow, or an impact time).
    - `rms_x1`: $\sqrt{\frac1T\int_0^T x_1^2\,dt}$, exact on the exact route.
    - `impacts_per_period`: contacts begun in one period.
    - `multipliers`: Floquet multipliers, the eigenvalues of `monodromy`, largest modulus first.
    - `neutral`: which multipliers are the coasting impact mass's pair at 1 (an orbit without
      impacts); they do not count against `stable`.
    - `stable`: every other multiplier strictly inside the unit circle.
    - `residual`: $\|\Phi_T(z) - z\|_\infty$ scaled by (L, L Omega, L, L Omega), L the orbit's size.
    - `min_impact_speed`: the smallest approach speed $|\dot y|$ of the period's contacts (inf
      without one); near zero the orbit grazes.
    - `free_margin`: $1 - \max|y|/(d/2)$ over the sampled free flight; near zero a free-flight
      extremum of $y$ touches a wall (a grazing).
    - `newton_iterations`: Newton steps taken.
    """

    state0: np.ndarray
    Omega: float
    period: float
    subharmonic: int
    amplitude_x1: float
    t_amplitude: float
    rms_x1: float
    impacts_per_period: int
    multipliers: np.ndarray
    neutral: np.ndarray
    stable: bool
    residual: float
    min_impact_speed: float
    free_margin: float
    newton_iterations: int
    monodromy: np.ndarray
    dPhi_dOmega: np.ndarray

    def as_dict(self) -> dict:
        """The `jaxdamper steady --json` object."""
        x1, v1, x2, v2 = (float(v) for v in self.state0)
        return {
            "Omega": self.Omega,
            "period": self.period,
            "subharmonic": self.subharmonic,
            "state0": {"x1": x1, "v1": v1, "x2": x2, "v2": v2},
            "amplitude_x1": self.amplitude_x1,
            "t_amplitude": self.t_amplitude,
            "rms_x1": self.rms_x1,
            "impacts_per_period": self.impacts_per_period,
            "multipliers": [[float(m.real), float(m.imag)] for m in self.multipliers],
            "neutral": [bool(b) for b in self.neutral],
            "stable": self.stable,
            "residual": self.residual,
            "min_impact_speed": None if math.isinf(self.min_impact_speed) else self.min_impact_speed,
            "free_margin": self.free_margin,
            "newton_iterations": self.newton_iterations,
        }


def _multipliers(J, contacts, floating=True):
    lam = np.linalg.eigvals(J)
    lam = lam[np.argsort(-np.abs(lam), kind="stable")]
    neutral = np.zeros(lam.shape, bool)
    if contacts == 0 and floating:  # the coasting impact mass: a Jordan block at 1, split by round-off
        near = np.argsort(np.abs(lam - 1.0))[:2]
        neutral[near] = np.abs(lam[near] - 1.0) < 1e-4
    stable = bool(np.all(np.abs(lam[~neutral]) < 1.0))
    return lam, neutral, stable


def _amplitude(prob: _Problem, z, Omega, aux):
    """max |x1| over the orbit: zeros of v1 bracketed by the samples, polished by Newton on the
    exact flow (v1' = the regime's x1 acceleration), and the impact times."""
    ts, zs, a1 = aux["ts"], aux["zs"], aux["a1"]
    T = float(aux["T"])
    x1, v1 = zs[:, 0], zs[:, 1]
    tt = np.append(ts, T)
    vv = np.append(v1, v1[0])  # periodic: the sample after the last is the first
    xx = np.append(x1, x1[0])
    sign_change = np.nonzero(vv[:-1] * vv[1:] <= 0)[0]
    impact_t = aux["t_impact"][aux["t_impact"] > 0]
    best = int(np.argmax(np.abs(x1)))
    amp, t_amp = float(abs(x1[best])), float(ts[best])
    if len(sign_change) == 0 and len(impact_t) == 0:
        return amp, t_amp
    order = sign_change[np.argsort(-np.maximum(np.abs(xx[sign_change]), np.abs(xx[sign_change + 1])))]
    cand = order[:6]
    lo, hi = tt[cand], tt[cand + 1]
    # start: the root of v1's cubic Hermite interpolant on the bracket (v1 and its rate, the
    # regime's acceleration, at both ends): within ~(T/samples)^4 of the zero
    aa = np.append(a1, a1[0])
    h = hi - lo
    p0, p1, m0, m1 = vv[cand], vv[cand + 1], aa[cand] * h, aa[cand + 1] * h
    dv = p1 - p0
    u = np.clip(np.where(dv != 0, -p0 / np.where(dv != 0, dv, 1.0), 0.5), 0.0, 1.0)
    for _ in range(8):
        h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
        val = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1
        der = (6 * u**2 - 6 * u) * p0 + (3 * u**2 - 4 * u + 1) * m0 + (-6 * u**2 + 6 * u) * p1 + (3 * u**2 - 2 * u) * m1
        u = np.clip(u - np.where(der != 0, val / np.where(der != 0, der, 1.0), 0.0), 0.0, 1.0)
    t = lo + u * h
    n_c, n_i = len(t), len(impact_t)
    N = prob.frac.shape[0]
    frac = np.asarray(prob.frac).copy()
    for _ in range(5):
        # Newton on the exact flow, from the Hermite root (within ~1e-7 T of the zero)
        frac[:n_c] = t / T
        frac[n_c:n_c + n_i] = impact_t / T
        _, a = prob.flow(z, Omega, jnp.asarray(frac[:N]))
        v, acc = a["zs"][:n_c, 1], a["a1"][:n_c]
        step = np.where(acc != 0, v / np.where(acc != 0, acc, 1.0), 0.0)
        vals, times = a["zs"][:n_c + n_i, 0].copy(), np.concatenate([t, impact_t])
        if np.all(np.abs(step) <= 1e-6 * T):
            # the last Newton step by Taylor's theorem instead of another evaluation: at
            # t - v1/a1, x1 = x1(t) - v1^2/(2 a1) + O(step^3), and (Omega step)^3 <= 2.5e-16
            vals[:n_c] -= 0.5 * v * step
            times[:n_c] = np.clip(t - step, lo, hi)
            break
        t = np.clip(t - step, lo, hi)
    j = int(np.argmax(np.abs(vals)))
    if abs(vals[j]) >= amp:
        amp, t_amp = float(abs(vals[j])), float(times[j])
    return amp, t_amp


def _free_margin(prob: _Problem, aux):
    half = 0.5 * float(prob.scene.damper.d)
    zs = aux["zs"]
    y = np.abs(zs[:, 2] - zs[:, 0])
    free = y <= half
    if half <= 0 or not np.any(free):
        return 0.0
    return float(1.0 - np.max(y[free]) / half)


def _steady_from(prob: _Problem, z, Omega, J, dOm, aux, zT, iterations) -> SteadyState:
    contacts = int(aux["contacts"])
    lam, neutral, stable = _multipliers(J, contacts, float(prob.scene.damper.d) > 0)
    amp, t_amp = _amplitude(prob, z, Omega, aux)
    sc = prob.scale(z, Omega)
    return SteadyState(
        state0=np.asarray(z, float),
        Omega=float(Omega),
        period=float(aux["T"]),
        subharmonic=prob.k,
        amplitude_x1=amp,
        t_amplitude=t_amp,
        rms_x1=float(aux["rms"]),
        impacts_per_period=contacts,
        multipliers=lam,
        neutral=neutral,
        stable=stable,
        residual=float(np.max(np.abs(zT - z) / sc)),
        min_impact_speed=float(np.min(aux["speed_impact"])) if contacts else math.inf,
        free_margin=_free_margin(prob, aux),
        newton_iterations=iterations,
        monodromy=J,
        dPhi_dOmega=dOm,
    )


# ---------------------------------------------------------------------------- shooting
def _settle(prob: _Problem, z, Omega, periods, tol=1e-3):
    """Iterate the period map (the transient) until it changes by less than `tol` (scaled)."""
    for _ in range(int(periods)):
        zT, _ = prob.flow(z, Omega)
        change = np.max(np.abs(zT - z) / prob.scale(zT, Omega))
        z = zT
        if change < tol:
            break
    return z


def _newton(prob: _Problem, z, Omega, tol, max_iter):
    """Damped Newton on Phi_T(z) - z = 0 with least-squares steps. Returns (z, zT, J, dOm, aux,
    iterations) or raises PeriodicOrbitError with the cause. The full step is tried with the
    Jacobian evaluation that the next iterate needs anyway; only a rejected step costs extra
    (forward-only) evaluations while it is halved."""
    history = []

    def evaluate(z):
        zT, J, dOm, aux = prob.jac(z, Omega)
        rn = float(np.max(np.abs((zT - z) / prob.scale(z, Omega))))
        return zT, J, dOm, aux, rn

    zT, J, dOm, aux, rn = evaluate(z)
    for it in range(max_iter + 1):
        history.append((rn, int(aux["contacts"]), float(np.min(aux["speed_impact"]))))
        if not np.isfinite(rn):
            raise PeriodicOrbitError(
                f"The period map returned a non-finite state at Omega = {Omega:.6g}; the guess is "
                "outside the scene's valid range."
            )
        if rn <= tol:
            return z, zT, J, dOm, aux, it
        if it == max_iter:
            break
        sc = prob.scale(z, Omega)
        A = (J - np.eye(4)) * (1.0 / sc)[:, None] * sc[None, :]  # scaled: A dz_s = -r
        dz = np.linalg.lstsq(A, -(zT - z) / sc, rcond=1e-12)[0] * sc
        new = evaluate(z + dz)
        if np.isfinite(new[-1]) and new[-1] < (1.0 - 1e-4) * rn:
            z = z + dz
            zT, J, dOm, aux, rn = new
            continue
        lam = 0.5
        for _ in range(9):
            z_try = z + lam * dz
            zT_try, _ = prob.flow(z_try, Omega)
            r_try = float(np.max(np.abs((zT_try - z_try) / prob.scale(z_try, Omega))))
            if np.isfinite(r_try) and r_try < (1.0 - 1e-4 * lam) * rn:
                break
            lam *= 0.5
        else:
            break
        z = z_try
        zT, J, dOm, aux, rn = evaluate(z)
    raise PeriodicOrbitError(_diagnose(prob, Omega, history, J))


def _diagnose(prob, Omega, history, J):
    rn, contacts, speed = history[-1]
    counts = {h[1] for h in history[-4:]}
    where = f"at Omega = {Omega:.6g} (residual {rn:.2e} after {len(history) - 1} Newton steps)"
    vscale = prob.scale(np.zeros(4), Omega)[1]
    if (len(counts) > 1 and rn < 0.05) or (contacts and speed < 1e-4 * vscale):
        return (
            f"No steady state found {where}: the iterates change their number of impacts per "
            f"period ({sorted(counts)}), so the orbit grazes a wall, where the period map is not "
            "smooth. Step Omega away from the grazing, or follow the branch with "
            "jd.frequency_response, which reports the grazing."
        )
    sv = np.linalg.svd(J - np.eye(4), compute_uv=False)
    if contacts and sv[-1] < 1e-8 * sv[0]:
        return (
            f"No steady state found {where}: the Jacobian of the shooting equations is singular "
            "(a Floquet multiplier at +1: a saddle-node, the fold of a frequency-response curve). "
            "Follow the branch through the fold with jd.frequency_response."
        )
    return (
        f"No steady state found {where}: there is no periodic orbit near the guess (the "
        "transient may be quasi-periodic or chaotic here, or settle slowly). Pass a longer "
        "`settle=`, a `guess=` from a neighbouring Omega, or `subharmonic=` for a longer period."
    )


def periodic(
    scene: Scene,
    *,
    subharmonic: int = 1,
    guess=None,
    settle: int = 200,
    route: AbstractRoute | None = None,
    tol: float = 1e-11,
    max_iter: int = 30,
    samples: int = 64,
) -> SteadyState:
    r"""The steady state (periodic orbit) of a harmonically forced scene, by shooting.

    Newton's method on the stroboscopic map $\Phi_T(z) - z = 0$, $T = 2\pi k/\Omega$, from
    `guess` or from the end of a transient of at most `settle` periods started at the scene's
    initial state (it stops early once the map changes by less than 1e-3 of the orbit's size).
    The Jacobian is the monodromy matrix, by forward-mode differentiation of the route (on the
    exact route, saltation included).

    **Arguments:**
    - `scene`: an SDOF `Scene` with `Harmonic` forcing (its `t1` is not used).
    - `subharmonic`: $k$, the orbit's period in forcing periods.
    - `guess`: a state $(x_1, \dot x_1, x_2, \dot x_2)$ at $t = 0$ to start Newton from.
    - `settle`: the most transient periods to run before Newton (ignored with `guess`).
    - `route`: by default `Exact(max_events=32 k)`, grown if a period needs more.
    - `tol`: the residual $\|\Phi_T(z) - z\|_\infty$ accepted, scaled by (L, L Omega, L, L Omega)
      with L the orbit's size (default 1e-11: float64 round-off of the exact route is about 1e-14).
    - `max_iter`: the most Newton steps.
    - `samples`: samples per forcing period used to bracket the extrema of $x_1$.

    **Returns:** a `SteadyState`. **Raises** `PeriodicOrbitError` naming the cause when Newton
    does not converge (no orbit near the guess, a grazing orbit, a fold, a chattering sequence).

    Example:
        >>> import jaxdamper as jd
        >>> scene = jd.io.reference_scene(forcing={"kind": "harmonic", "F": 0.2, "Omega": 5.0})
        >>> ss = jd.periodic(scene)
        >>> ss.residual < 1e-10
        True
    """
    prob = _Problem.make(scene, route, subharmonic, samples)
    return _solve(prob, guess, settle, tol, max_iter)


def _solve(prob: _Problem, guess, settle, tol, max_iter, Omega=None, start=None):
    Omega = prob.Omega if Omega is None else float(Omega)
    if guess is None:
        z = np.asarray(prob.scene.initial.as_array()) if start is None else np.asarray(start, float)
        z = _settle(prob, z, Omega, settle)
    else:
        z = np.asarray(guess, dtype=float).reshape(-1)
        if z.shape != (4,):
            raise ValueError(f"Argument `guess` must have shape (4,) (x1, v1, x2, v2), but has shape {z.shape}.")
    z, zT, J, dOm, aux, it = _newton(prob, z, Omega, tol, max_iter)
    return _steady_from(prob, z, Omega, J, dOm, aux, zT, it)


def steady_trajectory(scene: Scene, ss: SteadyState, *, n_save: int = 513, route=None):
    """The orbit of `ss` over one period as a `Trajectory` (for figures and metrics): the scene
    started from `ss.state0` at `ss.Omega` and simulated over `ss.period`."""
    from ._simulate import simulate

    z = jnp.asarray(ss.state0)
    s = _scene_at(scene, z, jnp.asarray(ss.Omega), jnp.asarray(ss.period))
    return simulate(s, route, n_save=n_save)
