# Design analysis of the VSM (thesis 4.1-4.4, Fig. 4.3, 4.9, Table 3/4) for vsm_control.model.analysis.
# SI units unless the key says deg.

# Biomechanical data, thesis Table 3 (averaged from its refs [17], [12], [32], [3], [41]).
# Signs: plantarflexion = +beta (toe down), dorsiflexion = -beta; inversion/eversion = +-gamma.
table3:
  plantarflexion: {range_deg: 20.0, speed: 15.0, torque_per_kg: 1.8}   # speed [rad/s], torque [Nm/kg]
  dorsiflexion:   {range_deg: 60.0, speed: 15.0, torque_per_kg: 1.8}
  eversion:       {range_deg: 5.0,  speed: 2.5,  torque_per_kg: 0.25}
  inversion:      {range_deg: 5.0,  speed: 2.5,  torque_per_kg: 0.25}
  roll_range_factor: 2.0    # thesis 4.1: inversion/eversion "could be doubled" for the mechanism
body_mass: 63.0             # [kg] DFKI RH5 (thesis 4.3)

# Legs of the non-redundant design (thesis Fig. 3.2 left): the two rear legs (thesis legs 1, 2).
non_redundant_legs: [0, 1]

maps:
  n_pitch: 81               # grid over the design range (Table 3)
  n_roll: 41
  # Stiffness eigenvalue maps (Fig. 4.9) over the rig's work range (rig.yaml limits), at zero load;
  # one map per internal preload below [N] (0 = springs at q_f = 0, the thesis's positional stiffness).
  stiffness_preloads: [0.0, 300.0]
  # Condition index below which the dexterity is "low" (thesis footnote 5: [1e-6, 2e-4]).
  low_dexterity: 2.0e-4
