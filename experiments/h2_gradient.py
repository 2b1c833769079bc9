"""Why an impacting damper's white-noise estimate offers no gradient: its roughness in d.

    python experiments/h2_gradient.py   # writes experiments/results/h2_gradient.json

Scene: SDOF omega = 2 pi rad/s, zeta = 0.05; mu = 0.05, d = 0.04 m, Kelvin-Voigt omega1 = 50 omega,
zeta1 = 0.5; white noise S0 = 1e-3. For fixed realisations (key 0) the ensemble estimate
`jd.h2_estimate` (4 members of 40 s after 8 s) is a function of d; its central differences at
steps of 1e-4 and 1e-6 m are compared, and the pathwise reverse-mode derivative of one member
(one realisation of 48 s simulated on the hybrid route, d/dd of the mean square of x1).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from _common import Stopwatch, parser, save_json

import jaxdamper as jd

jd.configure_xla_cpu()

W, D, S0 = 2 * math.pi, 0.04, 1e-3
SHAPE = dict(members=4, horizon=40.0, burn_in=8.0)


def scene(d, forcing=None, t1=1.0):
    return jd.Scene(jd.SDOF(omega=W, zeta=0.05), jd.ImpactDamper(mu=0.05, d=d, contact=jd.KelvinVoigt(50 * W, 0.5)),
                    jd.InitialState(), t1, jd.WhiteNoise(S0) if forcing is None else forcing)


def main(out):
    sw = Stopwatch()
    value = lambda d: jd.h2_estimate(scene(d), **SHAPE).value  # noqa: E731
    res = {"d": D, "shape": SHAPE, "value": value(D)}
    res["central_differences"] = {f"{h:g}": (value(D + h) - value(D - h)) / (2 * h) for h in (1e-4, 1e-6)}
    dt = 2 * math.pi / W / 32
    force = jd.WhiteNoise(S0).realisation(jax.random.PRNGKey(0), 48 * 32 + 1, dt)
    route = jd.Hybrid(max_segments=1024)

    def mean_square(d):
        tr = jd.simulate(scene(d, force, t1=48.0), route, n_save=2)
        return tr.int_x1_sq / 48.0

    res["one_member_reverse_mode"] = float(jax.grad(mean_square)(jnp.asarray(D)))
    res["one_member_mean_square"] = float(mean_square(jnp.asarray(D)))
    res["seconds"] = sw.seconds
    print(res, flush=True)
    save_json(out, "h2_gradient.json", res)


if __name__ == "__main__":
    main(parser(__doc__, quick=False).parse_args().out)
