# micropos model: what the nodes believe about the table (the controllers, the pick-up estimator and the
# centring design from it; `--model FILE` replaces it). The machine.yaml format, SI units throughout.
# Every value carries its source: the datasheets and the paper, through ../shared/PLANT_PARAMETERS.md (a
# self-consistent set built on the Faulhaber 1524 T 024 SR datasheet). The simulated table is machine.yaml,
# which differs from this as a built table differs from its datasheet (docs/UNCERTAINTY.md).

sample_period_s: 0.001          # paper: 1 ms sampling of the DA/AD board

# The two stacked tables. x is the lower table (it carries the y stage), y the upper one.
axes:
  x:
    motor:
      resistance_ohm: 79.3                # Ra, Faulhaber 1524 T 024 SR datasheet terminal resistance
      inductance_h: 1.67e-3               # La, datasheet
      torque_constant_nm_per_a: 0.0231    # Kt, datasheet
      back_emf_constant_v_s_per_rad: 0.0231  # Kv = Kt in SI (datasheet kE 2.42 mV/rpm agrees)
      rotor_inertia_kg_m2: 5.6e-8         # datasheet 0.56 g cm^2
      bearing_damping_n_m_s_per_rad: 9.0e-8  # bp: motor viscous damping (PLANT_PARAMETERS.md: BM - b r^2)
    pinion_radius_m: 0.003                # module 0.5, 12 teeth (profile shifted): p = 2 pi r = 18.85 mm per turn
    pinion_inertia_kg_m2: 5.0e-9          # steel pinion r 3 mm, 5 mm wide: m r^2/2 (PLANT_PARAMETERS.md: Am - J - m r^2)
    moving_mass_kg: 3.1                   # lower table 1 kg + upper stage (table 1 kg, motor and rack 0.1 kg) + standard 1 kg
    static_friction_n: 1.2                # fs: PTFE-lined lubricated dovetail, mu_s ~0.04 on 30.4 N (typical, not measured);
                                          #     kept below what 1.5 V (the paper's lowest saturation) can break away
    coulomb_friction_n: 0.96              # fc: mu_k ~0.032 (fc/fs = 0.8 as on the upper slide)
    viscous_friction_n_s_per_m: 10.0      # b: oil-film estimate (PLANT_PARAMETERS.md)
    amplifier_gain: 9.6                   # Ka: +-2.5 V DA -> +-24 V motor (PLANT_PARAMETERS.md)
    saturation_v: 2.5                     # DA saturation (paper: 2.5 V, also 2.0 and 1.5 V)
    da_range_v: 2.84                      # the DA board's own range (paper); commands beyond it are clipped
    working_range_m: [0.0, 0.005]         # the 5 mm travel the set-points may use (paper)
    end_stops_m: [-0.0001, 0.0051]        # hard stops 0.1 mm beyond the working range (over-travel margin)
  y:
    motor:
      resistance_ohm: 79.3
      inductance_h: 1.67e-3
      torque_constant_nm_per_a: 0.0231
      back_emf_constant_v_s_per_rad: 0.0231
      rotor_inertia_kg_m2: 5.6e-8
      bearing_damping_n_m_s_per_rad: 9.0e-8
    pinion_radius_m: 0.003
    pinion_inertia_kg_m2: 5.0e-9
    moving_mass_kg: 2.0                   # upper table 1 kg + roundness standard 1 kg (paper), PLANT_PARAMETERS.md's m
    static_friction_n: 1.0                # PLANT_PARAMETERS.md: mu_s ~0.05 on 19.6 N
    coulomb_friction_n: 0.8               # PLANT_PARAMETERS.md: mu_k ~0.04
    viscous_friction_n_s_per_m: 10.0
    amplifier_gain: 9.6
    saturation_v: 2.5
    da_range_v: 2.84
    working_range_m: [0.0, 0.005]
    end_stops_m: [-0.0001, 0.0051]

# Coupling of the stacked stages. The upper stage's inertial reaction loads the lower slide:
# a fraction sin(orthogonality_error) acts along the lower axis, and the lateral part raises the
# lower dovetail's normal load (and so its friction limits) by lateral_friction_factor per newton.
coupling:
  upper_stage_mass_kg: 2.1                # what the lower table carries: upper table, its drive, the standard;
                                          #   its y acceleration reacts on the lower slide (table.py)
  orthogonality_error_rad: 1.0e-4         # 20 arc-seconds, a typical squareness of a small X-Y stage
  lateral_friction_factor: 0.05           # extra friction (N) per N of lateral load: mu ~0.05 as on the slide

sensors:
  kind: lvdt                              # lvdt | potentiometer (the paper's prototype used potentiometers)
  potentiometer:
    span_m: [-0.0001, 0.0051]             # electrical span = end stop to end stop
    adc_bits: 12                          # paper: 12-bit AD board -> 5.2 mm / 4096 = 1.27 um steps
    noise_m: 0.5e-6                       # 1 sigma wiper + ADC noise before quantisation (typical, not measured)
    nonlinearity_m: 0.0                   # amplitude of a sin(pi u) non-linearity over the span (0 = off)
  lvdt:
    resolution_m: 1.0e-8                  # 0.01 um: LVDT / encoder class (paper's conclusion)
    noise_m: 5.0e-9                       # 1 sigma (typical of a digital gauge with 10 nm resolution)

spindle:
  speed_rpm: 6.0                          # Talyrond-class spindles turn 1-10 rpm; 6 rpm = 10 s per revolution
  radial_error_harmonics: []              # [[order, amplitude_m, phase_rad], ...] spindle radial error motion
machine_kind: rotating-stylus             # rotating-stylus (Talyrond 51: table still, pick-up turns) | rotating-table

part:
  radius_m: 0.025                         # a 50 mm diameter roundness standard (hemisphere or flick standard class)
  form_harmonics: [[2, 5.0e-8, 0.3], [3, 3.0e-8, 1.1], [5, 1.0e-8, 2.0]]  # [order, amplitude_m, phase_rad]: tens of nm
  offset_m: [0.0, 0.0]                    # part-centre offset from the table's centring point (m), set per run
  orientation_rad: 0.0                    # orientation of the part on the table

pickup:
  arm_inertia_kg_m2: 2.0e-6               # Ja: light stylus arm (paper eq. 8); chosen so the arm resonance is ~110 Hz
  arm_damping_n_m_s_per_rad: 1.4e-3       # Ba: zeta = Ba / (2 sqrt(ka Ja)) = 0.49, a well-damped gauge arm
  arm_stiffness_n_m_per_rad: 1.0          # ka: pivot spring; sqrt(ka/Ja)/(2 pi) = 112.5 Hz arm resonance
  arm_length_m: 0.02                      # L: stylus arm length
  contact_force_n: 0.01                   # Fa preload: ~1 gf, a usual roundness gauge force; keeps contact up to
                                          #   Fa L^2 / Ja = 2 m/s^2 of stylus acceleration (pickup.py's contact model)
  range_m: 0.0004                         # +-0.4 mm before over-range (flagged)
  resolution_m: 1.0e-9                    # 1 nm digitisation
  noise_m: 2.0e-9                         # 1 sigma electrical noise
