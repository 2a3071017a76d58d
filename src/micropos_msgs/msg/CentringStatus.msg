# Progress of the automatic centring, centring node -> anyone (/centring/status).

uint8 STATE_IDLE = 0        # waiting for a start request
uint8 STATE_MEASURING = 1   # collecting one revolution of the estimated deflection
uint8 STATE_MOVING = 2      # set-points sent, waiting for the table to settle
uint8 STATE_CENTRED = 3     # eccentricity inside the tolerance: done
uint8 STATE_FAILED = 4      # cycle limit reached, part not round enough, or set-point refused
uint8 STATE_PAUSED = 5      # estimator silent: waiting for it to come back
uint8 STATE_COARSE = 6      # pick-up over range: taking a coarse step

std_msgs/Header header          # stamp: simulated time (s)
# where in the plant's streams the centring stood when it said this: the number of steps whose inputs it had
# taken in (estimates, controller states), i.e. the newest input's step + 1, 0 before any (a replay starts its
# centring where the recorded one started)
uint64 steps_taken
uint32 cycle                    # measure-move cycle number, 1 for the first measurement
uint8 state                     # STATE_*
float64 eccentricity_x          # measured part-centre offset from the spindle axis, x (m), spindle frame
float64 eccentricity_y          # measured part-centre offset, y (m), spindle frame
float64 eccentricity            # hypot(eccentricity_x, eccentricity_y) (m)
float64 tolerance               # eccentricity below which the part counts as centred (m)
float64 fit_residual_rms        # RMS of the fit residual over the revolution (m): form error plus noise
float64 mean_radius             # fitted mean deflection over the revolution (m)
float64 set_point_x             # last table set-point sent, x (m)
float64 set_point_y             # last table set-point sent, y (m)
# largest gap seen this run between the plant's step (controller states) and the newest estimate (steps);
# bounded by the plant's centring_window_steps
uint32 max_estimator_lag_steps
string message                  # human-readable account of this cycle
