# micropos default plant: the X-Y table, spindle, part and pick-up the simulation runs (SI units throughout).
# It is the table of model.yaml as built: where a value differs from the model's (the datasheets and the
# paper, ../shared/PLANT_PARAMETERS.md), the comment says by how much and why, inside the uncertainty ranges
# of docs/UNCERTAINTY.md. No node reads this file but the plant; `--plant FILE` replaces it.

sample_period_s: 0.001          # paper: 1 ms sampling of the DA/AD board

# The two stacked tables. x is the lower table (it carries the y stage), y the upper one.
axes:
  x:
    motor:
      resistance_ohm: 84.0                # Ra: model 79.3 (datasheet, 22 C); +5.9 %: the winding 15 K warmer (Cu +0.39 %/K)
      inductance_h: 1.67e-3               # La, datasheet
      torque_constant_nm_per_a: 0.0226    # Kt: model 0.0231; -2.2 %, inside the datasheet's tolerance
      back_emf_constant_v_s_per_rad: 0.0226  # Kv = Kt in SI
      rotor_inertia_kg_m2: 5.6e-8         # datasheet 0.56 g cm^2
      bearing_damping_n_m_s_per_rad: 9.0e-8  # bp: motor viscous damping (PLANT_PARAMETERS.md: BM - b r^2)
    pinion_radius_m: 0.003                # module 0.5, 12 teeth (profile shifted): p = 2 pi r = 18.85 mm per turn
    pinion_inertia_kg_m2: 5.0e-9          # steel pinion r 3 mm, 5 mm wide: m r^2/2 (PLANT_PARAMETERS.md: Am - J - m r^2)
    moving_mass_kg: 3.25                  # model 3.1; +4.8 %: the standard's fixture and screws, not in the mass budget
    static_friction_n: 1.05               # fs: model 1.2; x0.88, a gib set a little looser than assumed
                                          #     (1.5 V, the paper's lowest saturation, still breaks it away: 1.27 N)
    coulomb_friction_n: 0.80              # fc: model 0.96; fc/fs 0.76
    viscous_friction_n_s_per_m: 12.5      # b: model 10.0; x1.25, the oil film of a cooler room
    amplifier_gain: 9.4                   # Ka: model 9.6; -2.1 %, the amplifier's gain resistors (1 % parts)
    saturation_v: 2.5                     # DA saturation (paper: 2.5 V, also 2.0 and 1.5 V)
    da_range_v: 2.84                      # the DA board's own range (paper); commands beyond it are clipped
    working_range_m: [0.0, 0.005]         # the 5 mm travel the set-points may use (paper)
    end_stops_m: [-0.0001, 0.0051]        # hard stops 0.1 mm beyond the working range (over-travel margin)
  y:
    motor:
      resistance_ohm: 82.5                # model 79.3; +4.0 %, a warm winding
      inductance_h: 1.67e-3
      torque_constant_nm_per_a: 0.0235    # model 0.0231; +1.7 %, another motor of the same type
      back_emf_constant_v_s_per_rad: 0.0235
      rotor_inertia_kg_m2: 5.6e-8
      bearing_damping_n_m_s_per_rad: 9.0e-8
    pinion_radius_m: 0.003
    pinion_inertia_kg_m2: 5.0e-9
    moving_mass_kg: 2.06                  # model 2.0; +3 %, the standard's fixture
    static_friction_n: 1.15               # model 1.0; x1.15, a tighter gib (1.5 V still breaks it away: 1.39 N)
    coulomb_friction_n: 0.92              # model 0.8; fc/fs 0.8
    viscous_friction_n_s_per_m: 8.0       # model 10.0; x0.8
    amplifier_gain: 9.75                  # model 9.6; +1.6 %
    saturation_v: 2.5
    da_range_v: 2.84
    working_range_m: [0.0, 0.005]
    end_stops_m: [-0.0001, 0.0051]

# Coupling of the stacked stages. The upper stage's inertial reaction loads the lower slide:
# a fraction sin(orthogonality_error) acts along the lower axis, and the lateral part raises the
# lower dovetail's normal load (and so its friction limits) by lateral_friction_factor per newton.
coupling:
  upper_stage_mass_kg: 2.16               # model 2.1: the upper table's 2.06 kg and its drive;
                                          #   its y acceleration reacts on the lower slide (table.py)
  orthogonality_error_rad: 2.2e-4         # model 1.0e-4 (20"); 45", as assembled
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
  radius_m: 0.0252                        # model 0.025 (the nominal 50 mm standard); this one is 50.4 mm
  form_harmonics: [[2, 5.0e-8, 0.3], [3, 3.0e-8, 1.1], [5, 1.0e-8, 2.0]]  # [order, amplitude_m, phase_rad]: tens of nm
  offset_m: [0.0, 0.0]                    # part-centre offset from the table's centring point (m), set per run
  orientation_rad: 0.0                    # orientation of the part on the table

pickup:
  arm_inertia_kg_m2: 2.0e-6               # Ja: light stylus arm (paper eq. 8); chosen so the arm resonance is ~110 Hz
  arm_damping_n_m_s_per_rad: 1.4e-3       # Ba: zeta = Ba / (2 sqrt(ka Ja)) = 0.49, a well-damped gauge arm
  arm_stiffness_n_m_per_rad: 1.1          # ka: model 1.0 (112.5 Hz); +10 %: the arm resonates at 118 Hz
  arm_length_m: 0.02                      # L: stylus arm length
  contact_force_n: 0.01                   # Fa preload: ~1 gf, a usual roundness gauge force; keeps contact up to
                                          #   Fa L^2 / Ja = 2 m/s^2 of stylus acceleration (pickup.py's contact model)
  range_m: 0.0004                         # +-0.4 mm before over-range (flagged)
  resolution_m: 1.0e-9                    # 1 nm digitisation
  noise_m: 2.0e-9                         # 1 sigma electrical noise
  gain: 1.012                             # electronics gain: model 1 (optional key); +1.2 %, a calibration 6 months old
