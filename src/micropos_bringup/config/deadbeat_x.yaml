# Parameters of deadbeat_node (micropos_control) for the x axis.
deadbeat_x:
  ros__parameters:
    axis: "x"
    law: deadbeat              # deadbeat (default: braking surface) | deadbeat_lp (LP reference) | classic (the paper's) | pid | ptos
    saturation_v: 2.5          # DA saturation (V): 2.5, 2.0 or 1.5 in the paper
    sample_period_s: 0.001
    model_file: ""             # the model it designs from; "" = micropos_plant/config/model.yaml
    friction_compensation: true
    watchdog_periods: 50       # feedback older than 50 periods (50 ms) = stale: 0 V and a fault
    state_period_steps: 10     # controller_state every 10 steps while holding (and on every change); every step while moving
