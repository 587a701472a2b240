"""Quasi-static problems of the VSM (thesis 3.6, Table 2, Alg. 2-5), solved exactly and robustly.

Model: leg lengths l(x) = q_a + q_f (eq. 3.4), leg forces τ_i = F(q_f,i) (eq. 3.16/3.17, positive =
the leg pushes), equilibrium (thesis 3.6)

    J†(x)ᵀ τ - f = 0,

with f = [f_beta, f_gamma] [Nm] the *external torque* in the thesis's sense: the load torque the
mechanism carries, i.e. the generalised torque the legs exert on the end-effector (eq. 3.12). The
environment (ground, load unit) acts on the end-effector with -f. Stiffness K = -df/dx at fixed
q_a (positive definite when stable, see vsm_control.model.stiffness).

Problems (Table 2):
  solve_forward       q_a, f  -> x, q_f      (Alg. 2): 2-D damped Newton on the potential
                      Pi(x) = sum e(l_i(x) - q_a,i) + fᵀx (grad Pi = -(J†ᵀτ - f), Hessian = K), so it
                      finds the stable equilibrium and never leaves the chamber range.
  solve_forward_full  q_a, q_f -> x, f       (Alg. 3): rigid forward kinematics on l = q_a + q_f, then f.
  solve_inverse       x, f (+ objective) -> q_a, q_f (Alg. 4/5 replaced): with pose and load fixed the
                      leg forces are τ = τ_p + s n, τ_p = J† (J†ᵀJ†)⁻¹ f the minimum-norm solution and
                      n the unit kernel direction of J†ᵀ (Fig. 3.6); the single internal preload s [N]
                      is the only free parameter. Every limit maps to an interval of s (exact), and
                      s is chosen for the objective by safeguarded 1-D Newton-type steps on K_vv(s)
                      with its analytic first and second derivatives (quadratic-model steps, brackets):
        'pitch_stiffness'  K_beta_beta = pitch_stiffness   [Nm/rad]
        'roll_stiffness'   K_gamma_gamma = roll_stiffness  [Nm/rad]
        'weighted_fit'     min w_b (K_bb - t_b)² + w_g (K_gg - t_g)² (default w = 1/t²: relative errors);
                           one preload cannot in general meet both targets, so the fit succeeds when
                           each weighted target lies within its own reachable range (min..max of its
                           K_vv over the admissible preloads); a target outside it gives
                           'stiffness_target_unreachable' with the ranges and the best fit
        'min_energy'       min stored spring energy sum e(q_f,i) (thesis's future-work criterion)
        'min_force'        min max_i |τ_i| (keeps the drives furthest from their force limit)
        'preload'          s = preload [N] given directly
      K_vv(s) is convex in s (the spring stiffness k(τ) is convex in the force), so each stiffness
      target has at most two solutions; the one on the side of the stiffness minimum where the
      reference preload lies is returned (reference = the warm start's preload, else 0 = minimum-norm
      forces; on a tie the positive, compressive branch). The weighted fit and the minimum energy can
      have several local minima (e.g. a negative- and a positive-preload branch of the fit): they are
      solved globally on every call (scalar.global_minimize), warm or cold; the warm start (its
      preload_minima) only seeds the search. The result lists the local minima (preload_minima) and
      returns the global one (a tie: the larger preload). reachable_range gives the K_bb and K_gg range
      over the admissible preloads (computed on first access).

Every result has success, status ('ok' or a failure code), reason, iterations and residuals; limit
violations are never silent. Malformed input (NaN, wrong shapes) raises ValueError.
Tolerances: equilibrium residual |J†ᵀτ(q_f) - f| < 1e-6 Nm for success (typically 1e-13), spring
law residual < 1e-6 N (typically 1e-12), kinematic residual |l - q_a - q_f| < 1e-12 m; stiffness
targets are solved to 1e-9 relative (typically 1e-13) and success requires 1e-6 relative.

Each leg has its own spring law (VSMParams.springs / laws); limits derived from a spring are per leg.

Speed (the inverse solve runs in a control loop): everything is plain floats (numpy object
creation dominates 3-element work); the per-pose geometry is computed once per solve; each
evaluation of K_vv(s) is one SpringLaw.leg_state pass per leg from a Taylor predictor or the spring
law's table; a stiffness target typically needs 3 evaluations (the reference preload, two model
steps) and a last step taken without evaluating, verified by the final configuration.

Modules: results (dataclasses), scalar (1-D solvers), preload (K_vv(s), E(s)), limits (limit
table, admissible preload interval, re-check), targets (stiffness targets, reachable ranges),
inverse, forward, thesis (scipy least_squares references).
"""
from .forward import solve_forward, solve_forward_full  # noqa: F401
from .inverse import GLOBAL_OBJECTIVES, OBJECTIVES, TIE_RTOL, solve_inverse  # noqa: F401
from .limits import LIMIT_SLACK  # noqa: F401
from .results import EQUILIBRIUM_TOL, SPRING_TOL, ForwardFullResult, ForwardResult, InverseResult  # noqa: F401
from .targets import TARGET_RTOL  # noqa: F401
from .thesis import thesis_forward, thesis_inverse, thesis_inverse_stiffness  # noqa: F401
