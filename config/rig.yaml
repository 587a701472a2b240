# Mechanism parameters of the VSM ankle test rig (thesis sections 3-5). Source of truth for
# vsm_control.model (kinematics, springs, stiffness, quasi-static solvers) and everything built on it.
# SI units throughout: m, m^2, m^3, N, Pa, rad.
#
# Frames (thesis Fig. 3.3/4.1):
#   {s}  base frame, origin at the centre of the top plate (the shank side), z up, x forward
#        (towards the toe; thesis leg 3, the front leg, lies on the x axis), y to the left.
#   {b}  end-effector frame, origin at the ankle joint centre (pitch and roll axes intersect there),
#        coincident in orientation with {s} at the zero pose.
#   u    vector from the {s} origin to the {b} origin, in {s}.
#   pose x = [beta, gamma] = [pitch about y, roll about x].
#   convention intrinsic: R = Rx(gamma) Ry(beta) (thesis default, matches how the rig's angle
#              sensors measure: roll on the outer plate axis, pitch on the inner ring axis);
#   convention extrinsic: R = Ry(beta) Rx(gamma).
# Leg i (code index 0..2 = thesis legs 1..3): leg vector d_i = u + R b_i - s_i (eq. 3.2),
# length |d_i| = q_a,i + q_f,i (eq. 3.4: actuator coordinate plus spring deflection).
#
# The thesis gives no numeric geometry. The default is its symmetric layout (Fig. 4.1): s_i and b_i
# on concentric equilateral triangles of equal radius r = 0.06 m (legs 1, 2, 3 at 120, 240, 0 deg;
# leg 3 on the x axis), b_i in the plane of the joint centre, legs vertical at the zero pose.
# r = 0.06 m is the lever the thesis's load figures imply (1.8 Nm/kg * 63 kg / 0.06 m ~ 2 kN).
# Every number below marked "to be measured on the rig" is a design estimate, not a measurement.

geometry:
  convention: intrinsic
  # {s} -> {b}: joint centre 0.30 m below the top plate (shank length of the rig). To be measured on the rig.
  u: [0.0, 0.0, -0.30]
  # s_i in {s} [m] (top plate attachment points). To be measured on the rig.
  base_points:
    - [-0.030, 0.05196152422706632, 0.0]    # leg 1 (rear left, 120 deg)
    - [-0.030, -0.05196152422706632, 0.0]   # leg 2 (rear right, 240 deg)
    - [0.060, 0.0, 0.0]                     # leg 3 (front, 0 deg, on the x axis)
  # b_i in {b} [m] (end-effector plate attachment points). To be measured on the rig.
  platform_points:
    - [-0.030, 0.05196152422706632, 0.0]
    - [-0.030, -0.05196152422706632, 0.0]
    - [0.060, 0.0, 0.0]

spring:
  # Double-acting closed pneumatic cylinder, isentropic (eq. 3.15/3.16):
  #   F(q_f) = A [p0_a (V0_a / (A (d_a + q_f)))^kappa - p0_b (V0_b / (A (d_b - q_f)))^kappa],
  #   d_a = V0_a / A, d_b = V0_b / A. Positive F = the leg pushes; q_f > 0 = spring extended.
  # With p0_a = p0_b = p0 and V0_a = V0_b = A d0 this is eq. 3.17, c0 = p0 A d0^kappa.
  # The keys below are the common values of the three legs' springs. Optional per-leg overrides
  # (the real springs differ: filling pressure per chamber, dead volume), exactly 3 entries in leg
  # order, each with any of chamber_a: {p0, V0}, chamber_b: {p0, V0}, area, d0 (kappa is common);
  # a key a leg does not give keeps the common value (a leg changing area or d0 without V0 keeps
  # the common dead volume V0 - area d0); limits derived from a spring (stroke fraction of d0,
  # pressure check) are per leg:
  #   legs:
  #     - {chamber_a: {p0: 1.02e5}, chamber_b: {p0: 1.01e5, V0: 1.1e-5}}   # leg 1
  #     - {}                                                                 # leg 2: the common spring
  #     - {chamber_a: {V0: 1.08e-5}}                                         # leg 3
  kappa: 1.4                     # heat-capacity ratio of air [-] (thesis 3.4)
  area: 7.0685834705770345e-4    # piston area pi/4 * 0.03^2 [m^2] (thesis 4.1). Purchased cylinder is a Landefeld SQ 32/15 (32 mm bore?): to be measured on the rig.
  d0: 0.015                      # half stroke = chamber length at q_f = 0 [m] (thesis 4.6/5: 0.015 m). To be measured on the rig.
  chamber_a:                     # chamber whose pressure pushes the leg apart (grows when the spring extends)
    p0: 101325.0                 # filling pressure at q_f = 0 [Pa] (one atmosphere, thesis 4.1). To be measured on the rig.
    V0: 1.060287520586555e-5     # volume at q_f = 0 [m^3] = area * d0 (no dead volume); null = area * d0. To be measured on the rig.
  chamber_b:                     # chamber whose pressure pulls the leg together
    p0: 101325.0                 # [Pa] to be measured on the rig
    V0: 1.060287520586555e-5     # [m^3] to be measured on the rig

limits:
  # Actuator coordinate q_a range as fractions of the zero-pose leg length (thesis 4.1: 85-125 %).
  actuator_length_fraction: [0.85, 1.25]
  max_leg_force: 500.0           # |tau_i| [N]: 1200 N drives limited with safety factor 1.5 on the 10 bar springs (thesis 5.1)
  max_chamber_pressure: 1.0e6    # absolute chamber pressure [Pa] (10 bar, thesis 5.1; taken as absolute, the conservative reading)
  # |q_f| <= max_spring_stroke_fraction * d0 (< d0: keeps the piston off the end stops). Margin to be measured on the rig.
  max_spring_stroke_fraction: 0.95
  # Work range of the end-effector [rad]: pitch +-30 deg, roll +-10 deg (thesis Table 3: inversion/
  # eversion 5 deg doubled; walking pitch within +-20 deg). Mechanical end stops to be measured on the rig.
  pitch_range: [-0.5235987755982988, 0.5235987755982988]
  roll_range: [-0.17453292519943295, 0.17453292519943295]

load_unit:
  # The testbed's control unit (thesis 5, Fig. 5.1): a rigid, non-redundant 2-leg parallel mechanism
  # mirrored below the end-effector that imposes motions and loads. Same model as the VSM with one
  # constraint equation deleted and no springs: leg vector d_j = u + R b_j - s_j, R from the VSM pose.
  # Its base frame is parallel to {s}, origin at the bottom plate centre; u points from there to {b}.
  # Legs at the positions of VSM legs 1 and 2 (mirrored), attached 0.02 m under the joint centre.
  # All values to be measured on the rig.
  u: [0.0, 0.0, 0.30]
  base_points:
    - [-0.030, 0.05196152422706632, 0.0]    # load-unit leg 1 (rear left)
    - [-0.030, -0.05196152422706632, 0.0]   # load-unit leg 2 (rear right)
  platform_points:
    - [-0.030, 0.05196152422706632, -0.02]
    - [-0.030, -0.05196152422706632, -0.02]
  limits:
    actuator_length_fraction: [0.85, 1.25]  # of the zero-pose leg length, as the VSM legs
    max_leg_force: 500.0                    # [N] same 1200 N drives, structure rated for 500 N (thesis App. C)

# Optional sensor calibration, written by `./vsm calibrate` (absent = ideal sensors). Parsed into
# vsm_control.model.calibration.SensorCalibration (VSMParams.calibration):
#   calibration:
#     force_offset: [o1, o2, o3, o4, o5]  # [N] 3 VSM leg load cells, then the 2 load-unit legs: raw = gain * true + offset
#     force_gain: [g1, g2, g3, g4, g5]    # [-]
#     angle_offset: [pitch, roll]         # [rad] raw = true + offset
#     seal_friction: [F1, F2, F3]         # [N] Coulomb friction of each leg's piston (identified)
#     # anything else under calibration (std, residuals, source, date) is kept as metadata, not interpreted
# The simulator's truth files also carry a top-level `imperfections:` section (seal_friction,
# force_offset, force_gain, angle_offset, encoder_offset); the model accepts and ignores it (the
# controller and driver never read the truth).
