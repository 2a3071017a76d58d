# One raw pick-up reading, plant -> estimator: an item of PickupSampleBatch on /pickup/raw.

std_msgs/Header header  # stamp: simulated time (s); frame_id: "spindle"
uint64 step             # lock-step index k
float64 spindle_angle   # spindle angle theta in [0, 2 pi) (rad), counter-clockwise seen from above
uint64 revolution       # number of completed spindle revolutions since the run started
float64 deflection      # measured pick-up deflection (m): radial stylus displacement, positive outwards
bool over_range         # true when the stylus is beyond the pick-up's range; `deflection` is then clipped
