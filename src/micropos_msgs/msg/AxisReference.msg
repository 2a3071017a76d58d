# Set-point for one table axis, centring node (or a user) -> controller (/table/<axis>/reference).
# A NaN, infinite or out-of-travel set-point is rejected by the controller and the previous kept.

std_msgs/Header header  # stamp: time the set-point was issued; frame_id: axis name
float64 position        # set-point: table position (m) in the axis sensor's frame, within the travel
uint64 apply_at_step    # the plant step from whose feedback on the set-point holds; 0 = at once. A controller that
                        # has answered that step already applies it at once and says so on /diagnostics. The
                        # centring sets it 0.1 s after its revolution: a lock-step run moves at the same step
                        # whatever the machine's load
