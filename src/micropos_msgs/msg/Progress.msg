# How far one consumer of the plant's streams has got, consumer -> plant (/plant/progress).
# A lock-step plant with pace_window_steps N > 0 publishes step k only once every consumer it has heard from
# has reported step k - N or later (a consumer silent for the plant's command_timeout_s is dropped until it
# reports again), so no consumer falls more than about N steps behind.

uint64 WITHDRAW = 18446744073709551615   # step: this consumer stops being waited for (it is done)
# step: every input subscription of this consumer has matched a publisher on its own side, so it will receive
# the samples a run publishes from now on; repeated until it takes its first sample. A plant waits for it from
# each consumer it paces before a run's first step: its own writers having matched a reader does not mean the
# reader has matched them, and a reader that learns of a writer late loses what came before.
uint64 READY = 18446744073709551614

std_msgs/Header header  # stamp: when the consumer reported, by its own clock (simulated time in lock-step)
string consumer      # who reports (its node name); the plant keeps the newest step of each
uint64 step          # the newest plant step whose samples this consumer has taken in
