# Identification of the rig's parameters: `./vsm calibrate` (vsm_control.calibration, vsm_bringup.calibrate).
# SI units (m, N, Pa, rad, s). Read by vsm_control.calibration.settings.
#
# tolerances: the rig's design tolerances (drawings, datasheets), the prior of the least-squares fit.
# Each is taken as a uniform band: the prior is Gaussian with the band's centre as mean and its
# standard deviation (half-width / sqrt 3). A direction of the parameter space the experiment does
# not determine stays where this prior puts it (the report says which).
tolerances:
  attachment_points: 0.002     # [m] each component of each VSM base point s_i and platform point b_i, +- (slots, thesis 5.1)
  u: 0.002                     # [m] each component of the {s} -> {b} vector, +-
  p0: 0.05                     # [-] relative, filling pressure of each chamber, +-
  dead_volume: [0.0, 0.15]     # [-] V0 / (area d0) - 1 of each chamber (the cylinder's dead volume; >= 0 by construction)
  seal_friction: [0.0, 20.0]   # [N] Coulomb friction of each piston seal
  force_gain: 0.02             # [-] relative, each of the 5 load cells (datasheet calibration, Burster 8431): the absolute force scale
  tare_pin: 0.0                # [rad] the tare fixture's pin: how far its zero may be from the mechanical zero pose, +-

experiment:
  # Poses the ankle is held at (the control unit holding its legs); at each, every VSM leg sweeps
  # its spring out and back through its deflection range at constant speed (seal friction: each
  # deflection is passed in both directions). A grid: every pitch with every roll [rad].
  pitch: [-0.40, -0.20, 0.0, 0.20, 0.40]
  roll: [-0.14, 0.0, 0.14]
  sweep_speed: 0.025           # [m/s] actuator speed during a sweep (the piston's speed relative to its cylinder)
  move_speed: 0.02             # [m/s] actuator speed between poses
  stop_force: 300.0            # [N] a sweep turns back when a measured VSM or control-unit leg force reaches this,
  stop_lead_time: 0.04         # [s] extrapolated this far ahead at its present rate (near a stroke's end the
                               # force grows ~3 kN/s at sweep_speed; feedback, transport and the drive's lag delay the turn)
  max_deflection: 0.75         # [-] of d0: a sweep turns back at this nominal deflection at the latest (nominal force there < 500 N)
  settle_time: 0.3             # [s] after a pose move and after the control unit takes the hold
  min_piston_speed: 0.015      # [m/s] spring-law samples need |dq_f/dt| above this (the sign of the seal friction)
  tare_samples: 250            # readings averaged per channel in the tare state
  sample_period: 0.01          # [s] one sample per RigState (driver.yaml ros.rig_state_rate 100 Hz)
  # The load-cell guard (every sample): the five load cells' torques on the ankle must balance with
  # the nominal geometry (lever arms within ~3 %, gains within 2 %) to within this, else the
  # experiment stops (a stuck or dead load cell). 300 N in a leg is ~18 Nm.
  balance_tolerance: 2.0       # [Nm]
  balance_relative: 0.1        # [-] of the legs' summed torque magnitudes
  balance_samples: 5           # consecutive samples

fit:
  max_iterations: 60           # Levenberg-Marquardt iterations of each pass (about 6 are needed)
  passes: 2                    # the second pass reweights the spring-law residuals with the fitted spring rates
  identified_fraction: 0.5     # a parameter counts as identified when the data remove at least this fraction of its prior variance

driver:
  # During identification the driver's sensor cross-check (config/driver.yaml feedback.plausibility_force_tolerance)
  # compares the measured leg forces with the not yet calibrated model. This is the tolerance the
  # calibration runs it with (every other driver setting is driver.yaml's). Within the design
  # tolerances the uncalibrated model is off by up to ~300 N near the sweeps' ends (dead volume,
  # attachment points along the leg); a stuck or dead load cell still faults: a sweep it does not
  # stop runs to max_deflection, where the model's force is beyond this tolerance.
  plausibility_force_tolerance: 100000.0   # [N]
