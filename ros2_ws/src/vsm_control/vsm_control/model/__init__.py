"""vsm_control.model: ROS-free model library of the VSM ankle (thesis sections 3-4, Appendix B).

numpy/scipy only (scipy only in the thesis-reference solvers and the gait interpolation; no
rclpy). SI units; pose x = [beta, gamma] = [pitch, roll] [rad]; legs 0..2 = thesis legs 1..3
(leg 3 = front, on the x axis). Signs: leg force τ > 0 = the leg pushes (eq. 3.17); q_f > 0 =
spring extended (τ < 0); f = J†ᵀτ [Nm] is the torque the legs exert on the end-effector = the load
the ankle carries ("external_torque", thesis 3.6: J†ᵀτ - f = 0; the environment applies -f);
stiffness K = -df/dx at fixed q_a [Nm/rad], positive definite when stable.

params (config/rig.yaml)
    (config files are found and read by vsm_control.config: config_path(name), load_yaml(path))
    load_params(path=None) -> VSMParams                    frozen, validated; errors name the field
    params_from_dict(data) -> VSMParams; params_to_dict(params) -> the rig.yaml mapping (exact round trip)
    VSMParams: base_points (3,3) s_i, platform_points (3,3) b_i, u (3,), convention, springs: 3 SpringParams
        (one per leg; rig.yaml spring.legs), laws (3 SpringLaw), spring (the common one; ParameterError when
        the legs differ), limits: Limits, load_unit: LoadUnitParams, calibration: SensorCalibration,
        zero_pose_lengths, derive(overrides), with_spring_stroke(d0), sub_mechanism(legs) -> RigidMechanism, to_dict()
    Limits: actuator_min/max (3,), max_leg_force, max_chamber_pressure, max_spring_stroke (= min of
        spring_strokes), spring_strokes (3,) per leg, pitch_range, roll_range
    LoadUnitParams: base_points (2,3), platform_points (2,3), u, convention, limits: LoadUnitLimits
kinematics (eq. 3.2-3.12; `mech` = VSMParams | LoadUnitParams | RigidMechanism)
    rotation(pose, convention) -> (3,3); leg_vectors(mech, pose) -> (n,3); leg_lengths(mech, pose) -> (n,)
    jacobian_pinv(mech, pose) -> J† (n,2) = dl/dx; jacobian_pinv_derivative(mech, pose) -> (n,2,2)
    leg_geometry(mech, pose) -> (l, J†, H); constraint_jacobians(mech, pose) -> (J_x, J_q) of eq. 3.6
    torque_from_leg_forces(mech, pose, τ) -> f = J†ᵀτ; leg_velocities(mech, pose, x') -> J† x'
    kernel_direction(params, pose) -> n (3,); manipulability(mech, pose, legs=None); dexterity(...)
    forward_kinematics(mech, lengths, x0=None) -> (pose, rms, iterations)
    load_unit_leg_lengths(lu, pose) -> (2,); load_unit_jacobian(lu, pose) -> (2,2);
    load_unit_forward(lu, lengths) -> pose; load_unit_leg_forces(lu, pose, torque) -> (2,)
spring (eq. 3.15-3.17; vectorised over values)
    SpringParams: kappa, area, p0_a, p0_b, V0_a, V0_b, d0; d_a, d_b, c_a, c_b, c0, p0, is_symmetric, law, to_yaml()
    spring_force(spring, q_f) [N]; spring_rate(spring, q_f) = dF/dq_f [N/m] (< 0);
    spring_stiffness = -rate; spring_energy [J]; chamber_pressures -> (p_a, p_b) [Pa];
    spring_deflection(spring, force) -> q_f (inverse); leg_deflections(springs, forces) per leg;
    deflection_limits(spring, limits, leg=None); SpringLaw (scalar; leg_state: the solvers' Newton pass)
calibration (rig.yaml calibration:; absent = ideal; imperfections: is ignored)
    SensorCalibration: force_offset (5,), force_gain (5,), angle_offset (2,), seal_friction (3,), metadata;
        correct_forces(raw5) -> true5, correct_pose(raw2) -> true2 (and the sensor laws sensor_forces/sensor_pose)
stiffness (eq. 3.18, Alg. 1)
    stiffness_matrix(params, pose, q_a) -> K (2,2); stiffness(params, pose, q_a) -> StiffnessResult
        (matrix, active, passive, eigenvalues, eigenvectors, leg_forces, spring_deflections, torque);
    stiffness_from_leg_forces(params, pose, τ); eig_sym2(k11, k12, k22); stiffness_sum(jac, hess, τ, k)
quasistatic (Table 2, Alg. 2-5)
    solve_forward(params, q_a, external_torque=(0,0), x0=None, *, limits=None) -> ForwardResult
    solve_forward_full(params, q_a, q_f, x0=None) -> ForwardFullResult                  (Alg. 3)
    solve_inverse(params, pose, external_torque=(0,0), objective=None, *, pitch_stiffness=None,
        roll_stiffness=None, weights=None, preload=None, warm_start=None, limits=None,
        spring_stroke_limits=None, report_range=True) -> InverseResult   (reachable_range computed lazily)
        objectives: 'pitch_stiffness', 'roll_stiffness', 'weighted_fit', 'min_energy', 'min_force', 'preload'
        (a stiffness target outside its own reachable range -> 'stiffness_target_unreachable', success
        False, ranges in reason/reachable_range, nearest / best-fit configuration returned)
    results: success, status ('ok' | failure code), reason, iterations, residuals, violations, pose,
        external_torque, actuator_lengths, spring_deflections, leg_forces, stiffness_matrix,
        stiffness_eigenvalues, ... (InverseResult also preload, preload_range, reachable_range,
        configuration_valid, preload_minima: the local minima ((s, value), ...) of 'weighted_fit' /
        'min_energy', solved globally on every call); to_dict()
    thesis_inverse / thesis_inverse_stiffness / thesis_forward: the thesis's scipy least_squares way
analysis (config/design_analysis.yaml): manipulability_maps, singular_poses, stiffness_maps, transmission,
    write_analysis(params, design, out_dir) -> summary (Fig. 4.3, Fig. 4.9, Table 4 as PNG + CSV)
gait (config/gait_stance.yaml): load_stance_profile, solve_stance, run_study, rig_torque_scale,
    write_study (thesis 4.6, Fig. 4.15/4.16, Appendix D back computation)
cli: vsm-model {inverse, forward, stiffness, analysis, gait} [--json]  (python -m vsm_control.model.cli)
"""
from .calibration import SensorCalibration  # noqa: F401
from .params import (ParameterError, Limits, LoadUnitLimits, LoadUnitParams,  # noqa: F401
                     RigidMechanism, VSMParams, load_params, params_from_dict, params_to_dict)
from .spring import SpringParams  # noqa: F401
