"""Identification of the rig's parameters from its own measurements (issue #11), ROS-free.

  settings         config/calibration.yaml: design tolerances (the prior), experiment, fit
  experiment       the script (homing, tare, held poses with spring sweeps), the executor interface,
                   the load-cell guard; executors live above (vsm_bringup.calibrate: direct, ROS)
  samples          the recordings (raw sensor values per RigState)
  parameters       the 45 identified parameters, their prior, theta <-> rig.yaml
  measurement      what the sensors read for theta (spring law, geometry, friction, load cells,
                   torque balance), its whitening and analytic Jacobian
  fit              maximum a posteriori least squares, posterior covariance
  identifiability  the scaled Jacobian's singular values: what the data determine, what the prior
  evaluation       a model against a reference rig: held-out forces and K, the demo's gait stance
  report           the calibrated rig file, the summary, the PNG
Frames, units and sign conventions are config/rig.yaml's (SI; pose [pitch, roll]; leg force
positive = pushes, eq. 3.17; K = -df/dx at fixed q_a).
"""
