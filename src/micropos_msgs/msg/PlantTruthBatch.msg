# The simulation's true states, plant -> tests and recorder (/plant/truth): the states of the steps published
# (every `truth_period_steps`-th and the run's last) since the previous batch, sent with the pick-up batch.

std_msgs/Header header   # stamp: simulated time of the newest state (s); frame_id: "table"
uint64 step              # lock-step index of the newest state (= states[-1].step)
PlantTruth[] states      # oldest first
