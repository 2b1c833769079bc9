"""Per-trajectory status: `Trajectory.result`, `throw=` on `simulate`, `objective_fn` and
`jd.sweep`, and the exact route's event buffer sizing itself.

The scene is the reference scene over 5 s, whose clearances 0.02, 0.06 and 0.10 m need 99, 46 and
38 switches and the others 18 to 32: with `Exact(max_events=36)` the first three fail, the rest
do not. A member's value does not depend on the buffer's size (the same events, the same
arithmetic), so the members that succeed match the self-sized route to round-off (1e-12
relative, bound; measured 0).
"""

from __future__ import annotations

import jax
import numpy as np
import pytest

import jaxdamper as jd

DS = np.linspace(0.02, 0.3, 8)
FAILS = np.array([True, True, True, False, False, False, False, False])
_REF = jd.io.reference_scene()
SCENE = jd.Scene(_REF.structure, _REF.damper, _REF.initial, 5.0)
SMALL = jd.Exact(max_events=36)


def test_sweep_with_failing_members_returns_their_status():
    f = jd.objective_fn(SCENE, "rms", SMALL, throw=False)
    vals, status = jd.sweep(f, {"d": DS}, throw=False)
    vals = np.asarray(vals)
    assert [s != "ok" for s in status] == FAILS.tolist()
    assert all("max_events" in s for s, bad in zip(status, FAILS) if bad)
    assert np.all(np.isnan(vals[FAILS])) and np.all(np.isfinite(vals[~FAILS]))
    ref_f = jd.objective_fn(SCENE, "rms")
    ref = np.array([float(ref_f({"d": d})) for d in DS])
    np.testing.assert_allclose(vals[~FAILS], ref[~FAILS], rtol=1e-12, atol=0)
    # gradients: the same statuses, NaN where failed, the reverse-mode gradient elsewhere
    (v, g), status_g = jd.sweep(f, {"d": DS}, grad=True, throw=False)
    assert status_g == status
    g = np.asarray(g["d"])
    assert np.all(np.isnan(g[FAILS])) and np.all(np.isfinite(g[~FAILS]))
    d_ok = float(DS[~FAILS][0])
    g_ref = jax.grad(ref_f)({"d": d_ok})["d"]
    np.testing.assert_allclose(g[~FAILS][0], float(g_ref), rtol=1e-9)
    # (the default, throw=True, aborts the batch as a single simulate raises:
    # test_simulate_status_and_throw; a third compilation of the batch is spared here)
    with pytest.raises(ValueError, match="needs an `fn` from jd.objective_fn"):
        jd.sweep(lambda p: p["d"], {"d": DS}, throw=False)


def test_simulate_status_and_throw():
    bad = jd.set_params(SCENE, {"d": 0.02})
    tr = jd.simulate(bad, SMALL, n_save=3, throw=False)
    assert tr.result == jd.RESULTS.max_events_reached
    assert np.all(np.isnan(np.asarray(tr.x1))) and np.isnan(float(tr.rms_x1))
    np.testing.assert_array_equal(np.asarray(tr.ts), np.linspace(0.0, 5.0, 3))
    with pytest.raises(Exception, match="more than max_events=36"):
        jd.simulate(bad, SMALL, n_save=3)
    ok = jd.simulate(SCENE, n_save=3)
    assert ok.result == jd.RESULTS.successful
    hy = jd.simulate(bad, jd.Hybrid(max_segments=16), n_save=3, throw=False)
    assert hy.result == jd.RESULTS.max_segments_reached and np.isnan(float(hy.rms_x1))


def test_exact_route_sizes_its_event_buffer():
    """`Exact()` leaves `max_events` to `simulate`: a 20 s scene with d = 0.02 m needs more than
    the 256 it compiles first, and the buffer grows to 1024 instead of raising; the result is
    the fixed 1024-event route's, bit for bit. A fixed `max_events` is kept and raises."""
    scene = jd.set_params(_REF, {"d": 0.02})
    tr = jd.simulate(scene, n_save=3)
    assert int(tr.n_events) > 256
    fixed = jd.simulate(scene, jd.Exact(max_events=1024), n_save=3)
    assert float(tr.rms_x1) == float(fixed.rms_x1) and int(tr.n_events) == int(fixed.n_events)
    with pytest.raises(Exception, match="more than max_events=256"):
        jd.simulate(scene, jd.Exact(max_events=256), n_save=3)
    with pytest.raises(ValueError, match="`max_events` must be None"):
        jd.Exact(max_events=0)


def test_exact_route_sizes_its_tables():
    """`Exact()` leaves the replay tables' `levels` to `prepare`: the fewest that reach t1 in
    steps of the fastest regime, rounded up to 4, 6 or 8 (t1/h_min < 32^L, and 32^(L-2) <=
    t1/h_min above 4). Levels beyond the need hold the identity and zero integrals, so the sized
    route is the 6-level one bit for bit. Too few, fixed by hand, raise naming `levels`; out of
    range is refused at construction."""
    from jaxdamper._routes.exact._route import _min_step, levels_for

    route = jd.Exact().prepare(SCENE)
    steps = float(SCENE.t1 / _min_step(SCENE))
    L = route.levels
    assert L == levels_for(SCENE) and L in (4, 6, 8) and steps < 32.0**L and (L == 4 or 32.0 ** (L - 2) <= steps)
    sized = jd.simulate(SCENE, n_save=3)
    full = jd.simulate(SCENE, jd.Exact(levels=6), n_save=3)
    assert float(sized.rms_x1) == float(full.rms_x1) and float(sized.x1[-1]) == float(full.x1[-1])
    bare = jd.set_params(SCENE, {"d": 10.0})  # no contact: one free-flight segment of 160 steps
    with pytest.raises(Exception, match=r"tables reach \(32\^1 steps.*Exact\(levels=\.\.\.\) larger"):
        jd.simulate(bare, jd.Exact(levels=1), n_save=3)
    with pytest.raises(ValueError, match=r"`levels` must be None .* \[1, 8\]"):
        jd.Exact(levels=9)


def test_tables_are_sized_under_a_trace():
    """Under jit, `levels_for` sizes the tables where the fastest regime's step depends on no
    traced value (d or x20 traced: the concrete scene's levels) and gives None (6 levels) where
    it does (zeta1, omega1, mu). `_reads_any`, the dependency walk behind it, counts a value as
    read even where a `where` selects it away."""
    import jax.numpy as jnp

    from jaxdamper._routes.exact._route import _reads_any, levels_for

    seen = {}
    for names in (["d"], ["x20", "d"], ["zeta1"], ["omega1"], ["mu"]):
        def f(p, names=tuple(names)):
            seen[names] = levels_for(jd.set_params(SCENE, p))
            return 0.0

        jax.make_jaxpr(f)(jd.get_params(SCENE, names))
    L = levels_for(SCENE)
    assert L is not None
    assert seen == {("d",): L, ("x20", "d"): L, ("zeta1",): None, ("omega1",): None, ("mu",): None}

    def g(t):
        a, b, c = t
        return a * 2.0 + jnp.where(c > 0, 1.0, b)

    tree = (1.0, 2.0, 3.0)
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    assert _reads_any(g, treedef, leaves, [True, False, False])
    assert _reads_any(g, treedef, leaves, [False, True, False])  # selected away, still read
    assert not _reads_any(lambda t: t[0] * 2.0, treedef, leaves, [False, True, True])


def test_replay_chunks_run_where_any_member_needs_them():
    """`_any_member`, the replay's chunk predicate: a lone flag is itself; under vmap it is
    whether any member's flag is set, for all members alike, so that the chunk's `lax.cond`
    stays a branch instead of running both sides for every member."""
    import jax.numpy as jnp

    from jaxdamper._routes.exact._kernels import _any_member

    assert bool(_any_member(jnp.asarray(True))) and not bool(_any_member(jnp.asarray(False)))
    assert jax.vmap(_any_member)(jnp.asarray([False, True, False])).tolist() == [True, True, True]
    assert jax.vmap(_any_member)(jnp.asarray([False, False])).tolist() == [False, False]
    out = jax.vmap(lambda f: jax.lax.cond(_any_member(f), lambda: 1.0, lambda: 0.0))(jnp.asarray([False, True]))
    assert out.tolist() == [1.0, 1.0]
    jaxpr = jax.make_jaxpr(jax.vmap(lambda f: jax.lax.cond(_any_member(f), lambda: 1.0, lambda: 0.0)))(
        jnp.asarray([False, True]))
    assert "cond[" in str(jaxpr) and "select_n" not in str(jaxpr)


def test_cli_sweep(tmp_path, capsys):
    """`jaxdamper sweep`: one array per varied parameter (C order for two), one named after the
    metric, `gradient` with --grad, `status` per member ("ok" or the failure), null for NaN;
    without --json the figure and the same object in sweep.json. Bad --vary is one line."""
    import json

    from jaxdamper import cli

    path = tmp_path / "scene.json"
    path.write_text(json.dumps(jd.io.scene_to_dict(SCENE)))
    assert cli.main(["sweep", str(path), "--vary", "d=0.02:0.3:8", "--max-events", "36", "--grad", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"d", "rms", "status", "gradient"}
    np.testing.assert_allclose(out["d"], DS, rtol=1e-15)
    assert [s != "ok" for s in out["status"]] == FAILS.tolist()
    assert [v is None for v in out["rms"]] == FAILS.tolist()
    assert [v is None for v in out["gradient"]["d"]] == FAILS.tolist()
    ref = jd.objective_fn(SCENE, "rms")
    assert out["rms"][-1] == pytest.approx(float(ref({"d": DS[-1]})), rel=1e-12)
    assert cli.main(["sweep", str(path), "--vary", "d=0.1:0.3:3,zeta1=0.1:0.2:2", "--out", str(tmp_path),
                     "--quiet"]) == 0
    saved = json.loads((tmp_path / "sweep.json").read_text())
    assert saved["d"] == pytest.approx([0.1, 0.1, 0.2, 0.2, 0.3, 0.3])
    assert saved["zeta1"] == pytest.approx([0.1, 0.2] * 3) and saved["status"] == ["ok"] * 6
    assert (tmp_path / "sweep.png").stat().st_size > 0
    capsys.readouterr()
    assert cli.main(["sweep", str(path), "--vary", "d=0.1:0.3"]) == 2
    err = capsys.readouterr().err
    assert "--vary: each item must be name=LO:HI:N" in err and len(err.strip().splitlines()) == 1
