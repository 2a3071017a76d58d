# Consecutive raw pick-up samples, plant -> estimator (/pickup/raw): one message per `batch_steps` steps
# (the plant's parameter) instead of one per step, since a message costs its fixed ~70 us of CPU whatever it
# holds (docs/TRANSPORT.md). The samples are in step order, with no gap but where the plant skips none.

std_msgs/Header header   # stamp: simulated time of the newest sample (s); frame_id: "spindle"
uint64 step              # lock-step index of the newest sample (= samples[-1].step)
PickupSample[] samples   # 1 to batch_steps samples, oldest first
