# The rendered impedance, measured: a torque chirp at the output (a load cell's external torque,
# 0.1 to 50 Hz, 3 N*m), for Kpi = 100 / Kdi = 7.36 and Kpi = 1000 / Kdi = 23.27, each with the
# DOB off, then on. sea_analyze estimates theta_L / tau_ext (H1 = Pxy / Pxx) with its coherence
# per case and compares it with the desired (12) and the model (14): the "fidelity bandwidth"
# is where it stays within 1 dB and 10 degrees of the desired. The paper has no such number.
#
# The chirp repeats every 2.5 s (a 2.4 s linear sweep, then 0.1 s of no torque), four times
# per case. A periodic input has its power at the harmonics of 1 / 2.5 s = 0.4 Hz, and one
# rectangular segment per period estimates them without leakage: the response is measured
# from 0.4 Hz up, in 0.4 Hz steps, averaged over the three complete periods of a case (the
# fourth is cut by the next parameter change). Measuring down to 0.1 Hz would need periods of
# 10 s (2 min of sim time for the four cases, 6-8 min of wall time in lockstep at ~1,000-1,500
# steps/s); a single slower sweep would not do either: a linear sweep spends almost no time
# at its lowest frequencies.
# Parameters change in the 0.1 s gaps, so every sweep runs with one set of gains.
#
# Amplitude: 3 N*m keeps the current below 20 A of the 30 A limit in every case (offline run,
# sea_bringup.offline); sea_analyze reports the saturated ticks per case (0 expected).
# The testbed's friction and torque noise (../testbed_calibration.yaml), but a 20-bit encoder:
# with the calibration's 17-bit encoder (0.048 mrad) at Kpi = 1000, Kdi = 23.27, one count of
# the output angle through the two filtered derivatives (Kdi, then Kdt; 250 Hz) asks for about
# 40 A, and the current saturates in about 1 % of the ticks even at rest, which is no linear
# loop to measure.
experiment:
  name: chirp
  title: "Rendered impedance: theta_L / tau_ext from a 0.1-50 Hz torque chirp, DOB off and on"
  params_file: [../valkyrie_hip.yaml, ../testbed_calibration.yaml]
  duration: 40.0                      # [s] 4 cases x 4 sweeps x 2.5 s
  seed: 10
  controller:
    Kpi: 100.0
    Kdi: 7.36
    dob_enabled: false
  simulator:
    nonideal.encoder_resolution: 6.0e-06  # [rad] 2 pi / 2^20
    environment.torque_profile: chirp
    environment.torque_amplitude: 3.0     # [N*m]
    environment.chirp_start_hz: 0.1
    environment.chirp_end_hz: 50.0
    environment.chirp_duration: 2.4       # [s]
    environment.torque_start: 0.1         # [s]
    environment.torque_duration: 2.4      # [s]
    environment.torque_period: 2.5        # [s] the sweep restarts every 2.5 s
  events:
    - {at: 0.0, label: "Kpi 100, no DOB"}
    - {at: 10.0, set: {dob_enabled: true}, label: "Kpi 100, DOB"}
    # One parameter at a time: DOB off first, so that every intermediate set is stable.
    - {at: 20.0, set: {dob_enabled: false, Kdi: 23.27, Kpi: 1000.0}, label: "Kpi 1000, no DOB"}
    - {at: 30.0, set: {dob_enabled: true}, label: "Kpi 1000, DOB"}
  report:
    - {metric: fidelity_bandwidth_hz, name: "fidelity bandwidth (1 dB, 10 deg), Kpi = 100",
       without: "Kpi 100, no DOB", with: "Kpi 100, DOB"}
    - {metric: fidelity_bandwidth_hz, name: "fidelity bandwidth (1 dB, 10 deg), Kpi = 1000",
       without: "Kpi 1000, no DOB", with: "Kpi 1000, DOB"}
    - {metric: max_error_to_model_db, name: "largest error to the model (14), Kpi = 100",
       without: "Kpi 100, no DOB", with: "Kpi 100, DOB"}
    - {metric: max_error_to_model_db, name: "largest error to the model (14), Kpi = 1000",
       without: "Kpi 1000, no DOB", with: "Kpi 1000, DOB"}
