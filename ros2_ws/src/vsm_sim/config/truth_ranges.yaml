# Largest errors of a random truth of the simulated rig (vsm_sim.truth.random_truth, `vsm_sim truth`):
# the ranges of issue #11's "Done when". SI units. Each quantity is drawn uniformly:
#   attachment_points, u: a displacement of uniform direction and length in [0, range] per point/vector
#   p0: relative, in [-range, +range] per chamber;  V0: relative dead volume in [0, range] on area * d0
#   seal_friction: [0, range] per leg;  force_offset, angle_offset, encoder_offset: [-range, +range]
#   force_gain: 1 + [-range, +range] per load cell
attachment_points: 0.002     # [m] each VSM base and platform attachment point (slots, thesis 5.1)
u: 0.002                     # [m] {s} -> {b} vector
p0: 0.05                     # [-] filling pressure of each chamber
V0: 0.15                     # [-] dead volume of each chamber
seal_friction: 20.0          # [N] Coulomb friction of each piston seal
force_offset: 5.0            # [N] each of the 5 leg load cells
force_gain: 0.02             # [-] each of the 5 leg load cells
angle_offset: 0.01           # [rad] pitch and roll angle sensors
encoder_offset: 0.005        # [m] each of the 5 drives' position counters at power-up
