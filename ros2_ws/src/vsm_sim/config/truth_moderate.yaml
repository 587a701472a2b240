# A truth of the simulated rig with moderate errors (issue #11): what the real rig may be like, which
# the controller and the driver never read (they keep config/rig.yaml). Use: `vsm_sim rig --truth PATH`.
# Format: config/rig.yaml's (read by vsm_control.model.params.params_from_dict) plus `imperfections`
# (vsm_sim.truth). Against rig.yaml: every VSM attachment point moved 1 mm (slots, thesis 5.1), chamber a
# filled 3 % above and chamber b 2 % below one atmosphere, 10 % dead volume in both chambers, 10 N seal
# friction per piston, load-cell offsets 3 N and gains 1 %, angle offsets 5 mrad, encoder offsets 3 mm.
# The load unit (the testbed's instrument) and the limits are rig.yaml's.

geometry:
  convention: intrinsic
  u: [0.0, 0.0, -0.30]
  base_points:
    - [-0.029, 0.051961524227, 0.0]   # s 1: moved +1, +0, +0 mm (x, y, z)
    - [-0.03, -0.052961524227, 0.0]   # s 2: moved +0, -1, +0 mm (x, y, z)
    - [0.06, 0.0, 0.001]   # s 3: moved +0, +0, +1 mm (x, y, z)
  platform_points:
    - [-0.03, 0.052961524227, 0.0]   # b 1: moved +0, +1, +0 mm (x, y, z)
    - [-0.03, -0.051961524227, -0.001]   # b 2: moved +0, +0, -1 mm (x, y, z)
    - [0.059, 0.0, 0.0]   # b 3: moved -1, +0, +0 mm (x, y, z)

spring:
  kappa: 1.4
  area: 0.0007068583470577034
  d0: 0.015
  chamber_a:
    p0: 104364.75          # +3 %
    V0: 1.1663162726452106e-05   # area * d0 + 10 % dead volume
  chamber_b:
    p0: 99298.5           # -2 %
    V0: 1.1663162726452106e-05   # area * d0 + 10 % dead volume

limits:
  actuator_length_fraction: [0.85, 1.25]
  max_leg_force: 500.0
  max_chamber_pressure: 1.0e6
  max_spring_stroke_fraction: 0.95
  pitch_range: [-0.5235987755982988, 0.5235987755982988]
  roll_range: [-0.17453292519943295, 0.17453292519943295]

load_unit:
  u: [0.0, 0.0, 0.30]
  base_points:
    - [-0.03, 0.05196152422706632, 0.0]
    - [-0.03, -0.05196152422706632, 0.0]
  platform_points:
    - [-0.03, 0.05196152422706632, -0.02]
    - [-0.03, -0.05196152422706632, -0.02]
  limits:
    actuator_length_fraction: [0.85, 1.25]
    max_leg_force: 500.0

imperfections:
  seal_friction: [10.0, 10.0, 10.0]                  # [N] per piston
  force_offset: [3.0, -3.0, 3.0, -3.0, 3.0]          # [N] VSM legs 1-3, load-unit legs 1-2
  force_gain: [1.01, 0.99, 1.01, 0.99, 1.01]         # [-]
  angle_offset: [0.005, -0.005]                      # [rad] pitch, roll
  encoder_offset: [0.003, -0.003, 0.003, -0.003, 0.003]   # [m] VSM drives 1-3, load-unit drives 1-2
