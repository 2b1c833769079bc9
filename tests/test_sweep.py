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
vc = jd.sweep(f, {"d": d}, chunk=2)   # four chunks of two, one member to each device
print(json.dumps({"devices": len(jax.devices()), "spec": str(s.spec), "mesh": dict(s.mesh.shape),
                  "n": int(v.shape[0]), "err": float(np.max(np.abs(np.asarray(v) - loop))),
                  "err_chunked": float(np.max(np.abs(np.asarray(vc) - loop))),
                  "grad_finite": bool(np.all(np.isfinite(np.asarray(g["d"]))))}))
"""


def test_sweep_shards_over_two_cpu_devices():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    r = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, check=False)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["devices"] == 2 and out["mesh"] == {"batch": 2} and "batch" in out["spec"]
    assert out["n"] == 7 and out["grad_finite"]
    # the same trajectories, batched or one by one, whole or in chunks (members dealt to the
    # devices in turn and returned in their order): agreement to round-off
    assert out["err"] < 1e-14 and out["err_chunked"] < 1e-14


def test_vectorize_changes_how_members_run_not_what_they_give():
    """`vectorize`: a vmap over the device's members (None), a loop of lone calls (1, the
    default on CPU), or a loop of vmaps of 2 (with a remainder: 5 members). The same values
    to round-off (1e-13 relative) and the same gradients to 1e-9: XLA compiles a vmapped and a
    lone replay into different fusions, and the gradient divides round-off by each switch's
    guard rate (dt = -dl/l'), measured 1.9e-12 relative here and 4.6e-12 over scene 1's
    1000-clearance sweep. An invalid value is refused naming the argument."""
    import numpy as np
    import pytest

    import jaxdamper as jd

    sc = jd.io.reference_scene(t1=2.0)
    f = jd.objective_fn(sc, "rms")
    d = np.linspace(0.5, 1.5, 5) * float(sc.damper.d)
    ref = jd.sweep(f, {"d": d}, grad=True, vectorize=None)
    for vec in ("auto", 1, 2):
        (v, g) = jd.sweep(f, {"d": d}, grad=True, vectorize=vec)
        np.testing.assert_allclose(np.asarray(v), np.asarray(ref[0]), rtol=1e-13, atol=0)
        np.testing.assert_allclose(np.asarray(g["d"]), np.asarray(ref[1]["d"]), rtol=1e-9, atol=0)
    with pytest.raises(ValueError, match="`vectorize`"):
        jd.sweep(f, {"d": d}, vectorize=0)
    # and how they run: the device's program is a loop over the 5 members (1), a loop over 2
    # pairs beside a vmapped remainder (2), or no loop over members at all (None)
    import jax
    import jax.numpy as jnp

    from jaxdamper._sweep import _compiled

    def loops_over_members(vec):
        jaxpr = jax.make_jaxpr(_compiled(f, False, tuple(jax.devices()), vec))({"d": jnp.asarray(d)}, {}).jaxpr
        (smap,) = [e for e in jaxpr.eqns[0].params["jaxpr"].eqns if e.primitive.name == "shard_map"]
        return [e.params["length"] for e in smap.params["jaxpr"].eqns if e.primitive.name == "scan"]

    assert loops_over_members(1) == [5] and loops_over_members(2) == [2] and loops_over_members(None) == []


def test_parameters_shared_by_every_member_are_passed_once():
    """A parameter with one value for every member is passed once, replicated, not once per
    member (so that XLA computes what depends on it alone once: the exact route's tables and
    their forward-mode Jacobian), and its gradient still comes back per member. Against a lone
    value_and_grad per member: values to 1e-13 relative, gradients to 1e-9 (the bounds of
    `test_vectorize_changes_how_members_run_not_what_they_give`: another compilation of the
    same arithmetic)."""
    import jax
    import numpy as np

    import jaxdamper as jd
    from jaxdamper._sweep import _shared_names

    assert _shared_names({"d": np.arange(3.0), "zeta1": np.full(3, 0.1)}) == ("zeta1",)
    assert _shared_names({"d": np.full(3, 1.0), "x20": np.full(3, 0.0)}) == ("x20",)  # one stays a batch
    sc = jd.io.reference_scene(t1=2.0)
    f = jd.objective_fn(sc, "rms")
    d = np.linspace(0.8, 1.2, 3) * float(sc.damper.d)
    z = np.full(3, float(sc.damper.contact.zeta1))
    v, g = jd.sweep(f, {"d": d, "zeta1": z}, grad=True)
    vg = jax.jit(jax.value_and_grad(f))
    for i in range(3):
        ref_v, ref_g = vg({"d": d[i], "zeta1": z[i]})
        np.testing.assert_allclose(float(v[i]), float(ref_v), rtol=1e-13)
        for name in ("d", "zeta1"):
            np.testing.assert_allclose(float(g[name][i]), float(ref_g[name]), rtol=1e-9)


def test_a_sweep_sizes_the_tables_to_its_members():
    """Under a sweep's jit the parameters are traced, so the exact route cannot read the
    tables' levels from them and would compile 6; `jd.sweep` asks the objective for a version
    sized to every member's concrete values first (`objective_fn(...).for_sweep`): the levels
    that reach [0, t1] in the member with the most grid steps (`levels_for` over the members),
    one function per number of levels (the sweep's compiled program is reused), and the
    objective itself where the route is not exact or its levels are fixed. Scene 1 over 20
    periods takes about 3.6e4 steps of its contact's grid at its own stiffness (4 levels reach
    32^4 = 1.05e6); a contact 40 times stiffer takes 40 times as many (6 levels)."""
    import numpy as np

    import jaxdamper as jd

    sc = jd.io.reference_scene()
    f = jd.objective_fn(sc, "rms")
    assert f.route.levels is None
    d = np.linspace(0.5, 1.5, 5) * float(sc.damper.d)
    soft = f.for_sweep({"d": d, "zeta1": np.full(5, float(sc.damper.contact.zeta1))})
    assert soft.route.levels == 4 and soft.route.forms == f.route.forms
    assert f.for_sweep({"d": d[::-1]}) is soft  # one function per number of levels
    w1 = float(sc.damper.contact.omega1)
    assert f.for_sweep({"d": d, "omega1": np.linspace(1.0, 40.0, 5) * w1}).route.levels == 6
    fixed = jd.objective_fn(sc, "rms", jd.Exact(levels=8))
    assert fixed.for_sweep({"d": d}) is fixed
    hybrid = jd.objective_fn(sc, "rms", jd.Hybrid())
    assert hybrid.for_sweep({"d": d}) is hybrid
