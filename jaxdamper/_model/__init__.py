"""A scene reduced to what it needs: regimes, their vector fields, switching functions, resets.

`base` holds what every model shares (the state layout, `LinearModel`, `assemble`, the resets);
`sdof` and `beam` build the two structures' models; `linear_model` picks one. The modules import
`base` only, never this package's dispatch, so there is no import circle.
"""

from .base import (  # noqa: F401
    FREE,
    H,
    LEFT,
    RIGHT,
    U,
    V1,
    V2,
    W,
    WALL_SIGN,
    X1,
    X2,
    LinearModel,
    _contact_law,
    _unit,
    assemble,
    impulse_reset,
    initial_regime,
    mechanical_energy,
    restitution_matrix,
)
from .beam import beam_linear_model, beam_modal, effective_sdof, mode_layout  # noqa: F401
from .sdof import sdof_linear_model
from .._scene import SDOF, CantileverBeam

#: each structure type's model builder
BUILDERS = {SDOF: sdof_linear_model, CantileverBeam: beam_linear_model}


def linear_model(scene) -> LinearModel:
    """Assemble the regime matrices and switching functions of a piecewise-linear scene (the
    builder of its structure's type, `BUILDERS`)."""
    build = BUILDERS.get(type(scene.structure))
    if build is None:
        raise NotImplementedError(f"No model is built for a {type(scene.structure).__name__} structure.")
    return build(scene)
