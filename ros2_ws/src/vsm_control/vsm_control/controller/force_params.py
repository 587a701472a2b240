"""ROS parameters of the force-based loop and of the live stiffness estimate (with descriptors):
declared on the controller node, turned into ForceLoopConfig / EstimatorConfig, changed at run time.
Defaults are the dataclasses'; the values in use come from the controller YAML
(vsm_bringup/config/controller.yaml)."""
from __future__ import annotations

from dataclasses import replace

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

from vsm_control.controller.force_loop import ForceLoopConfig
from vsm_control.estimation import EstimatorConfig

# parameter name -> (ForceLoopConfig field, description, lo, hi)
LOOP_PARAMETERS = {
    "force_loop_preload_gain": ("preload_gain", "integral gain k_s of the preload error [1/s]", 0.0, 50.0),
    "force_loop_preload_rate_limit": ("preload_rate_limit", "|dc/dt| max of the preload correction [N/s]", 0.0, 5000.0),
    "force_loop_preload_max": ("preload_max", "|c| max of the preload correction [N]", 0.0, 2000.0),
    "force_loop_pose_gain": ("pose_gain", "integral gain k_x of the pose error, hold-pose mode [1/s]", 0.0, 50.0),
    "force_loop_pose_rate_limit": ("pose_rate_limit", "|do/dt| max of the pose offset per axis [rad/s]", 0.0, 1.0),
    "force_loop_pose_max": ("pose_max", "|o| max of the pose offset per axis [rad]", 0.0, 0.2),
    "force_loop_limit_band": ("limit_band", "a leg measured this close to its (margined) force bound is not "
                                            "pushed further by the loop [N]", 0.0, 200.0),
    "force_loop_settle_tolerance": ("settle_tolerance", "the loop integrates only with the drives this close "
                                                        "to the command [m]", 1e-6, 0.01),
}
# parameter name -> (EstimatorConfig field, description, lo, hi)
ESTIMATOR_PARAMETERS = {
    "stiffness_estimate_forgetting": ("forgetting", "RLS forgetting factor per RigState sample [-]", 0.9, 1.0),
    "stiffness_estimate_actuator_tolerance": ("actuator_tolerance", "actuator lengths count as fixed within "
                                                                    "this; beyond it a new estimate starts [m]",
                                              1e-7, 0.01),
    "stiffness_estimate_min_excitation": ("min_excitation", "rms pose excursion for a valid estimate [rad]", 1e-6, 0.1),
}


def _float(description: str, lo: float, hi: float) -> ParameterDescriptor:
    return ParameterDescriptor(description=description,
                               floating_point_range=[FloatingPointRange(from_value=lo, to_value=hi)])


def declare(node) -> None:
    loop, est = ForceLoopConfig(), EstimatorConfig()
    node.declare_parameter("force_loop", loop.enabled, ParameterDescriptor(
        description="force-based loop on (thesis 5): preload correction along the kernel direction from the "
                    "measured leg forces, pose integral in hold-pose mode; off: feed-forward only"))
    for name, (attr, text, lo, hi) in LOOP_PARAMETERS.items():
        node.declare_parameter(name, float(getattr(loop, attr)), _float(text, lo, hi))
    node.declare_parameter("stiffness_estimate_rate", 10.0, ParameterDescriptor(
        description="StiffnessEstimate publication rate [Hz]", read_only=True,
        floating_point_range=[FloatingPointRange(from_value=0.1, to_value=100.0)]))
    for name, (attr, text, lo, hi) in ESTIMATOR_PARAMETERS.items():
        node.declare_parameter(name, float(getattr(est, attr)), _float(text, lo, hi))
    node.declare_parameter("stiffness_estimate_min_samples", int(est.min_samples), ParameterDescriptor(
        description="block means (of stiffness_estimate_average_samples RigStates) for a valid estimate [-]",
        integer_range=[IntegerRange(from_value=3, to_value=100000, step=1)]))
    node.declare_parameter("stiffness_estimate_average_samples", int(est.average_samples), ParameterDescriptor(
        description="RigState samples averaged into one RLS update (angle sensor noise) [-]",
        integer_range=[IntegerRange(from_value=1, to_value=1000, step=1)]))


def loop_config(node) -> ForceLoopConfig:
    values = {attr: float(node.get_parameter(name).value) for name, (attr, *_) in LOOP_PARAMETERS.items()}
    return ForceLoopConfig(enabled=bool(node.get_parameter("force_loop").value), **values)


def estimator_config(node) -> EstimatorConfig:
    values = {attr: float(node.get_parameter(name).value) for name, (attr, *_) in ESTIMATOR_PARAMETERS.items()}
    return EstimatorConfig(min_samples=int(node.get_parameter("stiffness_estimate_min_samples").value),
                           average_samples=int(node.get_parameter("stiffness_estimate_average_samples").value),
                           **values)


def changed_loop_config(current: ForceLoopConfig, values: dict) -> ForceLoopConfig | None:
    """The loop config after a parameter change (None when no loop parameter changed);
    ValueError for an invalid value."""
    changes = {attr: float(values[name]) for name, (attr, *_) in LOOP_PARAMETERS.items() if name in values}
    if "force_loop" in values:
        changes["enabled"] = bool(values["force_loop"])
    if not changes:
        return None
    config = replace(current, **changes)
    config.check()
    return config


def changed_estimator_config(current: EstimatorConfig, values: dict) -> EstimatorConfig | None:
    changes = {attr: float(values[name]) for name, (attr, *_) in ESTIMATOR_PARAMETERS.items() if name in values}
    for name, attr in (("stiffness_estimate_min_samples", "min_samples"),
                       ("stiffness_estimate_average_samples", "average_samples")):
        if name in values:
            changes[attr] = int(values[name])
    if not changes:
        return None
    config = replace(current, **changes)
    config.check()
    return config

