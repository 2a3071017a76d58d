# Parameters of live_node (micropos_live): the graph served to Foxglove over its WebSocket protocol.
live:
  ros__parameters:
    host: 127.0.0.1            # this host only; 0.0.0.0 serves every interface (--live-host)
    port: 8765                 # Foxglove's default; 0 = any free port (--live PORT)
    port_file: ""              # the runner sets it per run: the port actually bound is written there
    queue_depth: 1000          # keep-last depth of each served subscription
    max_rate_hz: 50.0          # sampled: the latest message of each channel 50 times a second; 0 = every message
    client_backlog: 4096       # messages queued per client before the oldest are dropped
