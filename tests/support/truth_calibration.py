"""A rig file that describes a simulated truth exactly: what a perfect `./vsm calibrate` would write.

`calibrated_params(truth)` takes the truth's geometry and per-leg springs (its VSMParams, through
vsm_control.model.params.params_to_dict) and turns its transducer imperfections into the rig file's
`calibration:` section (force_offset, force_gain, angle_offset, seal_friction: vsm_sim.truth's
imperfections and vsm_control.model.calibration use the same sensor laws, raw = gain * true + offset,
raw = true + offset). Encoder offsets are not calibration: homing references the counters.
"""
from __future__ import annotations

from pathlib import Path

import yaml

from vsm_control.model.params import VSMParams, params_from_dict, params_to_dict


def calibrated_mapping(truth) -> dict:
    data = params_to_dict(truth.params)
    imp = truth.imperfections
    data["calibration"] = {"force_offset": list(imp.force_offset), "force_gain": list(imp.force_gain),
                           "angle_offset": list(imp.angle_offset), "seal_friction": list(imp.seal_friction),
                           "source": f"exact calibration of the truth {truth.source}"}
    return data


def calibrated_params(truth) -> VSMParams:
    return params_from_dict(calibrated_mapping(truth))


def write_calibrated_rig_file(truth, path) -> Path:
    path = Path(path)
    path.write_text(yaml.safe_dump(calibrated_mapping(truth), sort_keys=False))
    return path
