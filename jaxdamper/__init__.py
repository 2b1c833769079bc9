"""jaxdamper: a differentiable simulator for the design of impact dampers, on JAX.

Importing jaxdamper enables float64 in JAX (`jax_enable_x64`): every accuracy claim of the
package needs it, and it never computes silently in float32. It does nothing else to the
process: it starts no computation and leaves `XLA_FLAGS` alone. `configure_xla_cpu()` applies
the XLA:CPU settings that make jaxdamper's small loops fast; call it before the first
computation (the `jaxdamper` command does).
"""

import importlib.metadata as _metadata

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from ._config import (  # noqa: E402
    XlaCpuSettingsWarning as XlaCpuSettingsWarning,
    configure_xla_cpu as configure_xla_cpu,
)
from . import analytic as analytic  # noqa: E402
from . import io as io  # noqa: E402
from ._contact import (  # noqa: E402
    chi_for_restitution as chi_for_restitution,
    hunt_crossley_restitution as hunt_crossley_restitution,
    AbstractContactLaw as AbstractContactLaw,
    Clamped as Clamped,
    HuntCrossley as HuntCrossley,
    KelvinVoigt as KelvinVoigt,
    Restitution as Restitution,
)
from ._routes.base import AbstractRoute as AbstractRoute  # noqa: E402
from ._routes.exact import Exact as Exact  # noqa: E402
from ._routes.hybrid import Hybrid as Hybrid  # noqa: E402
from ._routes.smooth import Smooth as Smooth
from ._routes.smooth import smooth_contact_ratios as smooth_contact_ratios  # noqa: E402
from ._scene import (  # noqa: E402
    SDOF as SDOF,
    BeamDamper as BeamDamper,
    BeamInitial as BeamInitial,
    CantileverBeam as CantileverBeam,
    AbstractForcing as AbstractForcing,
    AbstractStructure as AbstractStructure,
    Harmonic as Harmonic,
    ImpactDamper as ImpactDamper,
    InitialState as InitialState,
    NoForcing as NoForcing,
    Scene as Scene,
    TimeFunction as TimeFunction,
    SampledForce as SampledForce,
    WhiteNoise as WhiteNoise,
)
from ._simulate import simulate as simulate  # noqa: E402
from ._results import RESULTS as RESULTS  # noqa: E402
from ._trajectory import (  # noqa: E402
    EnergyAccount as EnergyAccount,
    Impacts as Impacts,
    Trajectory as Trajectory,
)
from ._metrics import (  # noqa: E402
    decay_rate as decay_rate,
    energy_integral as energy_integral,
    final_energy as final_energy,
    normalised_energy as normalised_energy,
    rms as rms,
    rms_tip as rms_tip,
)
from ._sweep import sweep as sweep  # noqa: E402
from ._periodic import (  # noqa: E402
    PeriodicOrbitError as PeriodicOrbitError,
    SteadyState as SteadyState,
    periodic as periodic,
    steady_trajectory as steady_trajectory,
)
from ._continuation import (  # noqa: E402
    FrequencyResponse as FrequencyResponse,
    frequency_response as frequency_response,
)
from ._design import (  # noqa: E402
    GapError as GapError,
    Peak as Peak,
    band_peaks as band_peaks,
    frf_peak as frf_peak,
    h2_variance as h2_variance,
    minimise_peak as minimise_peak,
)
from . import _beam as beam  # noqa: E402  (mode shapes, frequency roots)
from ._model.beam import beam_modal as beam_modal, effective_sdof as effective_sdof  # noqa: E402
from ._optimise import (  # noqa: E402
    OBJECTIVES as OBJECTIVES,
    PARAMETERS as PARAMETERS,
    GradientCheck as GradientCheck,
    check_gradient as check_gradient,
    ensemble_objective as ensemble_objective,
    smoothed_objective as smoothed_objective,
    late_energy as late_energy,
    OptimiseResult as OptimiseResult,
    RoughGradientWarning as RoughGradientWarning,
    get_params as get_params,
    objective_fn as objective_fn,
    optimise as optimise,
    sensitivity as sensitivity,
    set_params as set_params,
)

try:
    __version__ = _metadata.version("jaxdamper")
except _metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"


def __getattr__(name):
    if name == "XLA_TUNED":
        import warnings

        from . import _config

        warnings.warn("jaxdamper.XLA_TUNED is deprecated: importing jaxdamper no longer sets XLA_FLAGS; "
                      "use the return value of jaxdamper.configure_xla_cpu()", DeprecationWarning, stacklevel=2)
        return _config._applied
    raise AttributeError(f"module 'jaxdamper' has no attribute {name!r}")
from ._noise import H2Estimate as H2Estimate, h2_estimate as h2_estimate  # noqa: E402
