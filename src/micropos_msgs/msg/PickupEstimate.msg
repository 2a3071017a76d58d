# Kalman estimate of the pick-up deflection, estimator -> centring: an item of PickupEstimateBatch on
# /pickup/estimate.
# State vector s = [deflection (m), rate (m/s)].

std_msgs/Header header    # stamp: stamp of the raw sample used (s); frame_id: "spindle"
uint64 step               # lock-step index of the raw sample
float64 spindle_angle     # spindle angle of the raw sample (rad)
uint64 revolution         # completed revolutions, copied from the raw sample
float64 deflection        # filtered deflection s[0] (m)
float64 rate              # filtered deflection rate s[1] (m/s)
float64[4] covariance     # posterior covariance P, row-major 2x2: [m^2, m^2/s, m^2/s, m^2/s^2]
float64 innovation        # measurement residual y - H s_prior (m); 0 when the sample was skipped
float64 innovation_variance  # S = H P_prior H^T + R (m^2)
bool valid                # false when the raw sample was skipped (over range, NaN, out of order): predict only
bool over_range           # copied from the raw sample: the stylus was beyond the pick-up range
