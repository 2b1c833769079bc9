"""Sweeps shard the batch over all local devices (two CPU devices forced in a subprocess)."""

import json
import os
import subprocess
import sys

SCRIPT = r"""
import json, jax, numpy as np, jaxdamper as jd
sc = jd.io.reference_scene(t1=2.0)
f = jd.objective_fn(sc, "rms")
d = np.linspace(0.5, 1.5, 7) * float(sc.damper.d)   # 7: padded to 8 for two devices
v, g = jd.sweep(f, {"d": d}, grad=True)
s = jd.sweep.last_sharding
loop = [float(f({"d": x})) for x in d]
print(json.dumps({"devices": len(jax.devices()), "spec": str(s.spec), "mesh": dict(s.mesh.shape),
                  "n": int(v.shape[0]), "err": float(np.max(np.abs(np.asarray(v) - loop))),
                  "grad_finite": bool(np.all(np.isfinite(np.asarray(g["d"]))))}))
"""


def test_sweep_shards_over_two_cpu_devices():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    r = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, check=False)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["devices"] == 2 and out["mesh"] == {"batch": 2} and "batch" in out["spec"]
    assert out["n"] == 7 and out["grad_finite"]
    # the same trajectories, batched or one by one: agreement to round-off
    assert out["err"] < 1e-14
