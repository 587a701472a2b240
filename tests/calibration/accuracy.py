"""Issue #11's accuracy statement on a truth report (vsm_bringup.calibrate.truth_check.truth_report),
shared by the direct and the ROS calibration tests."""
from vsm_bringup.calibrate import truth_check

Z_MAX = 4.0        # |error| / std of every parameter (45 of them: 3 sigma is passed by chance in ~12 % of rigs)
K_RTOL = 0.03      # K at held-out configurations, and the demo's realised against commanded K (rms)


def check_truth_report(rep: dict) -> None:
    """Held-out leg forces within 2 % + 1 N and K within 3 %, far better than the nominal file;
    parameters within Z_MAX std; the gait stance's realised K within 3 % rms of the commanded."""
    held = rep["held_out"]
    assert held["forces_within_2pct_plus_1N"], held["calibrated"]
    assert held["calibrated"]["force_excess_max"] <= 1.0
    assert held["k_within_3pct"] and held["calibrated"]["k_relative_error_max"] <= K_RTOL, held["calibrated"]
    assert held["nominal"]["force_error_max_N"] > 10 * held["calibrated"]["force_error_max_N"]
    assert rep["parameter_error_over_std_max"] <= Z_MAX
    gait = rep["gait"]["calibrated"]
    assert "error" not in gait, gait
    for phase in truth_check.GAIT_PHASES:
        assert max(gait[phase]) <= K_RTOL, (phase, gait[phase])
