"""The controller node's force-loop and stiffness-estimate parameters (vsm_control.controller.force_params),
in-process: every one declared with a descriptor (units, range), the controller YAML's values in use,
on/off and gains changed at run time reach the loop, out-of-range values are refused and change
nothing, and ControllerState / StiffnessEstimate carry the loop's and the estimator's state."""
from __future__ import annotations

import math

import numpy as np
import pytest
import rclpy
import yaml
from rclpy.parameter import Parameter

from vsm_control.config import config_path
from vsm_control.controller import force_params
from vsm_control.controller.node import ControllerNode


@pytest.fixture()
def node():
    rclpy.init()
    params_file = str(config_path("controller.yaml", package="vsm_bringup"))
    n = ControllerNode(cli_args=["--ros-args", "--params-file", params_file])
    try:
        yield n
    finally:
        n.destroy_node()
        rclpy.shutdown()


def test_every_parameter_has_a_descriptor_and_the_yaml_value(node):
    yaml_text = config_path("controller.yaml", package="vsm_bringup").read_text()
    yaml_values = yaml.safe_load(yaml_text)["/**"]["ros__parameters"]
    names = ["force_loop", *force_params.LOOP_PARAMETERS, *force_params.ESTIMATOR_PARAMETERS,
             "stiffness_estimate_rate", "stiffness_estimate_min_samples", "stiffness_estimate_average_samples"]
    for name in names:
        assert name in yaml_values, name
        assert node.get_parameter(name).value == yaml_values[name], name
        desc = node.describe_parameters([name])[0]
        assert desc.description, name
        if name != "force_loop":
            assert desc.floating_point_range or desc.integer_range, name
    cfg = node.logic.config.force_loop
    assert cfg.enabled is False and cfg.preload_gain == yaml_values["force_loop_preload_gain"]


def test_run_time_changes_reach_the_loop_and_bad_values_change_nothing(node):
    results = node.set_parameters([Parameter("force_loop", value=True),
                                   Parameter("force_loop_preload_gain", value=3.5)])
    assert all(r.successful for r in results)
    assert node.logic.config.force_loop.enabled and node.logic.force_loop.config.preload_gain == 3.5
    refused = node.set_parameters([Parameter("force_loop_pose_max", value=5.0)])[0]   # beyond the range
    assert not refused.successful
    assert node.logic.force_loop.config.pose_max == pytest.approx(0.03)
    refused = node.set_parameters([Parameter("stiffness_estimate_forgetting", value=0.5)])[0]
    assert not refused.successful and node.estimate.estimator.config.forgetting == pytest.approx(0.999)
    msg = node._state_message(0, "ok", None, None, np.zeros(2), 0.0)
    assert msg.force_loop_enabled is True and msg.preload_correction == 0.0 and math.isnan(msg.preload_target)


def test_estimate_message_before_any_rig_state_is_invalid_and_nan(node):
    msg = node.estimate.message()
    assert not msg.valid and msg.samples == 0
    assert all(math.isnan(v) for v in msg.stiffness_matrix) and all(math.isnan(v) for v in msg.model_stiffness_matrix)
    node.estimate.add((0.1, 0.05), [300.0, 320.0, 280.0], [0.3, 0.3, 0.3])
    msg = node.estimate.message()
    assert all(math.isfinite(v) for v in msg.model_stiffness_matrix)
