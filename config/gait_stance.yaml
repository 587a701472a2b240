# Stance phase of one foot in level walking, for the offline gait study of vsm_control.model.gait
# (thesis 4.6, Fig. 4.13-4.16, Appendix D).
#
# Source: a smooth synthetic profile reconstructed from the thesis's description of its Fig. 4.13
# ("interpolation data according to [20]"): heel-strike bump before 20 % stance, maximum torque and
# deflection at about 80 % stance, peak ankle torque 1.8 Nm/kg (thesis 4.1, Table 3, refs [17], [12]),
# and the usual shape of normal-cadence sagittal ankle data (e.g. D. A. Winter, Biomechanics and
# Motor Control of Human Movement, 4th ed., 2009, ch. 5). The points below are NOT digitised
# measurements; replace them with measured data when available.
#
# Frames and signs (config/rig.yaml): pitch beta > 0 = plantarflexion (toe down, R = Rx(gamma) Ry(beta),
# x forward, z up). torque = f_beta per kg body mass [Nm/kg]: the ankle (muscle) moment, i.e. the
# torque the legs exert on the foot, f = J†ᵀ τ (thesis 3.6); > 0 = plantarflexing. Right after heel
# strike the moment is dorsiflexing (negative bump), then the plantarflexor moment rises to its peak
# before push-off. Roll (gamma) and roll torque are zero in this sagittal profile.
source: "synthetic reconstruction of thesis Fig. 4.13 (ref. [20]) shaped after Winter 2009 normal walking; not measured data"
body_mass: 63.0          # [kg] DFKI RH5 humanoid (thesis 4.3)
points:                   # [% stance, pitch angle [deg], pitch torque [Nm/kg]]
  - [0.0,    0.0,   0.00]
  - [4.0,    2.6,  -0.10]
  - [8.0,    4.6,  -0.17]   # heel-strike bump (plantarflexion to foot flat; dorsiflexing moment)
  - [12.0,   4.0,  -0.12]
  - [16.0,   2.0,  -0.02]
  - [20.0,   0.3,   0.12]
  - [30.0,  -3.0,   0.45]
  - [40.0,  -5.5,   0.75]
  - [50.0,  -7.5,   1.05]
  - [60.0,  -9.0,   1.35]
  - [70.0, -10.0,   1.62]
  - [76.0, -10.4,   1.76]
  - [80.0, -10.2,   1.80]   # peak torque 1.8 Nm/kg and maximum dorsiflexion (deflection)
  - [85.0,  -8.0,   1.70]
  - [90.0,  -3.0,   1.30]
  - [95.0,   5.0,   0.60]
  - [100.0, 15.0,   0.00]   # toe off
roll_deg: 0.0             # [deg] constant roll over the stance
roll_torque: 0.0          # [Nm/kg]

study:
  n_points: 51            # solve points over 0..100 % stance (2 % steps), monotone cubic interpolation
  d0: 0.015               # [m] spring half stroke of the gait study (thesis 4.6)
  # Offline (thesis) conditions: only |q_f| <= stroke, the actuator range and the work range are
  # enforced; the rig's 500 N / 10 bar limits are reported per point but not imposed (the 63 kg
  # peak torque needs ~2 kN in the front leg). The rig-scaled run scales the torque profile down
  # until every point fits the rig's limits (times rig_margin) and imposes all limits; the rig
  # includes the control unit, whose two legs apply -f (500 N each): with the default geometry
  # they bind first (scale ~0.20 with the 0.9 margin, against ~0.47 for the VSM alone).
  rig_margin: 0.9
  modes:
    predefined_stiffness:   # thesis Fig. 4.16: roll 900, pitch 800 Nm/rad (weighted fit: one free preload)
      objective: weighted_fit
      pitch_stiffness: 800.0
      roll_stiffness: 900.0
    energy_optimal:         # thesis future-work criterion: minimum stored spring energy
      objective: min_energy
    front_spring_50pct:     # thesis Fig. 4.15: front spring (leg 3) restricted to 50 % of d0
      objective: min_energy
      spring_stroke_fraction: [0.95, 0.95, 0.5]
