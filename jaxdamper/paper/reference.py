"""An independent reference for the piecewise-linear scenes: scipy with events, for the tests
and the experiments (it needs scipy, the `baseline` extra).

`piecewise_reference` is written from the physics, not from jaxdamper's matrices: a linear structure in modal form, diag(M) q'' + diag(C) q' + diag(K) q = b s f_c + f F(t), with the
damper at x1 = b.q and the output at out.q (an SDOF is one mode with b = f = out = 1), and an
impact mass m x2'' = -s f_c, f_c = k1 delta + c1 delta' the compressive force on the penetration
delta = s (x2 - x1) - d/2 of wall s. It is integrated by scipy (DOP853, or Radau for a stiff
contact; rtol 1e-12) and restarted at every switch (solve_ivp events, roots to 4 eps): contact entry where delta (clamped:
min(delta, delta + c1 delta'/k1)) rises through 0, exit where it falls through 0; the
restitution rule resets the velocities by an impulse at the entry. A free-flight extremum of y is
an event too, so a grazing contact entered and left within one step (which a sign test between
steps misses: in a trial of these scenes, a contact 6 ms long at relative speed 0.014 m/s) shows
as a positive guard there and its entry is root-found on the dense output. A guard that starts a
segment at 0 (the wall just left, a contact just entered) is watched as (g(t) - g(t0))/(t - t0),
so a re-contact inside the first step is a sign change: against a start value of +-1e-20 it was
missed, on the beam, where the heavily damped clamped contact (zeta1 = 0.77) releases while still
penetrated and touches again. The integrals of x1^2, out^2 and F(t) out' ride along as extra
states, so the RMS and the external work are the solver's, at its tolerance.
"""

import numpy as np
import scipy.integrate
import scipy.optimize


def piecewise_reference(Mq, Cq, Kq, b, f, out, force, t1, m, d, law, q0, p0, x20, v20, rtol=1e-12, atol=1e-14,
                        method="DOP853"):
    """The piecewise model of the module docstring. `law` is ("kelvin-voigt" | "clamped", k1, c1)
    or ("restitution", alpha); `method` is solve_ivp's (Radau for a stiff contact). Returns the
    final state (q, q', x2, v2), the contact start times and the integrals of (b.q)^2, (out.q)^2 and F(t) out.q'."""
    Mq, Cq, Kq, b, f, out = (np.atleast_1d(np.asarray(a, float)) for a in (Mq, Cq, Kq, b, f, out))
    n = Mq.size
    kind = law[0]
    k1, c1 = (law[1], law[2]) if kind != "restitution" else (0.0, 0.0)

    def rel(y):  # y = x2 - x1 and its rate
        return y[2 * n] - b @ y[:n], y[2 * n + 1] - b @ y[n:2 * n]

    def rhs(t, y, s):
        q, p = y[:n], y[n:2 * n]
        yy, vv = rel(y)
        fc = k1 * (s * yy - d / 2) + c1 * s * vv if s else 0.0
        F = force(t)
        acc = (s * fc * b + F * f - Cq * p - Kq * q) / Mq
        integrands = [(b @ q) ** 2, (out @ q) ** 2, F * (out @ p)]
        return np.concatenate([p, acc, [y[2 * n + 1], -s * fc / m], integrands])

    def contact(w, y, dy=None):
        """The guard of wall w, positive in contact: delta, or (clamped) min(delta, force/k1);
        with `dy` its rate along dy."""
        yy, vv = rel(y)
        pieces = [(w * yy - d / 2, w * vv)]
        if kind == "clamped":
            pieces.append((w * yy - d / 2 + c1 / k1 * w * vv, None))
        j = int(np.argmin([p[0] for p in pieces]))
        if dy is None:
            return pieces[j][0]
        da = dy[2 * n + 1] - b @ dy[n:2 * n]  # y''
        return w * vv + (c1 / k1 * w * da if j == 1 else 0.0)

    def entry(w, t0, y0, left):
        """Free flight's event for wall w: its guard rising through 0. For the wall just left (the
        guard starts at 0, or above it where a clamped contact released while penetrated) it is
        (guard(t) - guard(t0))/(t - t0), which starts at the guard's (negative) rate: a sign test
        against a start value of +-1e-20 would miss a re-contact within the first step."""
        g0, dg0 = contact(w, y0), contact(w, y0, rhs(t0, y0, 0))

        def e(t, y, *_):
            if not left:
                return contact(w, y)
            return (contact(w, y) - g0) / (t - t0) if t > t0 else dg0

        e.terminal, e.direction = True, 1
        return e

    def leave(w, t0, y0):
        """A contact's event: its guard falling through 0, watched the same way (it starts at 0)."""
        g0, dg0 = contact(w, y0), contact(w, y0, rhs(t0, y0, w))

        def e(t, y, *_):
            return (contact(w, y) - g0) / (t - t0) if t > t0 else dg0

        e.terminal, e.direction = True, -1
        return e

    ny = 2 * n + 5

    def linear_part(s):  # the state rows of the rhs are affine in y: their matrix, column by column
        base = rhs(0.0, np.zeros(ny), s)[: 2 * n + 2]
        return np.stack([rhs(0.0, e, s)[: 2 * n + 2] - base for e in np.eye(ny)], axis=1)

    J_lin = {s: linear_part(s) for s in (-1, 0, 1)}

    def jac(t, y, s):  # exact: an implicit solver's Newton needs no finite differences
        q = y[:n]
        J = np.zeros((ny, ny))
        J[: 2 * n + 2] = J_lin[s]
        J[-3, :n] = 2.0 * (b @ q) * b
        J[-2, :n] = 2.0 * (out @ q) * out
        J[-1, n:2 * n] = force(t) * out
        return J

    def extremum(t, y, *_):
        return rel(y)[1]

    extremum.terminal = True
    t, s, left, ext_dir, starts = 0.0, 0, 0, 0.0, []
    y = np.concatenate([np.asarray(q0, float), np.asarray(p0, float), [x20, v20, 0.0, 0.0, 0.0]])
    while True:
        if s == 0:
            if ext_dir == 0.0:  # the next extremum: y' leaves its sign (that of y'' if y' = 0)
                vv = rel(y)[1]
                ext_dir = -np.sign(vv if vv != 0 else -(b @ rhs(t, y, 0)[n:2 * n]))
            extremum.direction = ext_dir
            events = [entry(1, t, y, left == 1), entry(-1, t, y, left == -1), extremum]
        else:
            events = [leave(s, t, y)]
        implicit = {"jac": jac} if method in ("Radau", "BDF") else {}
        sol = scipy.integrate.solve_ivp(rhs, (t, t1), y, method=method, rtol=rtol, atol=atol,
                                        events=events, args=(s,), dense_output=True, **implicit)
        hit = [i for i, te in enumerate(sol.t_events) if len(te)]
        if not hit:
            y = sol.y[:, -1]
            return dict(q=y[:n], p=y[n:2 * n], x2=y[2 * n], v2=y[2 * n + 1], int_x1_sq=y[-3],
                        int_out_sq=y[-2], work=y[-1], starts=np.array(starts))
        i = min(hit, key=lambda j: sol.t_events[j][0])
        te, ye = sol.t_events[i][0], sol.y_events[i][0].copy()
        if s == 0 and i == 2:
            ext_dir = -ext_dir
            missed = [j for j, w in enumerate((1, -1)) if contact(w, ye) > 0]
            if not missed:
                t, y, left = te, ye, 0
                continue
            # a graze between two steps: its entry lies in (t, te), where the event function
            # is negative at t and positive at te (no extremum of y in between)
            i = missed[0]
            te = scipy.optimize.brentq(lambda tt: events[i](tt, sol.sol(tt)), t, te,
                                       xtol=1e-15, rtol=1e-15)
            ye = sol.sol(te)
        t, y = te, ye
        if s == 0:
            starts.append(t)
            w = 1 if i == 0 else -1
            if kind == "restitution":  # impulse J on the structure at b, -J on the mass
                vr = rel(y)[1]
                J = (1.0 + law[1]) * vr / (b @ (b / Mq) + 1.0 / m)  # v_rel -> -alpha v_rel
                y[n:2 * n] += J * b / Mq
                y[2 * n + 1] -= J / m
                left = w
            else:
                s, left = w, 0
        else:
            s, left = 0, s
        ext_dir = 0.0
