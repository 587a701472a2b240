# The ankle stiffness identified on the rig from measured motion and loads (live, vsm_control), beside
# the model's K for the same configuration. K = -df/dx at fixed actuator lengths [Nm/rad], row-major
# [k_pp, k_pr, k_rp, k_rr], frame {b}, pose x = [pitch, roll]; f = J_dagger^T tau from the measured leg forces.

std_msgs/Header header
float64[4] stiffness_matrix          # identified K [Nm/rad]
float64[4] stiffness_std             # one standard deviation of each entry [Nm/rad]
float64[4] model_stiffness_matrix    # the model's K at the measured configuration [Nm/rad]
float64[2] pose                      # [pitch, roll] the estimate refers to [rad]
uint32 samples                       # samples in the current estimate
float64 excitation                   # rms pose excursion the estimate rests on [rad] (small = unreliable)
bool valid                           # enough excitation and samples for the stated uncertainty
