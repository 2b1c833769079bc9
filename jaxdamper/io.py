"""Scene files: JSON in the paper's notation, loaded into a `Scene` and nothing else.

```
{"structure": {"kind": "sdof", "M": 1.0, "omega": 6.283185307179586, "zeta": 0.01},
 "damper": {"kind": "impact", "mu": 0.05, "d": 0.0795774715459477,
            "contact": {"law": "kelvin-voigt", "omega1": 314.159, "zeta1": 0.1, "clamped": false}},
 "initial": {"x1": 0.0, "v1": 1.0, "x2": 0.0, "v2": 1.0},
 "forcing": {"kind": "harmonic", "F": 1.0, "Omega": 6.0, "phase": 0.0},
 "t1": 20.0}
```
Contact laws: `kelvin-voigt` (`omega1`, `zeta1`, or `k1`, `c1`; optional `clamped`),
`hunt-crossley` (`K`, `chi`, optional `n` = 1.5, `clamped`), `restitution` (`alpha`).
`forcing` is optional (`{"kind": "none"}` by default); `{"kind": "white-noise", "S0": ...}` is a
white-noise force of two-sided spectral density S0 in N^2 s/rad (`jaxdamper h2`, `h2_estimate`).
Errors name the key and the range.

A cantilever beam (Section 4; on a beam the force of `forcing` acts at the tip):
```
{"structure": {"kind": "cantilever", "l": 0.6, "rho": 2700, "E": 7e10, "S": 3.6e-4, "I": 2.7e-8,
               "zeta": 0.02, "modes": "auto"},
 "damper": {"kind": "impact", "m": 2.1e-3, "x0": 0.59, "d": 1e-3,
            "contact": {"law": "kelvin-voigt", "k1": 0.8e5, "c1": 20.0, "clamped": true}},
 "initial": {"P": 0.05, "at": 0.6, "tip": 0.0, "y0": 0.0, "v2": 0.0},
 "t1": 0.2}
```
`zeta` is one number or one per mode, `modes` an integer or "auto"; `phi_dot` and `hub` switch
on the rotating-base term of Eq. 29. On a beam a Kelvin-Voigt contact takes `k1`/`c1` (Table 1's
K_I, C_I) or `omega1`/`zeta1`; the damper's mass is `m` in kg.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from ._contact import Clamped, HuntCrossley, KelvinVoigt, Restitution, unclamped
from ._scene import SDOF, CantileverBeam, Harmonic, ImpactDamper, InitialState, NoForcing, Scene, WhiteNoise
from ._validate import RANGES


class SceneFileError(ValueError):
    """A scene file that cannot be loaded; the message names the key and the allowed range."""


_TWO_PI = 2.0 * math.pi


# the smallest positive normal float64: a nonzero magnitude below it (a subnormal, e.g. 1e-320)
# loses precision and overflows what it divides (m = 1e-320 made the contact frequency infinite)
_TINY = sys.float_info.min


def _num(obj, key, path, default=None, hi=None):
    """The number `obj[key]` (at `path`), checked against the range the scene classes declare
    for `key` (`_validate.RANGES`); `hi` tightens the upper bound (x0 and at: <= l)."""
    where = f"{path}.{key}" if path else key
    if key not in obj:
        if default is not None:
            return default
        raise SceneFileError(f"{where}: missing (a number is required)")
    return _value(where, obj[key], key, hi=hi)


def _value(where, v, key, hi=None):
    """A scene file's number at `where`, checked: finite, not subnormal, inside the range of `key`."""
    r = RANGES[key]
    lo, lo_open, hi_open = r.lo, r.lo_open, r.hi_open
    hi = r.hi if hi is None else hi
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise SceneFileError(f"{where}: must be a number, but is {json.dumps(v)}")
    try:
        v = float(v)
    except OverflowError:  # an integer beyond float64
        raise SceneFileError(f"{where}: must be a finite number, but is an integer of {v.bit_length()} bits "
                             "(beyond float64)") from None
    bad = not math.isfinite(v)
    if lo is not None:
        bad |= v < lo or (lo_open and v == lo)
    if hi is not None:
        bad |= v > hi or (hi_open and v == hi)
    if bad:
        lo_s = "" if lo is None else (f"> {lo}" if lo_open else f">= {lo}")
        hi_s = "" if hi is None else (f"< {hi}" if hi_open else f"<= {hi}")
        rng = " and ".join(s for s in (lo_s, hi_s) if s) or "finite"
        raise SceneFileError(f"{where}: must be {rng} (finite), but is {v!r}")
    if v != 0.0 and abs(v) < _TINY:
        raise SceneFileError(f"{where}: must be 0 or at least {_TINY:.4g} in magnitude (a normal float64), "
                             f"but is {v!r}")
    return v


def _blame(values: dict) -> str:
    """Of the keys (dotted paths -> values) that enter a derived quantity that overflowed or
    vanished, the one furthest from 1 in magnitude (the likeliest culprit)."""
    return max(values, key=lambda k: abs(math.log10(abs(values[k]))) if values[k] else 0.0)


def _derived(name, fn, values, positive=True):
    """Compute a derived quantity `fn()` of the keys in `values` (path -> value); raise a
    SceneFileError naming the likeliest key if it is not finite (or, if `positive`, is not a
    normal positive number)."""
    try:
        x = float(fn())
    except (OverflowError, ZeroDivisionError, ValueError):
        x = math.inf
    if not math.isfinite(x) or (positive and x < _TINY):
        given = ", ".join(f"{k} = {v!r}" for k, v in values.items())
        raise SceneFileError(f"{_blame(values)}: {name} = {x!r} is not a {'positive ' if positive else ''}finite "
                             f"number (from {given})")
    return x


def _obj(parent, key, path, allowed, required=True):
    where = f"{path}.{key}" if path else key
    if key not in parent:
        if required:
            raise SceneFileError(f"{where}: missing (an object is required)")
        return None
    obj = parent[key]
    if not isinstance(obj, dict):
        raise SceneFileError(f"{where}: must be an object, but is {json.dumps(obj)}")
    unknown = sorted(set(obj) - set(allowed))
    if unknown:
        raise SceneFileError(f"{where}.{unknown[0]}: unknown key (allowed: {', '.join(sorted(allowed))})")
    return obj


def _kind(obj, key, path, choices):
    where = f"{path}.{key}"
    v = obj.get(key)
    if v not in choices:
        raise SceneFileError(f"{where}: must be one of {', '.join(choices)}, but is {json.dumps(v)}")
    return v


def _contact(c, path, m=None):
    law = _kind(c, "law", path, ("kelvin-voigt", "hunt-crossley", "restitution"))
    clamped = c.get("clamped", False)
    if not isinstance(clamped, bool):
        raise SceneFileError(f"{path}.clamped: must be true or false, but is {json.dumps(clamped)}")
    if law == "kelvin-voigt":
        if m is not None and ("k1" in c or "c1" in c):
            if "omega1" in c or "zeta1" in c:
                raise SceneFileError(f"{path}.k1: give either k1, c1 or omega1, zeta1, not both")
            k1, c1 = _num(c, "k1", path), _num(c, "c1", path)
            omega1 = _derived("the contact frequency omega1 = sqrt(k1/m)", lambda: math.sqrt(k1 / m),
                              {f"{path}.k1": k1, "damper.m": m})
            _derived("the contact damping ratio zeta1 = c1/(2 m omega1)", lambda: c1 / (2.0 * m * omega1),
                     {f"{path}.c1": c1, f"{path}.k1": k1, "damper.m": m}, positive=False)
            out = KelvinVoigt.from_stiffness(k1, c1, m)
            return Clamped(out) if clamped else out
        if "k1" in c or "c1" in c:
            raise SceneFileError(
                f"{path}.k1: on an SDOF give omega1 and zeta1 (k1, c1 need the impact mass in kg; "
                "use omega1 = sqrt(k1/m), zeta1 = c1/(2 m omega1))"
            )
        out = KelvinVoigt(
            _num(c, "omega1", path), _num(c, "zeta1", path)
        )
    elif law == "hunt-crossley":
        out = HuntCrossley(
            _num(c, "K", path),
            _num(c, "chi", path),
            n=_num(c, "n", path, default=1.5),
        )
    else:
        if clamped:
            raise SceneFileError(f"{path}.clamped: the restitution rule has no force to clamp")
        return Restitution(_num(c, "alpha", path))
    return Clamped(out) if clamped else out


_MAX_MODES = 200  # the most `modes="auto"` chooses (`jd.beam.modes_for_band`)

_CONTACT_KEYS = {"law", "omega1", "zeta1", "k1", "c1", "clamped", "K", "chi", "n", "alpha"}


# where each constructor argument sits in a scene file (for errors raised below the loader)
_SDOF_KEYS = {**{k: f"structure.{k}" for k in ("M", "omega", "zeta")}, "mu": "damper.mu", "d": "damper.d",
              **{k: f"damper.contact.{k}" for k in _CONTACT_KEYS - {"law"}},
              **{k: f"initial.{k}" for k in ("x1", "v1", "x2", "v2")}, "t1": "t1",
              **{k: f"forcing.{k}" for k in ("F", "Omega", "phase", "S0")}}
_BEAM_KEYS = {**_SDOF_KEYS, **{k: f"structure.{k}" for k in ("l", "rho", "E", "S", "I", "zeta", "modes",
                                                               "phi_dot", "hub")},
              "m": "damper.m", "x0": "damper.x0", **{k: f"initial.{k}" for k in ("P", "at", "tip", "y0", "v2")}}


def scene_from_dict(data: dict) -> Scene:
    """Build a `Scene` from a scene-file dictionary, raising `SceneFileError` naming the key."""
    try:
        return _scene_from_dict(data)
    except SceneFileError:
        raise
    except (ValueError, TypeError, OverflowError, ZeroDivisionError, FloatingPointError) as err:
        # a check below the loader (the scene's constructors): name the key it concerns
        beam = isinstance(data.get("structure"), dict) and data["structure"].get("kind") == "cantilever"
        msg = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        arg = msg.split("`")[1] if msg.count("`") >= 2 else None
        where = (_BEAM_KEYS if beam else _SDOF_KEYS).get(arg, "scene")
        raise SceneFileError(f"{where}: {msg}") from err


def _scene_from_dict(data):
    if not isinstance(data, dict):
        raise SceneFileError("scene: the file must hold a JSON object")
    top = {"structure", "damper", "initial", "t1", "forcing", "name", "comment"}
    unknown = sorted(set(data) - top)
    if unknown:
        raise SceneFileError(f"{unknown[0]}: unknown key (allowed: {', '.join(sorted(top))})")
    for k in ("name", "comment"):
        if k in data and not isinstance(data[k], str):
            raise SceneFileError(f"{k}: must be a string, but is {json.dumps(data[k])}")
    s = _obj(data, "structure", "", {"kind", "M", "omega", "zeta", "l", "rho", "E", "S", "I", "modes",
                                      "phi_dot", "hub"})
    if _kind(s, "kind", "structure", ("sdof", "cantilever")) == "cantilever":
        return _beam_scene(data, s)
    M = _num(s, "M", "structure")
    omega = _num(s, "omega", "structure")
    zeta = _num(s, "zeta", "structure", default=0.0)
    _derived("the stiffness M omega^2", lambda: M * omega**2, {"structure.M": M, "structure.omega": omega})
    structure = SDOF(M=M, omega=omega, zeta=zeta)
    dmp = _obj(data, "damper", "", {"kind", "mu", "d", "contact"})
    _kind(dmp, "kind", "damper", ("impact",))
    c = _obj(dmp, "contact", "damper", _CONTACT_KEYS)
    mu = _num(dmp, "mu", "damper")
    _derived("the impact mass m = mu M", lambda: mu * M, {"damper.mu": mu, "structure.M": M})
    contact = _contact(c, "damper.contact")
    inner = unclamped(contact)
    if isinstance(inner, KelvinVoigt):
        w1 = float(inner.omega1)
        _derived("the contact stiffness mu M omega1^2", lambda: mu * M * w1**2,
                 {"damper.contact.omega1": w1, "damper.mu": mu, "structure.M": M})
    damper = ImpactDamper(mu=mu, d=_num(dmp, "d", "damper"), contact=contact)
    i = _obj(data, "initial", "", {"x1", "v1", "x2", "v2"})
    x = {k: _num(i, k, "initial", default=0.0) for k in ("x1", "v1", "x2", "v2")}
    _derived("the initial energy M (v1^2 + omega^2 x1^2)/2 + mu M v2^2/2",
             lambda: 0.5 * M * (x["v1"] ** 2 + omega**2 * x["x1"] ** 2) + 0.5 * mu * M * x["v2"] ** 2,
             {**{f"initial.{k}": v for k, v in x.items()}, "structure.M": M, "structure.omega": omega},
             positive=False)
    initial = InitialState(**x)
    t1 = _num(data, "t1", "")
    f = _obj(data, "forcing", "", {"kind", "F", "Omega", "phase", "S0"}, required=False)
    forcing = _forcing(f)
    return Scene(structure=structure, damper=damper, initial=initial, t1=t1, forcing=forcing)


def _beam_scene(data, s) -> Scene:
    from ._scene import BeamDamper, BeamInitial, CantileverBeam

    for k in s:
        if k in ("M", "omega"):
            raise SceneFileError(f"structure.{k}: not a key of a cantilever (give l, rho, E, S, I)")
    zeta = s.get("zeta", 0.0)
    if isinstance(zeta, list):
        if not zeta:
            raise SceneFileError("structure.zeta: must be one number or a list of one per mode, but is []")
        zeta = [_value(f"structure.zeta[{j}]", z, "zeta") for j, z in enumerate(zeta)]
    else:
        zeta = _num(s, "zeta", "structure", default=0.0)
    modes = s.get("modes", "auto")
    if modes != "auto" and (isinstance(modes, bool) or not isinstance(modes, int) or not 1 <= modes <= _MAX_MODES):
        raise SceneFileError(f"structure.modes: must be \"auto\" or an integer in [1, {_MAX_MODES}], "
                             f"but is {json.dumps(modes) if not isinstance(modes, int) or modes < 10**12 else 'huge'}")
    if isinstance(zeta, list) and modes != "auto" and len(zeta) != modes:
        raise SceneFileError(f"structure.zeta: has {len(zeta)} values for {modes} modes (one per mode, or one number)")
    geo = {k: _num(s, k, "structure") for k in ("l", "rho", "E", "S", "I")}
    pg = {f"structure.{k}": v for k, v in geo.items()}
    _derived("the beam's mass rho S l", lambda: geo["rho"] * geo["S"] * geo["l"], pg)
    # the highest frequency a scene may keep: beta_200^2 sqrt(EI/(rho S))/l^2, beta_i ~ (i - 1/2) pi
    _derived(f"the frequency of mode {_MAX_MODES}, beta^2 sqrt(EI/(rho S))/l^2",
             lambda: ((_MAX_MODES - 0.5) * math.pi) ** 2 * math.sqrt(geo["E"] * geo["I"] / (geo["rho"] * geo["S"]))
             / geo["l"] ** 2, pg)
    _derived("the first frequency, 1.875^2 sqrt(EI/(rho S))/l^2",
             lambda: 1.8751**2 * math.sqrt(geo["E"] * geo["I"] / (geo["rho"] * geo["S"])) / geo["l"] ** 2, pg)
    try:
        beam = CantileverBeam(**geo, zeta=zeta, modes=modes, phi_dot=_num(s, "phi_dot", "structure", default=0.0),
                              hub=_num(s, "hub", "structure", default=0.0))
    except (ValueError, OverflowError) as err:
        raise SceneFileError(f"structure: {err}") from err
    dmp = _obj(data, "damper", "", {"kind", "m", "x0", "d", "contact"})
    _kind(dmp, "kind", "damper", ("impact",))
    if "mu" in dmp:
        raise SceneFileError("damper.mu: on a beam give the impact mass m in kg")
    m = _num(dmp, "m", "damper")
    x0 = _num(dmp, "x0", "damper", hi=geo["l"])
    c = _obj(dmp, "contact", "damper", _CONTACT_KEYS)
    damper = BeamDamper(m, x0, _num(dmp, "d", "damper"), _contact(c, "damper.contact", m=m))
    i = _obj(data, "initial", "", {"P", "at", "tip", "y0", "v2"}, required=False) or {}
    at = _num(i, "at", "initial", hi=geo["l"]) if "at" in i else None
    initial = BeamInitial(**{k: _num(i, k, "initial", default=0.0) for k in ("P", "tip", "y0", "v2")}, at=at)
    t1 = _num(data, "t1", "")
    f = _obj(data, "forcing", "", {"kind", "F", "Omega", "phase", "S0"}, required=False)
    forcing = _forcing(f)
    return Scene(beam, damper, initial, t1, forcing)


def _forcing(f):
    """The `forcing` block: absent or `{"kind": "none"}` is `NoForcing`; `{"kind": "harmonic",
    "F", "Omega", "phase"}` is `Harmonic(F, Omega, phase)` (F in N, any sign; Omega > 0 in
    rad/s; phase in rad, default 0). Keys of another kind are refused, not ignored."""
    forcing = NoForcing()
    if f is not None:
        kind = _kind(f, "kind", "forcing", ("none", "harmonic", "white-noise"))
        own = {"none": set(), "harmonic": {"F", "Omega", "phase"}, "white-noise": {"S0"}}[kind]
        extra = sorted(set(f) - {"kind"} - own)
        if extra:
            raise SceneFileError(f"forcing.{extra[0]}: not a key of kind {kind} (harmonic forcing has F, "
                                 "Omega, phase; white-noise has S0)")
        if kind == "harmonic":
            forcing = Harmonic(
                _num(f, "F", "forcing"),
                _num(f, "Omega", "forcing"),
                _num(f, "phase", "forcing", default=0.0),
            )
        elif kind == "white-noise":
            forcing = WhiteNoise(_num(f, "S0", "forcing"))
    return forcing


def _forcing_to_dict(forcing):
    """The `forcing` block of a scene's forcing (None for NoForcing, which the file omits)."""
    if isinstance(forcing, Harmonic):
        return {"kind": "harmonic", "F": float(forcing.F), "Omega": float(forcing.Omega),
                "phase": float(forcing.phase)}
    if isinstance(forcing, WhiteNoise):
        return {"kind": "white-noise", "S0": float(forcing.S0)}
    if isinstance(forcing, NoForcing):
        return None
    raise SceneFileError(f"forcing: a {type(forcing).__name__} forcing has no scene-file form "
                         "(scene files hold none, harmonic or white-noise forcing)")


def load_scene(path) -> Scene:
    """Load a scene file (JSON). Raises `SceneFileError` for malformed files or bad values."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as err:
        raise SceneFileError(f"{path}: cannot read the scene file ({err.strerror})") from err
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise SceneFileError(f"{path}: malformed JSON at line {err.lineno} column {err.colno}: {err.msg}") from err
    return scene_from_dict(data)


def scene_to_dict(scene: Scene) -> dict:
    """The scene-file dictionary of a scene (inverse of `scene_from_dict`)."""
    law = scene.damper.contact
    clamped = isinstance(law, Clamped)
    inner = unclamped(law)
    if isinstance(inner, KelvinVoigt):
        c = {"law": "kelvin-voigt", "omega1": float(inner.omega1), "zeta1": float(inner.zeta1), "clamped": clamped}
    elif isinstance(inner, HuntCrossley):
        c = {"law": "hunt-crossley", "K": float(inner.K), "chi": float(inner.chi), "n": inner.n, "clamped": clamped}
    else:
        c = {"law": "restitution", "alpha": float(inner.alpha)}
    if isinstance(scene.structure, CantileverBeam):
        b, dm, ini = scene.structure, scene.damper, scene.initial
        zeta = b.zeta.tolist()
        out = {
            "structure": {"kind": "cantilever", **{k: float(getattr(b, k)) for k in ("l", "rho", "E", "S", "I")},
                          "zeta": zeta, "modes": b.modes, "phi_dot": float(b.phi_dot), "hub": float(b.hub)},
            "damper": {"kind": "impact", "m": float(dm.m), "x0": float(dm.x0), "d": float(dm.d), "contact": c},
            "initial": {k: float(getattr(ini, k)) for k in ("P", "tip", "y0", "v2")},
            "t1": float(scene.t1),
        }
        if ini.at is not None:
            out["initial"]["at"] = float(ini.at)
        if (fd := _forcing_to_dict(scene.forcing)) is not None:
            out["forcing"] = fd
        return out
    out = {
        "structure": {"kind": "sdof", "M": float(scene.structure.M), "omega": float(scene.structure.omega),
                      "zeta": float(scene.structure.zeta)},
        "damper": {"kind": "impact", "mu": float(scene.damper.mu), "d": float(scene.damper.d), "contact": c},
        "initial": {k: float(getattr(scene.initial, k)) for k in ("x1", "v1", "x2", "v2")},
        "t1": float(scene.t1),
    }
    if (fd := _forcing_to_dict(scene.forcing)) is not None:
        out["forcing"] = fd
    return out


REFERENCE_SCENE = {
    "name": "reference",
    "comment": "SDOF free decay: M = 1, omega = 2 pi, zeta = 0.01, mu = 0.05, omega1 = 50 omega, "
    "zeta1 = 0.1, d = 0.5 v0/omega, both masses released together at v0 = 1, 20 periods.",
    "structure": {"kind": "sdof", "M": 1.0, "omega": _TWO_PI, "zeta": 0.01},
    "damper": {
        "kind": "impact",
        "mu": 0.05,
        "d": 0.5 / _TWO_PI,
        "contact": {"law": "kelvin-voigt", "omega1": 50 * _TWO_PI, "zeta1": 0.1, "clamped": False},
    },
    "initial": {"x1": 0.0, "v1": 1.0, "x2": 0.0, "v2": 1.0},
    "t1": 20.0,
}


def reference_scene(**overrides) -> Scene:
    """The project's reference scene (scene 1 of the benchmarks); keyword overrides replace
    top-level entries of `REFERENCE_SCENE` (e.g. `t1=5.0`)."""
    data = json.loads(json.dumps(REFERENCE_SCENE))
    data.update(overrides)
    return scene_from_dict(data)


TABLE1_SCENE = {
    "name": "table1",
    "comment": "Section 4, Table 1: aluminium cantilever l = 0.6 m with an impact mass m = 2.1 g at "
    "x0 = 0.59 m, C_I = 20 N s/m, K_I = 0.8e5 N/m (clamped: the contact never pulls); clearance "
    "1 mm and modal damping 0.02 are not given by the paper (our choice); an impulse of 0.05 N s "
    "at the tip, 0.2 s.",
    "structure": {"kind": "cantilever", "l": 0.6, "rho": 2700.0, "E": 7e10, "S": 3.6e-4, "I": 2.7e-8,
                  "zeta": 0.02, "modes": "auto"},
    "damper": {"kind": "impact", "m": 2.1e-3, "x0": 0.59, "d": 1e-3,
               "contact": {"law": "kelvin-voigt", "k1": 0.8e5, "c1": 20.0, "clamped": True}},
    "initial": {"P": 0.05},
    "t1": 0.2,
}


def table1_scene(**overrides) -> Scene:
    """The Table 1 beam scene (benchmark scene 3); keyword overrides replace top-level entries
    of `TABLE1_SCENE`; `structure=`/`damper=` dicts are merged into theirs."""
    data = json.loads(json.dumps(TABLE1_SCENE))
    for k, v in overrides.items():
        if k in ("structure", "damper", "initial") and isinstance(v, dict):
            data[k].update(v)
        else:
            data[k] = v
    return scene_from_dict(data)
