# The simulation's true state after step `step`, plant -> tests and recorder: an item of PlantTruthBatch on
# /plant/truth.
# Axis state vectors are [pinion angle gamma (rad), angular velocity (rad/s), armature current (A)].

std_msgs/Header header          # stamp: simulated time t_k (s); frame_id: "table"
uint64 step                     # lock-step index k of this state (the state at t_k = k T)
float64[3] x_state              # true state of the x axis (lower table)
float64[3] y_state              # true state of the y axis (upper table)
float64 x_position              # true x table position r * gamma (m)
float64 y_position              # true y table position (m)
bool x_stuck                    # x slide in static friction (stuck) at t_k
bool y_stuck                    # y slide in static friction at t_k
bool x_at_stop                  # x table against an end stop
bool y_at_stop                  # y table against an end stop
float64 x_voltage               # DA voltage applied to x during the step ending at t_k (V), after clipping
float64 y_voltage               # DA voltage applied to y (V)
float64 part_offset_x           # true part-centre offset from the spindle axis, x (m), spindle frame
float64 part_offset_y           # true part-centre offset from the spindle axis, y (m), spindle frame
float64 part_orientation        # orientation of the part on the table (rad)
float64 spindle_angle           # spindle angle theta (rad) in [0, 2 pi)
float64 pickup_deflection       # true pick-up stylus deflection, before sensor noise and quantisation (m)
float64 surface_radius          # true radial distance spindle axis -> part surface under the stylus (m)
