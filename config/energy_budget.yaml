# The gait demo's energy budget over the stance (vsm_bringup.demo.energy, issue #15; thesis 1: the
# motivation of the VSM is to store and return energy in its springs). SI units.
smoothing_window: 0.5      # [s] centred moving average of the power signals and the spring energy before
                           # their positive and negative parts are integrated: the leg forces (0.5 N noise)
                           # and the encoder-derived velocities would otherwise add noise to both parts
# The thesis's rigid-actuator figure (thesis 4.2, Table 4 "Design data of the actuators in rigid
# configuration", robot mass 63 kg): peak actuator power for the gait's pitch and roll demands.
thesis_rigid:
  robot_mass: 63.0         # [kg]
  pitch_power: 1185.0      # [W] front actuator, pitch (18.5 W/kg)
  pitch_force: 2623.0      # [N]
  pitch_velocity: 0.866    # [m/s]
  roll_power: 19.86        # [W] rear actuators, roll (0.32 W/kg)
