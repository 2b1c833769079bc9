"""Every bad input gets a clear error naming the parameter and the allowed range."""

import json
import math
import subprocess
import sys

import jax
import pytest

import jaxdamper as jd
from jaxdamper.io import REFERENCE_SCENE, SceneFileError, scene_from_dict


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: jd.SDOF(M=-1.0), r"Argument `M` \(in kg\) must be > 0.0 and finite, but is -1.0"),
        (lambda: jd.SDOF(M=0.0), r"Argument `M` \(in kg\) must be > 0.0 and finite, but is 0.0"),
        (lambda: jd.SDOF(M=math.nan), r"Argument `M` \(in kg\) must be > 0.0 and finite, but is nan"),
        (lambda: jd.SDOF(omega=math.inf), r"Argument `omega` \(in rad/s\) must be > 0.0 and finite"),
        (lambda: jd.SDOF(zeta=1.0), r"Argument `zeta` must be in \[0.0, 1.0\)"),
        (lambda: jd.ImpactDamper(mu=0.0, d=0.1), r"Argument `mu` must be > 0.0"),
        (lambda: jd.ImpactDamper(mu=0.05, d=-0.1), r"Argument `d` \(in m\) must be >= 0.0 and finite"),
        (lambda: jd.KelvinVoigt(omega1=10.0, zeta1=-0.1), r"Argument `zeta1` must be >= 0.0"),
        (lambda: jd.KelvinVoigt(omega1=0.0, zeta1=0.1), r"Argument `omega1` \(in rad/s\) must be > 0.0"),
        (lambda: jd.Restitution(1.5), r"Argument `alpha` must be in \[0.0, 1.0\]"),
        (lambda: jd.Scene(jd.SDOF(), jd.ImpactDamper(0.05, 0.1), jd.InitialState(), 0.0),
         r"Argument `t1` \(in s\) must be > 0.0"),
        (lambda: jd.Exact(n_grid=4), r"Argument `n_grid` must be >= 8"),
        (lambda: jd.Exact(contact_block=0), r"Argument `contact_block` must be >= 1"),
        (lambda: jd.Smooth(eps=0.0), r"Argument `eps` must be > 0"),
        (lambda: jd.Hybrid(rtol=2.0), r"Argument `rtol` must be in \(0, 1\)"),
        (lambda: jd.simulate(jd.io.reference_scene(t1=1.0), n_save=1), r"Argument `n_save` must be >= 2"),
    ],
)
def test_bad_values_are_named(make, match):
    with pytest.raises((ValueError, TypeError), match=match):
        make()


def test_traced_bad_value_raises_inside_jit():
    scene = jd.io.reference_scene(t1=1.0)

    def rms(d):
        s = jd.Scene(scene.structure, jd.ImpactDamper(scene.damper.mu, d, scene.damper.contact), scene.initial, 1.0)
        return jd.simulate(s, n_save=2).rms_x1

    with pytest.raises(Exception, match=r"Argument `d` must be >= 0.0"):
        jax.jit(rms)(-0.1)


def test_traced_forcing_out_of_range_raises_inside_jit():
    """The traced checks cover the forcing as well as the structure and the damper (a sweep over
    Omega under jit): a traced Omega <= 0 raises, naming it, where it would otherwise pass into
    the grid steps and the forcing's states."""

    def rms(w):
        scene = jd.Scene(jd.SDOF(), jd.ImpactDamper(0.05, 0.1), jd.InitialState(), 1.0, jd.Harmonic(F=1.0, Omega=w))
        return jd.simulate(scene, n_save=2).rms_x1

    with pytest.raises(Exception, match=r"Argument `Omega` must be > 0.0"):
        jax.jit(rms)(-1.0)


def test_unsupported_route_names_the_alternative():
    scene = jd.Scene(jd.SDOF(), jd.ImpactDamper(0.05, 0.1, jd.HuntCrossley(1e6, 0.1)), jd.InitialState(v1=1.0), 1.0)
    with pytest.raises(NotImplementedError, match=r"exact route needs a piecewise-linear contact law.*Hybrid"):
        jd.simulate(scene, jd.Exact())
    with pytest.raises(NotImplementedError, match="restitution rule has none"):
        jd.simulate(jd.Scene(jd.SDOF(), jd.ImpactDamper(0.05, 0.1, jd.Restitution(0.5)), jd.InitialState(v1=1.0), 1.0),
                    jd.Smooth(eps=1e-5))


def _with(path, value):
    data = json.loads(json.dumps(REFERENCE_SCENE))
    obj = data
    for k in path[:-1]:
        obj = obj[k]
    if value is KeyError:
        del obj[path[-1]]
    else:
        obj[path[-1]] = value
    return data


@pytest.mark.parametrize(
    "data, match",
    [
        (_with(["damper", "contact", "law"], "coulomb"), r"damper.contact.law: must be one of kelvin-voigt"),
        (_with(["damper", "mu"], -1), r"damper.mu: must be > 0.0"),
        (_with(["damper", "d"], KeyError), r"damper.d: missing"),
        (_with(["damper", "contact", "zeta1"], "high"), r"damper.contact.zeta1: must be a number"),
        (_with(["structure", "Mass"], 1.0), r"structure.Mass: unknown key"),
        (_with(["t1"], -5), r"t1: must be > 0.0"),
        (_with(["structure", "M"], 0), r"structure.M: must be > 0.0"),
    ],
)
def test_scene_file_errors_name_the_key(data, match):
    with pytest.raises(SceneFileError, match=match):
        scene_from_dict(data)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "jaxdamper.cli", *args], capture_output=True, text=True)


def test_cli_malformed_file_is_one_line_no_traceback(tmp_path):
    """Through the `python -m jaxdamper.cli` entry point, in a subprocess."""
    f = tmp_path / "bad.json"
    f.write_text('{"structure": ')
    r = _cli("simulate", str(f), "--json")
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "malformed JSON" in r.stderr and "Traceback" not in r.stderr


def test_cli_simulate_json_contract(tmp_path, run_cli):
    f = tmp_path / "s.json"
    f.write_text(json.dumps(dict(REFERENCE_SCENE, t1=2.0)))
    rc, out, err = run_cli(["simulate", str(f), "--json", "--n-save", "5"])
    assert rc == 0, err
    out = json.loads(out)
    for key in ("t", "x1", "v1", "x2", "v2"):
        assert len(out[key]) == 5
    assert out["t"][0] == 0.0 and out["t"][-1] == 2.0
    assert set(out["impacts"][0]) == {"t_start", "t_end", "wall", "v_rel_before", "v_rel_after"}
    assert out["rms_x1"] > 0 and abs(out["energy"]["balance_residual"]) < 1e-9


def test_hybrid_step_limit_says_what_to_do():
    with pytest.raises(Exception, match=r"segment solve failed \(step limit or divergence\). Raise Hybrid\(max_steps"):
        jd.simulate(jd.io.reference_scene(t1=1.0), jd.Hybrid(max_steps=4), n_save=2)


def _run_fresh(code, env_extra=None, check=True):
    """Run `code` in a fresh interpreter without the caller's XLA settings."""
    import os

    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAXDAMPER_XLA_FLAGS")}
    env.update(env_extra or {})
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=check)


def _flags_after_configure(env_extra, calls=1):
    """What configure_xla_cpu returns, and XLA_FLAGS after it, in a fresh interpreter."""
    code = ("import os, jaxdamper as jd; print(os.environ.get('XLA_FLAGS', '') == os.environ.get('MINE', ''))\n"
            f"for _ in range({calls}): r = jd.configure_xla_cpu()\n"
            "print(r); print(os.environ.get('XLA_FLAGS', ''))")
    env = dict(env_extra)
    env["MINE"] = env_extra.get("XLA_FLAGS", "")
    untouched, tuned, flags = (_run_fresh(code, env).stdout.splitlines()[-3:] + [""])[:3]
    assert untouched == "True"  # importing jaxdamper leaves XLA_FLAGS alone
    return tuned == "True", flags


def test_import_starts_no_computation():
    """XLA reads XLA_FLAGS when its backend starts: a flag set after `import jaxdamper` must still
    be read (an unknown one aborts the process), or configure_xla_cpu() would come too late."""
    code = ("import os, jaxdamper, jaxdamper.cli, jaxdamper.paper.reproduce, jaxdamper.paper.bench\n"
            "import jaxdamper.plot\n"
            "os.environ['XLA_FLAGS'] = '--jaxdamper_test_unknown_flag'\n"
            "import jax.numpy as jnp; print(float(jnp.ones(())))")
    r = _run_fresh(code, check=False)
    assert r.returncode != 0 and "jaxdamper_test_unknown_flag" in r.stderr, (r.returncode, r.stdout, r.stderr[-500:])


@pytest.mark.skipif(not jax.lib.__version__.startswith("0.10."), reason="the XLA:CPU settings apply to jaxlib 0.10 only")
def test_configure_xla_cpu_adds_settings_once_and_never_over_the_users():
    # a clean environment gets every setting, once however often it is called
    tuned, flags = _flags_after_configure({}, calls=2)
    assert tuned
    assert flags.count("--xla_cpu_experimental_ynn_fusion_type=") == 1
    assert flags.count("xla_cpu_small_while_loop_byte_threshold=1000000000") == 1
    assert flags.count("--xla_cpu_use_fusion_emitters=false") == 1
    # a user's own choice of an option wins
    tuned, flags = _flags_after_configure({"XLA_FLAGS": "--xla_cpu_use_fusion_emitters=true"})
    assert tuned and flags.count("xla_cpu_use_fusion_emitters") == 1 and "emitters=true" in flags
    # a user's own backend options are left alone (the flag would replace them)
    mine = "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=0"
    tuned, flags = _flags_after_configure({"XLA_FLAGS": mine})
    assert tuned and flags.startswith(mine) and flags.count("xla_backend_extra_options") == 1
    # and JAXDAMPER_XLA_FLAGS=0 turns them all off
    tuned, flags = _flags_after_configure({"JAXDAMPER_XLA_FLAGS": "0"})
    assert not tuned and flags == ""


def test_configure_xla_cpu_warns_on_an_unmeasured_jaxlib(monkeypatch):
    from jaxdamper import _config

    monkeypatch.setattr(_config, "_jaxlib_version", lambda: ((0, 99), "0.99.1"))
    monkeypatch.delenv("JAXDAMPER_XLA_FLAGS", raising=False)
    monkeypatch.setenv("XLA_FLAGS", "--mine")
    monkeypatch.setattr(_config, "_applied", False)
    assert issubclass(jd.XlaCpuSettingsWarning, UserWarning)
    with pytest.warns(jd.XlaCpuSettingsWarning, match=r"measured on jaxlib 0\.10, not 0\.99\.1"):
        assert jd.configure_xla_cpu() is False
    import os

    assert os.environ["XLA_FLAGS"] == "--mine"  # nothing applied


def test_xla_tuned_is_a_deprecated_alias():
    with pytest.warns(DeprecationWarning, match="configure_xla_cpu"):
        assert isinstance(jd.XLA_TUNED, bool)


def test_the_paper_application_keeps_its_old_import_paths():
    import jaxdamper.bench
    import jaxdamper.paper.bench
    import jaxdamper.paper.reproduce
    import jaxdamper.reproduce

    assert jaxdamper.reproduce is jaxdamper.paper.reproduce and jaxdamper.bench is jaxdamper.paper.bench
    from jaxdamper.reproduce import clearance_scene, linear_scene  # noqa: F401  (experiments' scenes)


def test_the_library_never_imports_the_paper_application():
    code = "import sys, jaxdamper; print(any(m.startswith('jaxdamper.paper') for m in sys.modules))"
    assert _run_fresh(code).stdout.strip() == "False"


def test_version_comes_from_the_package_metadata():
    import importlib.metadata

    assert jd.__version__ == importlib.metadata.version("jaxdamper")


# a scene-file key of the reference scene for each ranged parameter, and the constructor it reaches
_REF_KEYS = {"M": ("structure", "M"), "omega": ("structure", "omega"), "zeta": ("structure", "zeta"),
             "mu": ("damper", "mu"), "d": ("damper", "d"), "omega1": ("damper", "contact", "omega1"),
             "zeta1": ("damper", "contact", "zeta1"), "t1": ("t1",)}


@pytest.mark.parametrize("key", sorted(_REF_KEYS))
def test_one_declared_range_for_constructor_and_scene_file(key):
    """The constructors and the scene-file loader read one table (`_validate.RANGES`): at each
    declared bound both accept the same side and refuse the other."""
    import copy

    from jaxdamper._validate import RANGES

    r = RANGES[key]
    path = _REF_KEYS[key]
    cases = []
    for bound, is_open, step in ((r.lo, r.lo_open, -1.0), (r.hi, r.hi_open, 1.0)):
        if bound is not None:
            cases += [(bound, not is_open), (bound + step * 1e-3, False), (bound - step * 1e-3, True)]
    assert cases, key
    for value, ok in cases:
        data = copy.deepcopy(REFERENCE_SCENE)
        obj = data
        for k in path[:-1]:
            obj = obj[k]
        obj[path[-1]] = value
        if ok:
            scene_from_dict(data)
            continue
        with pytest.raises(SceneFileError, match=r"^" + ".".join(path).replace(".", r"\.") + ":"):
            scene_from_dict(data)
        with pytest.raises(ValueError, match=rf"Argument `{key}`"):
            kw = {k: v for k, v in REFERENCE_SCENE["structure"].items() if k != "kind"}
            if path[0] == "structure":
                jd.SDOF(**{**kw, key: value})
            elif key in ("mu", "d"):
                jd.ImpactDamper(**{"mu": 0.05, "d": 0.1, key: value})
            elif key in ("omega1", "zeta1"):
                jd.KelvinVoigt(**{"omega1": 300.0, "zeta1": 0.1, key: value})
            else:
                ref = jd.io.reference_scene()
                jd.Scene(ref.structure, ref.damper, ref.initial, value)


def test_bench_sweep_ratios_are_per_trajectory_against_the_scipy_baseline():
    """`bench.sweep_ratios`: a sweep's trajectories per second against the tuned scipy
    baseline's milliseconds for one trajectory (5000/s is 0.2 ms a trajectory; against 300 ms,
    1500x), on every forward sweep present and on no other entry; without a baseline, nothing."""
    from jaxdamper.paper.bench import sweep_ratios

    t = {"exact_vs_fastest_scipy_at_rms_err_1e-10": {"scipy_ms": 300.0},
         "sweep": {"trajectories_per_s": 5000.0}, "sweep_sharded": {"trajectories_per_s": 10000.0},
         "sweep_grad": {"trajectories_per_s": 500.0}}
    out = sweep_ratios(t)
    assert out["sweep"]["per_trajectory_vs_scipy"] == {"ratio": 1500.0, "scipy_ms": 300.0, "target": 1000}
    assert out["sweep_sharded"]["per_trajectory_vs_scipy"]["ratio"] == 3000.0
    assert "per_trajectory_vs_scipy" not in out["sweep_grad"]
    assert "per_trajectory_vs_scipy" not in sweep_ratios({"sweep": {"trajectories_per_s": 1.0}})["sweep"]
