"""Shared parameter sets for the model tests (default rig, extrinsic, off-axis geometries)."""
import functools

import numpy as np

from vsm_control.model import params as P

# Off-axis layout: unequal radii, rotated triangles, platform points off the joint-centre plane,
# so no attachment point lies on a rotation axis and the Hessian term does not vanish.
OFF_AXIS = {
    "geometry": {
        "base_points": [[-0.035, 0.062, 0.004], [-0.041, -0.055, -0.003], [0.072, 0.008, 0.0]],
        "platform_points": [[-0.021, 0.047, -0.018], [-0.032, -0.044, -0.025], [0.055, -0.012, -0.02]],
        "u": [0.004, -0.003, -0.29],
    }
}


@functools.lru_cache(maxsize=None)
def rig(convention: str = "intrinsic", off_axis: bool = False, d0: float | None = None) -> P.VSMParams:
    p = P.load_params()
    over = {"geometry": {"convention": convention}}
    if off_axis:
        over = {"geometry": {**OFF_AXIS["geometry"], "convention": convention}}
    p = p.derive(over)
    if d0 is not None:
        p = p.with_spring_stroke(d0)
    return p


ALL_RIGS = [("intrinsic", False), ("extrinsic", False), ("intrinsic", True), ("extrinsic", True)]

POSES = [np.array([b, g]) for b in (-0.45, -0.2, 0.0, 0.15, 0.4) for g in (-0.15, 0.0, 0.1)]
