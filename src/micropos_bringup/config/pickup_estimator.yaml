# Parameters of pickup_estimator_node (micropos_pickup).
pickup_estimator:
  ros__parameters:
    preset: realistic          # realistic (Q, R from the plant's noise) | paper (Qk = 0.005 I, Rk = 0.003 mm^2)
    model_file: ""             # the model it designs from; "" = micropos_plant/config/model.yaml
