# micropos held-out table: a table of model.yaml's design "built by someone else", for checking that the
# system identification recovers a table it has never seen. It was written from model.yaml, machine.yaml and
# docs/UNCERTAINTY.md alone, WITHOUT reading the identification or excitation code, its tests or its
# benchmarks, and was never tuned against an identification run. The machine.yaml format, SI units throughout.
# Every value that differs from the model (src/micropos_plant/config/model.yaml) gives its ratio to the model
# (xR) and a reason, inside the ranges of docs/UNCERTAINTY.md. It also differs from the default plant
# (machine.yaml), often in the other direction.
#
# The build: a heavier cast lower table with a tightly set gib (x: more mass, more dry friction, thinner oil);
# a lighter 49 mm standard on a freely set upper slide (y: less mass, less dry friction, thicker oil).
# Breakaway (fs r Ra / (Kt Ka)): x 1.62 V, y 0.79 V; both slides break away at 2.0 V (and 2.5 V), but x does
# NOT at the paper's lowest saturation, 1.5 V.

sample_period_s: 0.001          # paper: 1 ms sampling of the DA/AD board (as the model)

# The two stacked tables. x is the lower table (it carries the y stage), y the upper one.
axes:
  x:
    motor:
      resistance_ohm: 76.5                # Ra: model 79.3; x0.965, a winding ~9 K cooler than the datasheet's 22 C
      inductance_h: 1.67e-3               # La, datasheet (as the model)
      torque_constant_nm_per_a: 0.0238    # Kt: model 0.0231; x1.030, a strong motor of the type
      back_emf_constant_v_s_per_rad: 0.0238  # Kv = Kt in SI; model 0.0231, x1.030
      rotor_inertia_kg_m2: 5.6e-8         # datasheet 0.56 g cm^2 (as the model)
      bearing_damping_n_m_s_per_rad: 9.0e-8  # bp (as the model)
    pinion_radius_m: 0.003                # module 0.5, 12 teeth (as the model)
    pinion_inertia_kg_m2: 5.0e-9          # (as the model)
    moving_mass_kg: 3.45                  # model 3.1; x1.113: lower table a 1.6 kg casting + upper stage 1.85 kg
    static_friction_n: 1.65               # fs: model 1.2; x1.375, a tightly set gib (mu_s ~0.049 on 33.8 N);
                                          #     stall force at 2.0 V is 2.04 N, so it breaks away at 1.62 V
    coulomb_friction_n: 1.155             # fc: model 0.96; x1.203; fc/fs = 0.70 (model 0.8)
    viscous_friction_n_s_per_m: 7.0       # b: model 10.0; x0.70, a thinner oil / warmer slide
    amplifier_gain: 9.85                  # Ka: model 9.6; x1.026, the gain trimmer set a little high
    saturation_v: 2.5                     # DA saturation (as the model)
    da_range_v: 2.84                      # the DA board's own range (as the model)
    working_range_m: [0.0, 0.005]         # (as the model)
    end_stops_m: [-0.0001, 0.0051]        # (as the model)
  y:
    motor:
      resistance_ohm: 83.0                # Ra: model 79.3; x1.047, a winding ~12 K warmer
      inductance_h: 1.67e-3               # (as the model)
      torque_constant_nm_per_a: 0.0226    # Kt: model 0.0231; x0.978, a weak motor of the type
      back_emf_constant_v_s_per_rad: 0.0226  # Kv = Kt in SI; model 0.0231, x0.978
      rotor_inertia_kg_m2: 5.6e-8         # (as the model)
      bearing_damping_n_m_s_per_rad: 9.0e-8  # (as the model)
    pinion_radius_m: 0.003                # (as the model)
    pinion_inertia_kg_m2: 5.0e-9          # (as the model)
    moving_mass_kg: 1.75                  # model 2.0; x0.875: upper table 1 kg + a 0.75 kg standard with its fixture
    static_friction_n: 0.68               # fs: model 1.0; x0.68, a freely set gib (mu_s ~0.04 on 17.2 N);
                                          #     stall force at 2.0 V is 1.72 N, so it breaks away at 0.79 V
    coulomb_friction_n: 0.58              # fc: model 0.8; x0.725; fc/fs = 0.853 (model 0.8)
    viscous_friction_n_s_per_m: 14.5      # b: model 10.0; x1.45, a thicker oil film
    amplifier_gain: 9.45                  # Ka: model 9.6; x0.984, 1 % gain resistors
    saturation_v: 2.5                     # (as the model)
    da_range_v: 2.84                      # (as the model)
    working_range_m: [0.0, 0.005]         # (as the model)
    end_stops_m: [-0.0001, 0.0051]        # (as the model)

# Coupling of the stacked stages. The upper stage's inertial reaction loads the lower slide:
# a fraction sin(orthogonality_error) acts along the lower axis, and the lateral part raises the
# lower dovetail's normal load (and so its friction limits) by lateral_friction_factor per newton.
coupling:
  upper_stage_mass_kg: 1.85               # model 2.1; x0.881: y's 1.75 kg and its 0.1 kg drive
  orthogonality_error_rad: -1.5e-4        # model 1.0e-4; x-1.5: -31 arc-seconds, squared the other way
  lateral_friction_factor: 0.055          # model 0.05; x1.10, the tighter lower gib

sensors:
  kind: lvdt                              # lvdt | potentiometer (as the model)
  potentiometer:
    span_m: [-0.0001, 0.0051]             # (as the model)
    adc_bits: 12                          # (as the model)
    noise_m: 0.5e-6                       # (as the model)
    nonlinearity_m: 0.0                   # (as the model)
  lvdt:
    resolution_m: 1.0e-8                  # 0.01 um (as the model)
    noise_m: 5.0e-9                       # 1 sigma (as the model)

spindle:
  speed_rpm: 6.0                          # (as the model)
  radial_error_harmonics: []              # (as the model)
machine_kind: rotating-stylus             # (as the model)

part:
  radius_m: 0.0245                        # model 0.025; x0.98: a 49 mm standard (model +-1 mm range)
  form_harmonics: [[2, 4.0e-8, 1.9], [3, 2.0e-8, 0.4], [4, 1.5e-8, 2.7]]  # another part's form: model
                                          #   [[2, 5e-8, 0.3], [3, 3e-8, 1.1], [5, 1e-8, 2.0]]; tens of nm as there
  offset_m: [0.0, 0.0]                    # (as the model; set per run)
  orientation_rad: 0.0                    # (as the model)

pickup:
  arm_inertia_kg_m2: 2.0e-6               # Ja (as the model)
  arm_damping_n_m_s_per_rad: 1.288e-3     # Ba: model 1.4e-3; x0.92 (f x0.92, damping ratio kept at 0.49)
  arm_stiffness_n_m_per_rad: 0.8464       # ka: model 1.0; x0.8464 = 0.92^2: arm resonance 103.5 Hz (model 112.5 Hz)
  arm_length_m: 0.02                      # L (as the model)
  contact_force_n: 0.01                   # Fa (as the model)
  range_m: 0.0004                         # (as the model)
  resolution_m: 1.0e-9                    # (as the model)
  noise_m: 2.0e-9                         # (as the model)
  gain: 0.991                             # electronics gain: model 1 (key absent there); x0.991, calibration drift
