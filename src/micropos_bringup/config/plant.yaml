# Parameters of plant_node (micropos_plant). Every parameter is declared with a range in the node;
# see docs/ARCHITECTURE.md for the lock-step protocol.
plant:
  ros__parameters:
    mode: lock-step            # lock-step (the plant is the clock) | real-time (1 kHz wall timer)
    plant_file: ""             # the machine it simulates; "" = micropos_plant/config/machine.yaml
    seed: 0                    # seed of every random number in the simulation
    sensor: lvdt               # lvdt | potentiometer
    machine_kind: rotating-stylus
    command_timeout_s: 2.0     # lock-step: wall time to wait for a step's commands, then hold 0 V and report
    clock_period_steps: 10     # /clock every 10 steps (10 ms simulated); feedback goes out every step
    truth_period_steps: 1      # /plant/truth of every step (10: every 10th, for long runs)
    batch_steps: 10            # /pickup/raw and /plant/truth: 10 steps to a message (1..25; 1: a message a step)
    pace_window_steps: 0       # lock-step: wait for the consumers on /plant/progress within N steps (graph.py: 50 with a centring node)
    pace_consumers: ""         # consumers waited for from a run's first step (graph.py: "centring")
    spindle_rpm: 6.0
