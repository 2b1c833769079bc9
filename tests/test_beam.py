"""The cantilever beam (Section 4): modes, the single-mode limit, convergence, gradients, inputs."""

import json
import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdamper as jd
from jaxdamper import _beam as B

# tabulated roots of cos(b) cosh(b) + 1 = 0 (Blevins, Formulas for natural frequency, Table 8-1)
BLEVINS = [1.87510406871196, 4.69409113297417, 7.85475743823761, 10.9955407348755, 14.1371683910465]


def test_frequency_roots_to_machine_precision():
    beta = B.frequency_roots(40)
    assert np.max(np.abs(beta[:5] - BLEVINS)) < 1e-13
    # the residual of the bounded form cos b + sech b is the rounding of b itself: eps * b
    eps = np.finfo(float).eps
    assert np.all(np.abs(np.cos(beta) + 1 / np.cosh(beta)) < 2 * eps * beta)
    assert np.all(np.abs(beta - (2 * np.arange(1, 41) - 1) * np.pi / 2) < 0.31)  # one root per asymptote


def test_thirty_modes_orthonormal_and_textbook_form_loses_digits():
    """Gauss-Legendre with 600 nodes integrates products of 30 modes to round-off; the stable
    shapes are orthonormal to 1e-10 (measured 4e-14) with tip values 2(-1)^(i+1). The printed
    form of Eq. 33 agrees with them to round-off for the first modes and loses every digit by
    the twelfth (measured 0.24 absolute), which is why the stable form exists."""
    beta = B.frequency_roots(30)
    xq, wq = B.gauss_legendre(600)
    psi = np.asarray(B.mode_shape(beta[:, None], xq[None, :]))
    gram = (psi * wq) @ psi.T
    assert np.max(np.abs(gram - np.eye(30))) < 1e-10
    assert np.allclose(np.asarray(B.mode_shape(beta, 1.0)), 2 * (-1.0) ** np.arange(30), atol=1e-12)
    text = B.mode_shape_textbook(beta[:, None], xq[None, :])
    err = np.max(np.abs(text - psi), axis=1)
    assert err[0] < 1e-13 and err[11] > 1e-2
    # psi'''' = beta^4 psi: the stable second derivative against central differences of it
    h = 1e-4
    for i in (0, 9, 29):
        x = 0.37
        d2 = lambda x: B.mode_shape(beta[i], x, 2)  # noqa: E731
        d4 = (d2(x + h) - 2 * d2(x) + d2(x - h)) / h**2
        assert abs(float(d4) - beta[i] ** 4 * float(B.mode_shape(beta[i], x))) < 1e-5 * beta[i] ** 4


LAW = jd.Clamped(jd.KelvinVoigt.from_stiffness(0.8e5, 20.0, 2.1e-3))


def beam_scene(modes=4, t1=0.01, x0=0.59, d=1e-3, P=0.05):
    return jd.Scene(jd.CantileverBeam(0.6, 2700.0, 7e10, 3.6e-4, 2.7e-8, zeta=0.02, modes=modes),
                    jd.BeamDamper(2.1e-3, x0, d, LAW), jd.BeamInitial(P=P), t1=t1)


def test_single_mode_is_the_mapped_sdof_model():
    """One mode kept: the beam is the SDOF model with M = M1/psi1(x0)^2, omega = omega1,
    mu = m psi1(x0)^2/M1, x1 = psi1(x0) q1. The two are computed in different coordinates
    (the beam's are balanced, omega q), so they differ by round-off, which this stiff, heavily
    damped contact amplifies about 50x per contact (measured: contact times differ by 1e-16,
    3e-14, 2e-12 s). Asserted: up to the second contact 1e-10 of the amplitude (measured 3e-11),
    over all 20 ms 1e-8 (measured 1.3e-9), contact times to 1e-10 s."""
    sc = beam_scene(modes=1, t1=0.02)
    e = jd.effective_sdof(sc)
    v1 = float(B.mode_shape(B.frequency_roots(1), 0.59 / 0.6)[0]) * 0.05 * 2.0 / float(sc.structure.modal_mass)  # impulse at the tip
    sd = jd.Scene(jd.SDOF(e["M"], e["omega"], e["zeta"]), jd.ImpactDamper(e["mu"], 1e-3, LAW),
                  jd.InitialState(0.0, v1, 0.0, 0.0), t1=0.02)
    tb, ts = jd.simulate(sc, n_save=201), jd.simulate(sd, n_save=201)
    assert int(tb.impacts.count) == int(ts.impacts.count) >= 3
    tb_imp, ts_imp = tb.impacts.as_list(), ts.impacts.as_list()
    assert max(abs(a["t_start"] - b["t_start"]) for a, b in zip(tb_imp, ts_imp)) < 1e-10
    early = np.asarray(ts.ts) < ts_imp[1]["t_start"]
    for a, b in ((tb.x1, ts.x1), (tb.x2, ts.x2), (tb.v1, ts.v1)):
        scale = float(jnp.max(jnp.abs(b)))
        err = np.abs(np.asarray(a - b))
        assert err[early].max() < 1e-10 * scale and err.max() < 1e-8 * scale
    assert abs(float(tb.rms_x1) - float(ts.rms_x1)) < 1e-8 * float(ts.rms_x1)


@pytest.fixture(scope="module")
def beam4():
    return jd.simulate(beam_scene(modes=4, t1=0.05), n_save=201)


def test_beam_energy_account_closes_and_contacts_happen(beam4):
    """Energy balance over 50 ms with ~10 contacts closes to 1e-8 of the initial energy
    (measured 2e-10: the contact is 14x faster than mode 1 and the states span 1e-5 to 1 in
    size, so round-off in the Gramians is larger than on the SDOF reference scene)."""
    assert int(beam4.impacts.count) >= 5
    assert float(jnp.max(jnp.abs(beam4.energy.residual()))) < 1e-8
    assert float(beam4.energy.dissipated_contact[-1]) > 0


def test_modal_truncation_converges():
    """Tip RMS over the first 5 ms (the impulse and the first contacts) with 1, 4 (the scene's
    'auto') and 8 modes: 'auto' is within 1e-3 of 8 modes (measured 2.6e-4) and ten times
    closer to it than one mode is (measured 40x). Over longer horizons the impact sequence
    itself is sensitive (a mode more can add or remove a grazing contact), so convergence is
    judged on this window; `experiments/beam.py` charts it."""
    rms = {n: float(jd.simulate(beam_scene(modes=n, t1=0.005), n_save=2).rms_tip) for n in (1, 4, 8)}
    assert beam_scene(modes="auto").structure.modes == 4
    assert abs(rms[4] - rms[8]) < 1e-3 * rms[8], rms
    assert abs(rms[4] - rms[8]) < 0.1 * abs(rms[1] - rms[8]), rms


def test_beam_gradients_match_finite_differences():
    """d(tip RMS)/d(x0, d, zeta1) over 10 ms (4 contacts): AD through the switching times
    against central differences with relative step 1e-3. The values carry ~5e-12 relative
    noise (switching times are polished to round-off of a stiff contact), which spoils
    differences below a step of 1e-4; at 1e-3 truncation leaves ~1e-6 (measured agreement
    2e-6, 3e-6, 7e-6), so the tolerance is 2e-5."""
    sc = beam_scene(modes=2, t1=0.01)
    f = jd.objective_fn(sc, "rms-tip")
    p = jd.get_params(sc, ["x0", "d", "zeta1"])
    g = jax.grad(f)(p)
    fj = jax.jit(f)
    for k in p:
        h = 1e-3 * float(p[k])
        fd = (float(fj({**p, k: p[k] + h})) - float(fj({**p, k: p[k] - h}))) / (2 * h)
        assert abs(float(g[k]) - fd) <= 2e-5 * abs(fd), (k, float(g[k]), fd)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(l=-0.6), r"`l` \(in .*\) must be > 0"),
        (dict(rho=0.0), r"`rho` \(in .*\) must be > 0"),
        (dict(E=float("nan")), r"`E` \(in .*\) must be > 0"),
        (dict(S=-1.0), r"`S` \(in .*\) must be > 0"),
        (dict(I=0.0), r"`I` \(in .*\) must be > 0"),
        (dict(zeta=1.5), "`zeta` must be in"),
        (dict(modes=0), "`modes` must be 'auto' or an integer"),
    ],
)
def test_bad_beam_inputs_are_named(kwargs, match):
    args = dict(l=0.6, rho=2700.0, E=7e10, S=3.6e-4, I=2.7e-8, zeta=0.02)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        jd.CantileverBeam(**args)


def test_damper_outside_the_beam_is_refused():
    with pytest.raises(ValueError, match=r"`x0` must be in \[0, l\]"):
        beam_scene(x0=0.7)
    with pytest.raises(ValueError, match=r"`x0` \(in m\) must be >= 0"):
        beam_scene(x0=-0.1)
    with pytest.raises(ValueError, match=r"`m` \(in kg\) must be > 0"):
        jd.BeamDamper(0.0, 0.3, 1e-3, LAW)
    with pytest.raises(NotImplementedError, match="beam runs on the exact route"):
        jd.simulate(beam_scene(), jd.Hybrid())


def test_scene_file_and_cli_modes(tmp_path):
    f = tmp_path / "beam.json"
    f.write_text(json.dumps(jd.io.TABLE1_SCENE))
    sc = jd.io.load_scene(f)
    assert sc.is_beam and sc.structure.modes == 4
    assert jd.io.scene_from_dict(jd.io.scene_to_dict(sc)).structure.modes == 4
    bad = dict(jd.io.TABLE1_SCENE, damper=dict(jd.io.TABLE1_SCENE["damper"], x0=0.8))
    with pytest.raises(jd.io.SceneFileError, match=r"damper.x0: must be >= 0.0 and <= 0.6"):
        jd.io.scene_from_dict(bad)
    r = subprocess.run([sys.executable, "-m", "jaxdamper.cli", "modes", str(f), "--n", "3", "--json"],
                       capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    w = out["omega"]
    assert len(w) == 3 and w == sorted(w)
    # omega_i = beta_i^2 sqrt(EI / (rho S l^4)) from Table 1 (not the paper's 138.2 rad/s)
    assert abs(w[0] - BLEVINS[0] ** 2 * math.sqrt(7e10 * 2.7e-8 / (2700 * 3.6e-4 * 0.6**4))) < 1e-9 * w[0]
    assert out["modal_mass"][0] == pytest.approx(2700 * 3.6e-4 * 0.6, rel=1e-12)


def test_rotating_base_term_is_the_southwell_stiffening():
    """Eq. 29's rotating-base term (off by default): its modal matrix is symmetric and positive
    definite (it is -(P W')' with P = (l - x)(a + (l + x)/2) > 0 on [0, l), whose boundary terms
    vanish at the clamp and the free end), and per unit modal mass its first entry is the
    Southwell coefficient of a uniform cantilever on a hub of radius 0, 1.1933 (the Rayleigh
    quotient of the first non-rotating mode, the value tabulated in the rotating-beam
    literature; 1e-4 is the quotation's precision). One rotating mode then oscillates at
    sqrt(omega_1^2 + 1.1933 phi_dot^2): the simulated tip follows that sine to 1e-11 (round-off
    of the exact route, measured 4e-13)."""
    beta = B.frequency_roots(3)
    K = np.asarray(B.rotation_stiffness(beta, 0.6, 0.0))
    assert np.max(np.abs(K - K.T)) < 1e-10 * np.max(np.abs(K))
    assert np.all(np.linalg.eigvalsh(K) > 0)
    assert abs(K[0, 0] / 0.6 - 1.1933) < 1e-4
    Ka = np.asarray(B.rotation_stiffness(beta, 0.6, 0.1))
    assert Ka[0, 0] > K[0, 0]  # a hub stiffens further
    pd = 200.0
    sc = jd.io.table1_scene(t1=0.02, structure={"modes": 1, "zeta": 0.0, "phi_dot": pd}, damper={"d": 1.0})
    ts = jnp.linspace(0.0, 0.02, 201)
    tip = np.asarray(jd.simulate(sc, ts=ts).tip)
    wr = math.sqrt(float(sc.structure.omega[0]) ** 2 + K[0, 0] / 0.6 * pd**2)
    pred = tip[1] / math.sin(wr * float(ts[1])) * np.sin(wr * np.asarray(ts))
    assert np.max(np.abs(tip - pred)) < 1e-11 * np.max(np.abs(tip))
    still = jd.io.table1_scene(t1=0.02, structure={"modes": 1, "zeta": 0.0}, damper={"d": 1.0})
    assert not still.structure.rotating and sc.structure.rotating


def test_gradient_descent_on_the_beam_finds_the_sweep_optimum():
    """CI size of experiments/beam_design.py (which optimises x0, d and zeta1 together): the
    clearance of the Table 1 damper for the tip RMS over the first 0.05 s. The raw objective is
    rough in d (a cliff where contact stops, near 1.6 mm, and wiggles before it: L-BFGS on it
    stalls, measured in the experiment), so Adam descends its 5% log-normal smoothing from
    d = 1 mm. Measured: Adam ends at 1.44 mm, 0.08% above the best point of a sweep of the same
    smoothed objective (1.41 mm); the tolerance 0.5% is the sweep's resolution (8% spacing in
    d), and the end point must lie inside the sweep's best bracket."""
    import optax

    sc = jd.io.table1_scene(t1=0.05)
    f = jd.objective_fn(sc, "rms-tip", jd.Exact(max_events=256))
    sm = jd.smoothed_objective(f, {"d": 0.05}, order=4, relative=True)
    smj = jax.jit(sm)
    ds = np.geomspace(0.8e-3, 1.8e-3, 11)
    sweep = np.array([float(smj({"d": d})) for d in ds])
    res = jd.optimise(sm, {"d": 1e-3}, optimiser=optax.adam(0.1), bounds={"d": (1e-4, 5e-3)}, max_steps=25)
    assert res.value_end <= 1.005 * sweep.min(), (res.optimum, res.value_end, sweep.min())
    k = int(np.argmin(sweep))
    assert ds[max(k - 1, 0)] <= res.optimum["d"] <= ds[min(k + 1, len(ds) - 1)], (res.optimum, ds[k])
    bare = float(jd.simulate(jd.io.table1_scene(t1=0.05, damper={"d": 10.0}), n_save=2).rms_tip)
    assert res.value_end < 0.96 * bare  # the damper helps: about 5% over this window
