"""Steady states and frequency-response curves against closed forms, finite differences and
brute-force transients. One module, so that the period map's two compiled functions (forward
and Jacobian) are shared by every test of a scene structure."""

import json
import math

import numpy as np
import pytest

import jaxdamper as jd
from jaxdamper import _periodic

# a frequency response runs many shooting solves: compiled as users' programs (tests/conftest.py)
pytestmark = pytest.mark.xla_optimised

TWO_PI = 2.0 * math.pi


def _forced(Omega, d=0.0795774715459477, F=0.2, initial=None, **contact):
    """The reference structure and damper (Kelvin-Voigt, omega1 = 50 omega) under F cos(Omega t)."""
    law = jd.KelvinVoigt(omega1=contact.get("omega1", 100 * math.pi), zeta1=contact.get("zeta1", 0.1))
    return jd.Scene(
        jd.SDOF(M=1.0, omega=TWO_PI, zeta=0.01),
        jd.ImpactDamper(mu=0.05, d=d, contact=law),
        jd.InitialState(*(initial if initial is not None else (0.0, 0.0, 0.0, 0.0))),
        t1=1.0,
        forcing=jd.Harmonic(F=F, Omega=Omega, phase=contact.get("phase", 0.0)),
    )


# ------------------------------------------------------------------ the linear limit (a TMD)
TMD = dict(M=1.0, omega=TWO_PI, zeta=0.01, mu=0.05, omega1=0.95 * TWO_PI, zeta1=0.1, F=1.0)


def _tmd_scene(Omega, phase=0.3):
    p = TMD
    return jd.Scene(
        jd.SDOF(M=p["M"], omega=p["omega"], zeta=p["zeta"]),
        jd.ImpactDamper(mu=p["mu"], d=0.0, contact=jd.KelvinVoigt(p["omega1"], p["zeta1"])),
        jd.InitialState(),
        t1=1.0,
        forcing=jd.Harmonic(F=p["F"], Omega=Omega, phase=phase),
    )


def _tmd_matrices():
    """The linear 2-dof system z' = A z + b F cos(...) in (x1, v1, x2, v2), written out here."""
    p = TMD
    w, z, mu, w1, z1 = p["omega"], p["zeta"], p["mu"], p["omega1"], p["zeta1"]
    k1m, c1m = w1**2, 2 * z1 * w1  # per unit impact mass
    A = np.array([
        [0, 1, 0, 0],
        [-(w**2) - mu * k1m, -2 * z * w - mu * c1m, mu * k1m, mu * c1m],
        [0, 0, 0, 1],
        [k1m, c1m, -k1m, -c1m],
    ])
    b = np.array([0, 1.0 / p["M"], 0, 0])
    return A, b


def _tmd_steady(Omega, phase):
    """The closed-form steady state: z(t) = Re(Z e^{i(Omega t + phase)}), Z = (i Omega - A)^-1 b F."""
    A, b = _tmd_matrices()
    Z = np.linalg.solve(1j * Omega * np.eye(4) - A, b * TMD["F"])
    return np.real(Z * np.exp(1j * phase)), np.abs(Z)


@pytest.mark.parametrize("ratio", [0.8, 0.97, 1.0, 1.25])
def test_linear_limit_against_closed_form(ratio):
    Omega = ratio * TMD["omega"]
    ss = jd.periodic(_tmd_scene(Omega), settle=0, guess=np.zeros(4))
    z_exact, mod = _tmd_steady(Omega, 0.3)
    # the shooting map is affine here: Newton lands in one step, to float64 round-off of the
    # exact route's propagators (about 1e-14 of the state); 1e-10 leaves room for the
    # conditioning of J - I (lightly damped: 1/(1 - |multiplier|) ~ 10)
    np.testing.assert_allclose(ss.state0, z_exact, rtol=0, atol=1e-10 * np.max(mod))
    assert ss.amplitude_x1 == pytest.approx(mod[0], rel=1e-10)
    assert ss.rms_x1 == pytest.approx(mod[0] / math.sqrt(2.0), rel=1e-10)
    A, _ = _tmd_matrices()
    expected = np.exp(np.linalg.eigvals(A) * ss.period)
    for m in expected:  # each closed-form multiplier is one of the computed ones
        assert np.min(np.abs(ss.multipliers - m)) < 1e-10
    assert ss.stable and not ss.neutral.any()


def test_linear_limit_subharmonic_is_the_same_orbit():
    """A T-periodic orbit is 2T-periodic too; its multipliers are the squares."""
    Omega = 0.9 * TMD["omega"]
    one = jd.periodic(_tmd_scene(Omega), settle=0, guess=np.zeros(4))
    two = jd.periodic(_tmd_scene(Omega), subharmonic=2, settle=0, guess=np.zeros(4))
    assert two.period == pytest.approx(2 * one.period, rel=1e-15)
    np.testing.assert_allclose(two.state0, one.state0, atol=1e-10 * one.amplitude_x1)
    np.testing.assert_allclose(np.sort(np.abs(two.multipliers)), np.sort(np.abs(one.multipliers) ** 2), rtol=1e-9)


def test_linear_frequency_response_against_closed_form():
    """Continuation across both resonance peaks of the TMD: every point on the closed form."""
    Omegas = np.linspace(0.8, 1.2, 41) * TMD["omega"]
    fr = jd.frequency_response(_tmd_scene(Omegas[0]), Omegas, both_ends=False, seeds=[np.zeros(4)])
    assert fr.Omega.min() == pytest.approx(Omegas[0]) and fr.Omega.max() >= Omegas[-1]
    exact = np.array([_tmd_steady(W, 0.3)[1][0] for W in fr.Omega])
    np.testing.assert_allclose(fr.amplitude_x1, exact, rtol=1e-9)  # the shooting tol, 1e-10, scaled
    assert np.all(fr.stable) and not fr.bifurcations
    # the steps follow the requested spacing in Omega (and refine where the state turns)
    assert np.max(np.diff(np.sort(fr.Omega))) <= (Omegas[1] - Omegas[0]) * (1 + 1e-9)


# ------------------------------------------------------------------ clearance larger than the motion
def test_large_clearance_is_the_bare_oscillator():
    Omega = 5.0
    scene = _forced(Omega, d=1.0, initial=(0.0, 0.0, 0.1, 0.0))
    ss = jd.periodic(scene, settle=0, guess=np.array([0.0, 0.0, 0.1, 0.0]))
    w, z = TWO_PI, 0.01
    H = 0.2 / (w**2 - Omega**2 + 2j * z * w * Omega)  # x1 = Re(H e^{i Omega t})
    assert ss.impacts_per_period == 0
    assert ss.amplitude_x1 == pytest.approx(abs(H), rel=1e-10)
    np.testing.assert_allclose(ss.state0[:2], [H.real, -Omega * H.imag], atol=1e-10 * abs(H))
    assert ss.state0[2] == pytest.approx(0.1, abs=1e-12) and abs(ss.state0[3]) < 1e-12  # rests where it was
    # the coasting impact mass: a Jordan block at 1, marked neutral; the structure's pair is
    # exp(lambda T) of the bare oscillator
    assert ss.neutral.sum() == 2 and ss.stable
    lam = -z * w + 1j * w * math.sqrt(1 - z**2)
    for m in (np.exp(lam * ss.period), np.exp(np.conj(lam) * ss.period)):
        assert np.min(np.abs(ss.multipliers[~ss.neutral] - m)) < 1e-10


# ------------------------------------------------------------------ impacting orbits
@pytest.fixture(scope="module")
def rattling():
    """The reference damper rattling against both walls at Omega = 4.5 (2 contacts per period)."""
    scene = _forced(4.5, initial=(0.0, 1.0, 0.0, 1.0))
    return scene, jd.periodic(scene)


def test_rattling_orbit(rattling):
    scene, ss = rattling
    assert ss.impacts_per_period == 2 and ss.stable and ss.residual < 1e-11
    # symmetric two-impact orbit: half a period later the state is mirrored
    prob = _periodic._Problem.make(scene)
    frac = np.asarray(prob.frac).copy()
    frac[0] = 0.5
    _, aux = prob.flow(ss.state0, frac=frac)
    np.testing.assert_allclose(aux["zs"][0], -ss.state0, atol=1e-9 * np.max(np.abs(ss.state0)))
    # the amplitude sits at a zero of v1, found by Newton on the exact flow
    frac[0] = ss.t_amplitude / ss.period
    _, aux = prob.flow(ss.state0, frac=frac)
    x1, v1 = aux["zs"][0, 0], aux["zs"][0, 1]
    assert abs(x1) == pytest.approx(ss.amplitude_x1, rel=1e-14)
    assert abs(v1) < 1e-10 * ss.amplitude_x1 * ss.Omega
    # and no sample of a fine grid exceeds it
    traj = jd.steady_trajectory(scene, ss, n_save=2001)
    assert np.max(np.abs(np.asarray(traj.x1))) <= ss.amplitude_x1 * (1 + 1e-12)
    assert traj.rms_x1 == pytest.approx(ss.rms_x1, rel=1e-10)


def test_monodromy_against_central_differences(rattling):
    """J (forward mode through the switching times) against central differences of the period
    map. Step h = 1e-6 of each state's scale: truncation O(h^2) ~ 1e-12 and round-off
    ~ 1e-16/h ~ 1e-10 of the scale; the bound 1e-7 is that with the map's curvature ~1e3."""
    scene, ss = rattling
    prob = _periodic._Problem.make(scene)
    sc = prob.scale(ss.state0)
    J_fd = np.zeros((4, 4))
    for i in range(4):
        e = np.zeros(4)
        e[i] = 1e-6 * sc[i]
        J_fd[:, i] = (prob.flow(ss.state0 + e)[0] - prob.flow(ss.state0 - e)[0]) / (2 * e[i])
    Js = ss.monodromy * sc[None, :] / sc[:, None]  # scaled, so all entries are comparable
    Js_fd = J_fd * sc[None, :] / sc[:, None]
    np.testing.assert_allclose(Js, Js_fd, atol=1e-7 * np.max(np.abs(Js)))
    lam_fd = np.linalg.eigvals(J_fd)
    for m in ss.multipliers:
        assert np.min(np.abs(lam_fd - m)) < 1e-6


def test_phase_changes_only_the_section(rattling):
    """Another forcing phase moves the Poincare section along the same orbit: amplitude, RMS and
    multipliers are the same."""
    scene, ss = rattling
    other = _forced(4.5, initial=(0.0, 1.0, 0.0, 1.0), phase=1.0)
    ss2 = jd.periodic(other, guess=_time_shift(scene, ss, 1.0 / 4.5))
    assert ss2.amplitude_x1 == pytest.approx(ss.amplitude_x1, rel=1e-10)
    assert ss2.rms_x1 == pytest.approx(ss.rms_x1, rel=1e-10)
    np.testing.assert_allclose(np.abs(ss2.multipliers), np.abs(ss.multipliers), rtol=1e-8)


def _time_shift(scene, ss, dt):
    prob = _periodic._Problem.make(scene)
    frac = np.asarray(prob.frac).copy()
    frac[0] = dt / ss.period
    return prob.flow(ss.state0, frac=frac)[1]["zs"][0]


def test_newton_failure_names_the_cause():
    scene = _forced(4.5)
    with pytest.raises(jd.PeriodicOrbitError, match="no periodic orbit near the guess"):
        jd.periodic(scene, guess=np.zeros(4), max_iter=0)  # at rest: far from any orbit


def test_bad_input():
    free = jd.io.reference_scene()
    with pytest.raises(ValueError, match="forcing"):
        jd.periodic(free)
    with pytest.raises(ValueError, match="subharmonic"):
        jd.periodic(_forced(4.5), subharmonic=0)
    with pytest.raises(ValueError, match="guess"):
        jd.periodic(_forced(4.5), guess=np.zeros(3))
    with pytest.raises(ValueError, match="Omegas"):
        jd.frequency_response(_forced(4.5), [5.0])


# ------------------------------------------------------------------ frequency response
@pytest.fixture(scope="module")
def curve():
    Omegas = np.linspace(4.0, 5.2, 25)
    return Omegas, jd.frequency_response(_forced(4.0), Omegas)


def test_frequency_response_finds_coexisting_branches(curve):
    Omegas, fr = curve
    kinds = {int(b): set(fr.impacts_per_period[fr.branch == b].tolist()) for b in np.unique(fr.branch)}
    assert {0} in kinds.values() and {2} in kinds.values()  # resting and rattling branches
    for b in fr.bifurcations:  # every reported bifurcation lies on a branch in the band
        assert Omegas[0] - 1e-9 <= b["Omega"] <= Omegas[-1] + (Omegas[1] - Omegas[0])


@pytest.mark.parametrize("Omega", [4.3, 4.9])
def test_transients_settle_on_stable_points_of_the_curve(curve, Omega):
    """Brute force: long transients from states unlike the seeds settle (to 1e-9 of the period
    map) on an orbit whose amplitude is one of the curve's stable amplitudes at that Omega
    (interpolated along a branch between its two points bracketing Omega: the curve's spacing
    0.05 rad/s bounds that interpolation's error by 1e-3 of the amplitude, from its curvature)."""
    _, fr = curve
    prob = _periodic._Problem.make(_forced(Omega))
    for start in ([0.02, 0.0, -0.03, 0.0], [0.0, -0.4, 0.01, 0.6], [0.0, 0.2, 0.0, -0.8]):
        z = np.array(start)
        for _ in range(600):
            zT, _ = prob.flow(z, Omega)
            done = np.max(np.abs(zT - z) / prob.scale(zT, Omega)) < 1e-9
            z = zT
            if done:
                break
        assert done, "the transient did not settle"
        amp = _periodic._amplitude(prob, z, Omega, prob.flow(z, Omega)[1])[0]
        candidates = []
        for b in np.unique(fr.branch):
            idx = np.nonzero(fr.branch == b)[0]
            W, A, S = fr.Omega[idx], fr.amplitude_x1[idx], fr.stable[idx]
            for i in range(len(W) - 1):
                if (W[i] - Omega) * (W[i + 1] - Omega) <= 0 and S[i] and S[i + 1]:
                    w = (Omega - W[i]) / (W[i + 1] - W[i])
                    candidates.append(A[i] + w * (A[i + 1] - A[i]))
        assert min(abs(c - amp) for c in candidates) < 1e-3 * amp, (amp, candidates)


def test_stability_changes_are_reported_as_bifurcations():
    """Where the rattling orbit loses stability the curve reports a bifurcation between the
    two points (here a real multiplier through +1 with no fold: a symmetry-breaking branch
    point of the symmetric two-impact orbit)."""
    fr = jd.frequency_response(_forced(5.1, initial=(0.0, 1.0, 0.0, 1.0)), np.linspace(5.1, 5.5, 9),
                               both_ends=False, seeds=[np.array([0.0, 1.0, 0.0, 1.0])])
    changes = [i for i in range(len(fr.Omega) - 1)
               if fr.branch[i] == fr.branch[i + 1] and fr.stable[i] != fr.stable[i + 1]]
    assert changes
    for i in changes:
        kinds = [b["kind"] for b in fr.bifurcations if b["between"] == [i, i + 1]]
        assert kinds, f"no bifurcation reported where stability changes between points {i} and {i + 1}"
    b = next(b for b in fr.bifurcations if b["between"][0] in changes)
    assert b["kind"] == "branch-point" and 5.3 < b["Omega"] < 5.4
    lam = fr.multipliers[b["between"][1]]
    assert np.max(np.abs(lam)) > 1 and abs(lam[0].imag) < 1e-12 and lam[0].real > 1  # through +1


# ------------------------------------------------------------------ the CLI contracts
def test_cli_steady_and_frf_json(tmp_path, capsys):
    from jaxdamper import cli

    path = tmp_path / "forced.json"
    data = jd.io.scene_to_dict(_forced(4.5, initial=(0.0, 1.0, 0.0, 1.0)))
    path.write_text(json.dumps(data))
    assert cli.main(["steady", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"period", "state0", "amplitude_x1", "rms_x1", "impacts_per_period", "multipliers",
                        "stable", "residual"}
    assert set(out["state0"]) == {"x1", "v1", "x2", "v2"} and out["impacts_per_period"] == 2
    mods = [math.hypot(*m) for m in out["multipliers"]]
    assert mods == sorted(mods, reverse=True) and out["stable"] is True
    assert cli.main(["frf", str(path), "--Omega", "4.4:4.6:3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"Omega", "amplitude_x1", "stable", "impacts_per_period", "branch", "bifurcations"}
    assert len(out["Omega"]) == len(out["amplitude_x1"]) == len(out["branch"]) >= 3
    # without --json: the figure and the JSON beside it
    assert cli.main(["steady", str(path), "--out", str(tmp_path / "fig")]) == 0
    assert (tmp_path / "fig" / "steady.png").stat().st_size > 0
    assert json.loads((tmp_path / "fig" / "steady.json").read_text())["impacts_per_period"] == 2
    capsys.readouterr()
    # errors: one line naming the key
    free = tmp_path / "free.json"
    free.write_text(json.dumps(jd.io.scene_to_dict(jd.io.reference_scene())))
    assert cli.main(["steady", str(free), "--json"]) == 2
    assert "forcing" in capsys.readouterr().err
    assert cli.main(["frf", str(path), "--Omega", "5:4:10", "--json"]) == 2
    assert "--Omega" in capsys.readouterr().err


# ------------------------------------------------------------------ design for forced response
from jaxdamper import _design, analytic  # noqa: E402

MU = 0.05


def _undamped_tmd(f, zeta1):
    """A TMD of mass ratio 0.05 on an undamped primary (the linear limit d = 0)."""
    return jd.Scene(jd.SDOF(M=1.0, omega=TWO_PI, zeta=0.0),
                    jd.ImpactDamper(mu=MU, d=0.0, contact=jd.KelvinVoigt(f * TWO_PI, zeta1)),
                    jd.InitialState(), t1=1.0, forcing=jd.Harmonic(F=1.0, Omega=TWO_PI))


BAND = (0.7 * TWO_PI, 1.3 * TWO_PI)
PEAKS = dict(n=31, seeds=[np.zeros(4)], both_ends=False)


def test_peak_gradients_against_finite_differences():
    """The peaks' gradients (implicit function theorem on the shooting equations, envelope
    theorem in t and Omega) against central differences of the located peaks. Step 1e-5:
    truncation ~h^2 |P'''| ~ 1e-9 and the peak solve's tolerance (dA/dOmega to 1e-9 of A, whose
    effect on the peak is second order) keep the difference near 1e-8 of the gradient."""
    f, z1 = analytic.den_hartog_tmd(MU)
    peaks, _ = _design.band_peaks(_undamped_tmd(f, z1), BAND, ("omega1", "zeta1"), **PEAKS)
    assert len(peaks) == 2 and not any(p.at_band_end for p in peaks)
    h = 1e-5
    for name, (df, dz) in (("omega1", (h / TWO_PI, 0.0)), ("zeta1", (0.0, h))):
        plus, _ = _design.band_peaks(_undamped_tmd(f + df, z1 + dz), BAND, **PEAKS)
        minus, _ = _design.band_peaks(_undamped_tmd(f - df, z1 - dz), BAND, **PEAKS)
        for p, a, b in zip(peaks, plus, minus):
            assert p.gradient[name] == pytest.approx((a.value - b.value) / (2 * h), rel=1e-6, abs=1e-6)


def test_frf_peak_recovers_the_exact_hinf_optimum():
    """Minimax of the peak over (omega1, zeta1) from Den Hartog's tuning lands on Nishihara and
    Asami's closed form. Den Hartog's fixed-point tuning is 8.2e-5 above the exact optimum's
    peak (analytic.hinf_tmd_optimum's docstring), which the simulator reproduces."""
    f_dh, z_dh = analytic.den_hartog_tmd(MU)
    f_opt, z_opt, H_opt = analytic.hinf_tmd_optimum(MU)
    res = jd.minimise_peak(_undamped_tmd(f_dh, z_dh), {"omega1": f_dh * TWO_PI, "zeta1": z_dh}, BAND,
                           bounds={"zeta1": (0.0, 1.0), "omega1": (0.0, None)}, **PEAKS)
    assert res.converged
    assert res.value_start / H_opt - 1 == pytest.approx(8.2e-5, rel=0.02)  # Den Hartog's excess
    # the peak to the shooting and peak-location tolerances (1e-9 relative); the arguments of
    # a minimax are determined to about the square root of that along the equal-peak valley
    assert res.value_end == pytest.approx(H_opt, rel=1e-8)
    assert res.optimum["omega1"] / TWO_PI == pytest.approx(f_opt, rel=1e-5)
    assert res.optimum["zeta1"] == pytest.approx(z_opt, rel=1e-4)


def test_h2_recovers_warburton():
    """The white-noise variance of the linear limit (Lyapunov, differentiable) against the
    closed form, and its L-BFGS optimum against Warburton's (1982)."""
    f_w, z_w = analytic.h2_tmd_optimum(MU)
    scene = _undamped_tmd(1.0, 0.1)
    sigma2 = analytic.tmd_h2_variance(1.0, TWO_PI, 0.0, MU, TWO_PI, 0.1, 1.0)
    assert float(jd.h2_variance(scene)) == pytest.approx(sigma2 * TWO_PI**4 / (math.pi * TWO_PI), rel=1e-12)
    fn = jd.objective_fn(scene, "h2")
    res = jd.optimise(fn, {"omega1": TWO_PI, "zeta1": 0.1}, bounds={"zeta1": (0.0, 1.0)}, on_rough="ignore")
    assert res.optimum["omega1"] / TWO_PI == pytest.approx(f_w, rel=1e-7)
    assert res.optimum["zeta1"] == pytest.approx(z_w, rel=1e-6)


def test_steady_gradient_of_an_impacting_orbit(rattling):
    """dA/dp through the impacts (saltation in the monodromy and in dPhi/dp) against central
    differences of converged orbits at fixed Omega (relative step 1e-6: truncation ~1e-12,
    Newton tolerance 1e-11 / 1e-6 ~ 1e-5 of a unit gradient at worst; bound 1e-5)."""
    scene, ss = rattling
    prob = _periodic._Problem.make(scene)
    names = ("d", "zeta1", "omega1")
    _, grad = _design.steady_gradient(prob, ss, names)
    base = jd.get_params(scene, names)
    for n in names:
        h = 1e-6 * float(base[n])
        amps = []
        for sgn in (1, -1):
            s = jd.set_params(scene, {n: float(base[n]) + sgn * h})
            amps.append(jd.periodic(s, guess=ss.state0).amplitude_x1)
        fd = (amps[0] - amps[1]) / (2 * h)
        assert grad[n] == pytest.approx(fd, rel=1e-5, abs=1e-5 * ss.amplitude_x1 / float(base[n]))


def test_cli_optimise_frf_peak_and_h2(tmp_path, capsys):
    from jaxdamper import cli

    f_dh, z_dh = analytic.den_hartog_tmd(MU)
    path = tmp_path / "tmd.json"
    path.write_text(json.dumps(jd.io.scene_to_dict(_undamped_tmd(f_dh, z_dh))))
    band = f"{BAND[0]}:{BAND[1]}:31"
    assert cli.main(["optimise", str(path), "--params", "omega1,zeta1", "--objective", "frf-peak",
                     "--band", band, "--steps", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["optimum"]) == {"omega1", "zeta1"} and out["objective_end"] <= out["objective_start"]
    assert cli.main(["sensitivity", str(path), "--wrt", "omega1,zeta1", "--metric", "frf-peak", "--band", band,
                     "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["gradient"]) == {"omega1", "zeta1"} and out["value"] > 6.4
    assert cli.main(["optimise", str(path), "--params", "omega1,zeta1", "--objective", "h2", "--json"]) == 0
    assert "optimum" in json.loads(capsys.readouterr().out)
    assert cli.main(["optimise", str(path), "--params", "omega1,zeta1", "--objective", "frf-peak", "--json"]) == 2
    assert "--band" in capsys.readouterr().err


# ------------------------------------------------------------------ the restitution rule: Masri-Caughey
def _masri_scene(Om, d):
    return jd.Scene(jd.SDOF(M=1.0, omega=1.0, zeta=0.02), jd.ImpactDamper(mu=0.08, d=d, contact=jd.Restitution(0.6)),
                    jd.InitialState(), t1=1.0, forcing=jd.Harmonic(F=1.0, Omega=Om, phase=0.3))


@pytest.mark.parametrize("Om,d", [(1.2, 6.0), (1.1, 2.0)])
def test_masri_caughey_two_impact_orbits(Om, d):
    """The symmetric two-impacts-per-period orbit of the rigid-wall restitution damper, derived
    in analytic.masri_caughey_orbits: shooting from each admissible root converges on it
    (amplitude and state to 1e-8: the shooting tolerance 1e-11 times the multipliers'
    amplification, up to ~500 for the unstable root at d = 6), and its stability is the
    computed multipliers' (at Omega = 1.2, d = 6 the first root is stable, 0.87; the others
    are unstable). An inadmissible root is not an orbit of the damper: the exact period map
    does not return to it."""
    orbits = analytic.masri_caughey_orbits(1.0, 1.0, 0.02, 0.08, d, 0.6, 1.0, Om, 0.3)
    assert orbits
    scene = _masri_scene(Om, d)
    prob = _periodic._Problem.make(scene)
    for i, o in enumerate(orbits):
        z = np.asarray(o["state_t0"])
        if not o["admissible"]:
            y0 = z[2] - z[0]
            if abs(y0) > d / 2:  # it starts beyond a wall, which the route refuses to start from
                with pytest.raises(Exception, match="penetrates a wall"):
                    prob.flow(z)
            else:
                zT, _ = prob.flow(z)
                assert np.max(np.abs(zT - z) / prob.scale(z)) > 1e-3
            continue
        ss = jd.periodic(scene, guess=z, settle=0)
        assert ss.impacts_per_period == 2
        assert ss.amplitude_x1 == pytest.approx(o["amplitude_x1"], rel=1e-8)
        np.testing.assert_allclose(ss.state0, z, atol=1e-8 * np.max(np.abs(z)))
        assert ss.stable == (Om == 1.2 and i == 0)
        if ss.stable:
            assert abs(ss.multipliers[0]) == pytest.approx(0.87, abs=0.01)
    assert any(not o["admissible"] for o in orbits) or Om == 1.2


def test_gaps_are_the_parts_of_the_band_without_an_orbit():
    from jaxdamper._continuation import FrequencyResponse

    W = np.array([1.0, 1.1, 1.2, 1.7, 1.8, 2.0])
    empty = np.zeros(len(W))
    fr = FrequencyResponse(W, empty, empty, empty.astype(bool), empty.astype(int), empty.astype(int),
                           np.zeros((len(W), 4)), np.zeros((len(W), 4)), [], [], band=(1.0, 2.5), spacing=0.1)
    assert fr.gaps() == [[1.2, 1.7], [2.0, 2.5]]
    assert fr.as_dict()["gaps"] == [[1.2, 1.7], [2.0, 2.5]]


def test_reproduce_forced_response_section(tmp_path):
    """The main job's forced-response section (quick): its rows hold the computed values and
    its TMD design row lands on the closed-form H-infinity peak."""
    from jaxdamper import reproduce

    sec = reproduce.forced_response(True, tmp_path)
    assert (tmp_path / "forced_response.png").stat().st_size > 0
    assert sec.data["steady"]["impacts_per_period"] == 2 and sec.data["steady"]["stable"]
    t = sec.data["tmd_minimax"]
    assert t["peak"] == pytest.approx(t["exact_peak"], rel=1e-8)
    assert "Issue" not in sec.text


def test_minimise_peak_refuses_a_curve_with_gaps(monkeypatch):
    """A design whose frequency response has parts of the band without a periodic orbit has no
    defined peak there: minimise_peak says so (GapError) instead of minimising what it found."""
    from jaxdamper._continuation import FrequencyResponse

    def fake(scene, band, names=(), **kw):
        W = np.array([1.0, 1.1, 1.9, 2.0])
        z = np.zeros(len(W))
        fr = FrequencyResponse(W, z, z, z.astype(bool), z.astype(int), z.astype(int), np.zeros((4, 4)),
                               np.zeros((4, 4)), [], [], band=(1.0, 2.0), spacing=0.1)
        pk = _design.Peak(1.0, 1.0, 1.0, {n: 0.0 for n in names}, 0, True, None)
        return [pk], fr

    monkeypatch.setattr(_design, "band_peaks", fake)
    with pytest.raises(jd.GapError, match="no periodic orbit in"):
        jd.minimise_peak(_forced(4.5), {"d": 0.05}, (1.0, 2.0))


def test_routes_prepare_themselves_for_a_scene():
    """simulate and periodic ask the route to prepare itself (outside jit): the exact route
    takes the one-exponential linear form exactly where the scene is the linear system."""
    assert jd.Exact().prepare(_tmd_scene(5.0)).linear
    assert not jd.Exact().prepare(_forced(5.0)).linear
    hyb = jd.Hybrid()
    assert hyb.prepare(_forced(5.0)) is hyb
    # the period map reads x1^2 alone of the integrals (`_orbit_reads`): its route integrates
    # that one (the orbits' tests then check what it computes)
    assert _periodic._Problem.make(_forced(5.0)).route.forms == ("x1sq",)


def test_period_map_grows_tables_that_do_not_reach_a_period(rattling):
    """The period map's route is prepared for 8 periods (continuation to Omega/8 before its
    tables grow). Tables too short for a segment (fixed at 1 level, 32 steps, here, where the
    bare structure's one free-flight segment is 45 steps of 1/32 of a forcing period) get one
    more level in the retry, and the map is the default route's, bit for bit (its extra levels
    are identities)."""
    from jaxdamper._routes.exact import levels_for

    _, ss = rattling
    scene = _forced(4.5, d=10.0)  # no contact
    prob = _periodic._Problem.make(scene)
    assert prob.route.levels == levels_for(scene, 8 * ss.period) == 4  # 3 needed, rounded up to 4
    short = _periodic._Problem.make(scene, route=jd.Exact(max_events=32, levels=1))
    zT, _ = short.flow(ss.state0)
    assert short.route.levels == 2
    np.testing.assert_array_equal(zT, prob.flow(ss.state0)[0])
