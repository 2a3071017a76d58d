# Parameters of recorder_node (micropos_bag).
recorder:
  ros__parameters:
    bag_dir: ""                # "" = do not record; the runner sets it per run
    compression: zstd          # zstd | lz4 | none
