"""Error of the smooth route against the exact route as the smoothing width shrinks.

    python experiments/smooth_convergence.py [--out experiments/results]

Reference scene over 5 periods (Kelvin-Voigt, 21 contacts), Smooth(eps, rtol=1e-10, atol=1e-12)
for eps/d = 1e-2 ... 1e-5. Writes smooth_convergence.json (records: eps_over_d, err_x1 (max over
the saves, relative to max|x1|), err_rms (relative), fitted order) and prints the table.
"""

import jax.numpy as jnp
import numpy as np

import jaxdamper as jd
from _common import parser, save_json


def main(out):
    scene = jd.io.reference_scene(t1=5.0)
    ts = jnp.linspace(0.0, 5.0, 501)
    ex = jd.simulate(scene, jd.Exact(), ts=ts)
    d = float(scene.damper.d)
    scale = float(jnp.max(jnp.abs(ex.x1)))
    rows = []
    for r in (1e-2, 1e-3, 1e-4, 1e-5):
        # max_eps_ratio=None: this study measures the model error the value check would refuse
        sm = jd.simulate(scene, jd.Smooth(eps=r * d, rtol=1e-10, atol=1e-12, max_eps_ratio=None), ts=ts)
        rows.append(dict(eps_over_d=r, err_x1=float(jnp.max(jnp.abs(sm.x1 - ex.x1))) / scale,
                         err_rms=abs(float(sm.rms_x1 - ex.rms_x1)) / float(ex.rms_x1)))
    order = float(np.polyfit(np.log10([r["eps_over_d"] for r in rows[1:]]),
                             np.log10([r["err_x1"] for r in rows[1:]]), 1)[0])
    save_json(out, "smooth_convergence.json", {"rows": rows, "order_x1": order})
    for r in rows:
        print(f"eps/d = {r['eps_over_d']:.0e}: err x1 {r['err_x1']:.2e}, err rms {r['err_rms']:.2e}")
    print(f"fitted order (eps/d <= 1e-3): {order:.2f}")


if __name__ == "__main__":
    main(parser(__doc__, quick=False).parse_args().out)
