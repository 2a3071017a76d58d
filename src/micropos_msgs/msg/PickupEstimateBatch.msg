# Kalman estimates of the pick-up deflection, estimator -> centring (/pickup/estimate): one message per raw
# batch, one estimate per raw sample filtered (an out-of-order sample gets none), in step order.

std_msgs/Header header       # stamp: stamp of the newest raw sample used (s); frame_id: "spindle"
uint64 step                  # lock-step index of the newest estimate (= estimates[-1].step)
PickupEstimate[] estimates   # oldest first
