r"""Design for forced response: the frequency-response peak and the white-noise variance.

**Gradients of a steady state.** A periodic orbit solves $G(z, p) = \Phi_T(z; p) - z = 0$;
by the implicit function theorem $dz^*/dp = -(J - I)^{-1}\,\partial\Phi_T/\partial p$, so a
design gradient never differentiates a transient. Its amplitude is $|x_1(t^*; z^*, p)|$ at the
extremum $t^*$, where $\dot x_1 = 0$: the envelope theorem lets $t^*$ stay fixed, and
$dA/dp = \operatorname{sign}(x_1^*)\,(\partial x_1^*/\partial p + \partial x_1^*/\partial z\;
dz^*/dp)$. The same with $\Omega$ for $p$ gives the slope of the frequency response.

**The peak over a band** (`frf-peak`): the frequency response is continued over the band, each
local maximum of the amplitude along a branch (and the band's ends) is located by a secant
solve of $dA/d\Omega = 0$, and the peak is the largest, normalised by the static deflection
$F/k$. At an interior maximum $dA/d\Omega = 0$, so again by the envelope theorem the peak's
gradient is $dA/dp$ at fixed $\Omega^*$. The peak is a maximum of smooth functions, not smooth
where two peaks are equal (the H-infinity optimum of a tuned mass damper is such a point), so
`minimise_peak` solves the epigraph problem $\min s$ s.t. $P_i(p) \le s$ by sequential
quadratic programming (Han-Powell: each step a QP over the local peaks' linearisations, a
damped-BFGS model of the Lagrangian's curvature, a line search on $\max_i P_i$).

**White noise** (`h2`): for a two-sided force spectral density $S_0$ (autocorrelation
$2\pi S_0\,\delta(\tau)$) the stationary variance of $x_1$ of the linear limit (d = 0,
unclamped Kelvin-Voigt) is $P_{11}$ of the Lyapunov equation $AP + PA^T + 2\pi S_0 bb^T = 0$,
reported as $\sigma_{x_1}^2 k^2/(\pi S_0\,\omega)$ (1/(2 zeta) for the bare structure).
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._continuation import frequency_response
from ._contact import KelvinVoigt
from ._scene import NoForcing
from ._model import RIGHT, linear_model
from ._optimise import OptimiseResult, _to_constrained, _to_unconstrained, get_params, set_params, start_bounds
from ._periodic import SteadyState, _amplitude, _flow, _newton, _Problem, _steady_from


# ---------------------------------------------------------------------------- sensitivities
@eqx.filter_jit
def _sens_jit(route, scene, z, Omega, k, frac, names, values):
    """d(zT, x1 at frac * T)/d(z, Omega, p) in one forward-mode pass."""
    def f(x):
        s = set_params(scene, dict(zip(names, x[5:])))
        zT, aux = _flow(route, s, x[:4], x[4], k, frac)
        return jnp.concatenate([zT, aux["zs"][:, 0]])

    x0 = jnp.concatenate([z, Omega[None], values])
    return f(x0), jax.jacfwd(f)(x0)


def steady_gradient(prob: _Problem, ss: SteadyState, names=()):
    """(dA/dOmega along the branch, {name: dA/dp at fixed Omega}) of the amplitude of `ss`."""
    names = tuple(names)
    if "d" in names and getattr(prob.route, "linear", False):
        raise ValueError("Parameter `d` cannot be differentiated on the linear limit (d = 0): the walls coincide.")
    frac = np.asarray(prob.frac).copy()
    frac[0] = ss.t_amplitude / ss.period
    if not names:  # the slope along the branch only: the period map's own Jacobian suffices
        zT, J, dOm, aux = prob.jac(ss.state0, ss.Omega, jnp.asarray(frac))
        dz = -np.linalg.lstsq(J - np.eye(4), dOm, rcond=1e-12)[0]
        sign = math.copysign(1.0, float(aux["zs"][0, 0]))
        return float(sign * (aux["dx1_dOmega"][0] + aux["dx1_dz"][0] @ dz)), {}
    values = jnp.stack([jnp.asarray(v, jnp.float64) for v in get_params(prob.scene, names).values()]) \
        if names else jnp.zeros(0)
    y, D = _sens_jit(prob.route, prob.scene, jnp.asarray(ss.state0), jnp.asarray(ss.Omega), prob.k,
                     jnp.asarray(frac), names, values)
    D = np.asarray(D)
    J, dPhi = D[:4, :4], D[:4, 4:]  # dzT/dz; dzT/d(Omega, p)
    dx = D[4, :]  # x1(t*) against (z, Omega, p)
    dz = -np.linalg.lstsq(J - np.eye(4), dPhi, rcond=1e-12)[0]  # dz*/d(Omega, p)
    sign = math.copysign(1.0, float(np.asarray(y)[4]))
    total = sign * (dx[4:] + dx[:4] @ dz)
    return float(total[0]), {n: float(total[1 + i]) for i, n in enumerate(names)}


# ---------------------------------------------------------------------------- the peak
class GapError(ValueError):
    """A frequency response with parts of the band where no periodic orbit was computed."""


@dataclasses.dataclass(frozen=True)
class Peak:
    """A local maximum of the frequency response: `Omega`, `amplitude_x1`, the normalised
    `value` (amplitude k/F), its `gradient` {name: d value/dp}, `branch`, and `at_band_end`."""

    Omega: float
    amplitude_x1: float
    value: float
    gradient: dict
    branch: int
    at_band_end: bool
    steady: SteadyState


def _static(scene):
    st = scene.structure
    return abs(float(scene.forcing.F)) / (float(st.M) * float(st.omega) ** 2)


def _solve_at(prob, W, guess, tol=1e-11):
    z, zT, J, dOm, aux, it = _newton(prob, guess, W, tol, 30)
    return _steady_from(prob, z, W, J, dOm, aux, zT, it)


def band_peaks(scene, band, names=(), *, n: int = 41, route=None, tol: float = 1e-11, stable_only: bool = False,
               fr=None, **fr_kwargs):
    """Every local maximum of the steady-state amplitude of x1 over the band [lo, hi], located
    by a secant solve of dA/dOmega = 0 between the continuation's points, with its gradient
    with respect to the named parameters (module docstring). Returns (peaks, frequency response).

    The peaks are those of the computed orbits, unstable ones included unless `stable_only`
    (then a peak at the end of a stable stretch sits at a bifurcation, and its gradient, taken at
    fixed Omega, leaves out the bifurcation's motion). Where the curve has `gaps()` (no periodic
    orbit found: quasi-periodic or chaotic motion there, or an unreached branch) the largest
    peak can understate the response: read it with them. `fr`: a frequency response of this
    scene over the band already computed (then `n` and the continuation's arguments are unused)."""
    lo, hi = (float(b) for b in band)
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"Argument `band` must be (lo, hi) with 0 < lo < hi, but is {band!r}.")
    if fr is None:
        fr = frequency_response(scene, np.linspace(lo, hi, n), route=route, **fr_kwargs)
    prob = _Problem.make(scene, route)
    static = _static(scene)
    peaks = []
    for b in np.unique(fr.branch):
        idx = np.nonzero(fr.branch == b)[0]
        if stable_only:
            idx = idx[fr.stable[idx]]
            if len(idx) == 0:
                continue
        W, Z = fr.Omega[idx], fr.states[idx]
        # the branch's points inside the band, with the band's edges solved exactly where the
        # branch crosses them: (Omega, amplitude, state, steady state or None, is an edge)
        seq = []
        for j in range(len(idx)):
            if j > 0:
                for e in (lo, hi):
                    if (W[j - 1] - e) * (W[j] - e) < 0:
                        try:
                            se = _solve_at(prob, e, Z[j - 1] if abs(W[j - 1] - e) < abs(W[j] - e) else Z[j], tol)
                        except Exception:  # noqa: BLE001 - no orbit exactly at the edge: skip it
                            continue
                        seq.append((e, se.amplitude_x1, se.state0, se, True))
            if lo <= W[j] <= hi:
                seq.append((W[j], fr.amplitude_x1[idx[j]], Z[j], None, W[j] in (lo, hi)))
        for j, (Wj, Aj, Zj, sj, edge) in enumerate(seq):
            left = seq[j - 1][1] if j > 0 else -np.inf
            right = seq[j + 1][1] if j + 1 < len(seq) else -np.inf
            if not (Aj >= left and Aj >= right):
                continue
            ss = sj if sj is not None else _solve_at(prob, float(Wj), Zj, tol)
            interior = not edge and 0 < j < len(seq) - 1
            if interior:
                ss = _refine_peak(prob, ss, seq[j - 1][0], seq[j + 1][0], Zj, tol)
            _, grad = steady_gradient(prob, ss, names)
            peaks.append(Peak(ss.Omega, ss.amplitude_x1, ss.amplitude_x1 / static,
                              {k_: g / static for k_, g in grad.items()}, int(b), not interior, ss))
    peaks.sort(key=lambda p: p.Omega)
    return peaks, fr


def _refine_peak(prob, ss, W_left, W_right, guess, tol, max_iter=12):
    """Regula falsi (Illinois) on dA/dOmega = 0 inside [W_left, W_right]."""
    def slope(W, guess):
        s = _solve_at(prob, W, guess, tol)
        return steady_gradient(prob, s)[0], s

    a, b = float(min(W_left, W_right)), float(max(W_left, W_right))
    fa, _ = slope(a, guess)
    fb, _ = slope(b, guess)
    if not fa * fb < 0:  # no bracket (a maximum at a kink, e.g. a grazing): keep the grid point
        return ss
    best, side = ss, 0
    for _ in range(max_iter):
        c = (a * fb - b * fa) / (fb - fa)
        fc, best = slope(c, best.state0)
        if abs(fc) <= 1e-9 * best.amplitude_x1 or abs(b - a) <= 1e-12 * c:
            break
        if fc * fb < 0:
            a, fa = b, fb
            side = 0
        elif side == -1:
            fa *= 0.5
        else:
            side = -1
        b, fb = c, fc
    return best


def frf_peak(scene, band, names=(), **kwargs):
    """The `frf-peak` objective: (max over the band of amplitude_x1 k/F, {name: gradient})."""
    peaks, _ = band_peaks(scene, band, names, **kwargs)
    if not peaks:
        raise RuntimeError("No steady state in the band: frequency_response found no points.")
    top = max(peaks, key=lambda p: p.value)
    return top.value, top.gradient


def minimise_peak(
    scene,
    params: dict,
    band,
    *,
    bounds: dict | None = None,
    max_steps: int = 40,
    tol: float = 1e-9,
    n: int = 41,
    progress=None,
    allow_gaps: bool = False,
    **kwargs,
) -> OptimiseResult:
    r"""Minimise the frequency-response peak over a band (`frf-peak`) by SQP on the epigraph
    problem (module docstring): each step solves $\min_{d,s} s + \frac12 d^T B d$ subject to
    $P_i + g_i^T d \le s$ over the local peaks $i$ (in the unconstrained variables of the
    bounds' reparametrisation), by its dual on the simplex.

    **Arguments:** `scene` (harmonically forced), `params` {name: start}, `band` (lo, hi),
    `bounds` {name: (lo, hi)}, `max_steps`, `tol` (stop when the QP predicts a decrease below
    `tol` times the peak), `n` (continuation spacing: points over the band), `progress(step,
    value)`, `allow_gaps` (by default a design whose frequency response has `gaps()` is
    refused at the start, `GapError`, and treated as a failed step in the line search).
    Returns an `OptimiseResult`.
    """
    bounds = bounds or {}
    names = tuple(params)
    lims = start_bounds(params, bounds)
    u = np.array([float(_to_unconstrained(jnp.asarray(float(params[k])), *lims[k])) for k in names])

    def constrained(u):
        return {k: float(_to_constrained(jnp.asarray(u[i]), *lims[k])) for i, k in enumerate(names)}

    def jac_u(u):
        return np.array([float(jax.grad(lambda x, k=k: _to_constrained(x, *lims[k]))(jnp.asarray(u[i])))
                         for i, k in enumerate(names)])

    def evaluate(u):
        p = constrained(u)
        peaks, fr = band_peaks(set_params(scene, p), band, names, n=n, **kwargs)
        if not peaks:
            raise RuntimeError(f"No steady state in the band at {p}.")
        if fr.gaps() and not allow_gaps:
            raise GapError(
                f"At {p} the frequency response has no periodic orbit in {fr.gaps()} rad/s (quasi-periodic "
                "or chaotic motion, or a branch the seeds did not reach), so the peak over the band is not "
                "defined by steady states there. Start elsewhere, pass more `seeds=`, or allow_gaps=True "
                "to minimise the peak of the computed orbits."
            )
        P = np.array([pk.value for pk in peaks])
        G = np.array([[pk.gradient[k] for k in names] for pk in peaks]) * jac_u(u)[None, :]
        return P, G

    P, G = evaluate(u)
    B = np.eye(len(names)) * max(1.0, float(np.max(np.abs(G))))
    history, start = [], float(np.max(P))
    reason, converged = f"max_steps={max_steps} reached", False
    for step in range(max_steps):
        F = float(np.max(P))
        history.append({"step": step, "value": F, "params": constrained(u), "peaks": P.tolist()})
        if progress is not None:
            progress(step, F)
        lam = _simplex_qp(P, G, B)
        d = -np.linalg.solve(B, G.T @ lam)
        predicted = F - float(np.max(P + G @ d))  # the QP model's decrease of the max
        if predicted <= tol * abs(F):
            reason, converged = f"predicted decrease {predicted:.1e} <= tol * peak", True
            break
        alpha, accepted = 1.0, None
        for _ in range(20):
            try:
                P1, G1 = evaluate(u + alpha * d)
            except Exception:  # noqa: BLE001 - a step into a region without an orbit (or a gap): shorten it
                alpha *= 0.5
                continue
            if float(np.max(P1)) <= F - 1e-4 * alpha * predicted:
                accepted = (P1, G1)
                break
            alpha *= 0.5
        if accepted is None:
            reason = "line search failed (the peak is not smooth here: a grazing or a jump)"
            break
        P1, G1 = accepted
        s = alpha * d
        if len(P1) == len(P):  # the same peaks: a damped BFGS update on the Lagrangian's gradient
            y = (G1 - G).T @ lam
            sBs = float(s @ B @ s)
            sy = float(s @ y)
            theta = 1.0 if sy >= 0.2 * sBs else 0.8 * sBs / (sBs - sy)
            r = theta * y + (1 - theta) * (B @ s)
            B = B - np.outer(B @ s, B @ s) / sBs + np.outer(r, r) / float(s @ r)
        else:
            B = np.eye(len(names)) * max(1.0, float(np.max(np.abs(G1))))
        u, P, G = u + s, P1, G1
    optimum = constrained(u)
    return OptimiseResult(optimum, start, float(np.max(P)), len(history), converged, reason, history, None)


def _simplex_qp(P, G, B, iters=2000):
    """max over the simplex of lam.P - (G^T lam)^T B^-1 (G^T lam)/2 (the QP's dual), by
    projected gradient with exact line search (a handful of peaks: small and cheap)."""
    m = len(P)
    if m == 1:
        return np.ones(1)
    Binv = np.linalg.inv(B)
    Q = G @ Binv @ G.T
    lam = np.full(m, 1.0 / m)
    for _ in range(iters):
        grad = P - Q @ lam
        new = _project_simplex(lam + grad / max(np.linalg.norm(Q, 2), 1e-300))
        if np.max(np.abs(new - lam)) < 1e-15:
            lam = new
            break
        lam = new
    return lam


def _project_simplex(v):
    u = np.sort(v)[::-1]
    css = np.cumsum(u) - 1.0
    k = np.arange(1, len(v) + 1)
    rho = np.nonzero(u - css / k > 0)[0][-1]
    return np.maximum(v - css[rho] / (rho + 1.0), 0.0)


# ---------------------------------------------------------------------------- white noise
def _is_linear_limit(scene):
    """d = 0 with an unclamped Kelvin-Voigt contact (a traced d counts as not zero)."""
    d = scene.damper.d
    return (isinstance(scene.damper.contact, KelvinVoigt) and not isinstance(d, jax.core.Tracer)
            and float(d) == 0.0)


def h2_variance(scene, **ensemble):
    r"""$\sigma_{x_1}^2 k^2/(\pi S_0 \omega)$ under white-noise force (module docstring).

    In the linear limit (d = 0, unclamped `KelvinVoigt`) it is exact (a Lyapunov equation),
    independent of $S_0$ and differentiable in every parameter. Otherwise the scene needs a
    `WhiteNoise(S0)` forcing (an impacting damper's response depends on the noise level), and
    the value is the ensemble mean of `h2_estimate` (keywords `ensemble` passed on), which
    refuses differentiation (`jaxdamper._noise`: no usable gradient); use `h2_estimate` for its
    standard error."""
    if not _is_linear_limit(scene):
        from ._noise import h2_members

        return jnp.mean(h2_members(scene, **ensemble))
    st = scene.structure
    w = st.omega
    # the contact regime of the model with d = 0 is the linear 2-dof system (its wall-offset
    # column multiplies d/2 = 0): the same matrices the exact route propagates
    A = linear_model(eqx.tree_at(lambda s: s.forcing, scene, NoForcing())).A[RIGHT][:4, :4]
    b = jnp.array([0.0, 1.0 / st.M, 0.0, 0.0])
    S0 = 1.0
    Q = 2.0 * jnp.pi * S0 * jnp.outer(b, b)
    K = jnp.kron(jnp.eye(4), A) + jnp.kron(A, jnp.eye(4))  # vec(AP + PA^T), column-major
    P = jnp.linalg.solve(K, -Q.T.reshape(-1)).reshape(4, 4).T
    k = st.M * w**2
    return P[0, 0] * k**2 / (jnp.pi * S0 * w)
