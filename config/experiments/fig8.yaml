# The paper's Fig. 8 as a recorded run: transparency. The controller renders zero impedance
# (Kpi = Kdi = 0) while a person moves the output at 0.6 Hz: a hand, a spring-damper
# (1000 N*m/rad, 10 N*m*s/rad) pulling the output along a sinusoid. The torque the person
# feels is what a load cell between hand and output reads (external_torque). The hand's
# amplitude is not in the paper: it is calibrated so that the run WITHOUT the DOB feels the
# paper's 4.8 N*m peak (see ../testbed_calibration.yaml). The DOB is switched on after
# 1.25 cycles, at a turning point of the motion.
experiment:
  name: fig8
  title: "Fig. 8: transparency, Kpi = Kdi = 0, output moved by a hand at 0.6 Hz"
  params_file: [../valkyrie_hip.yaml, ../testbed_calibration.yaml]
  duration: 4.1666                    # [s] 2.5 cycles
  seed: 8
  controller:
    Kpi: 0.0
    Kdi: 0.0
    dob_enabled: false
  simulator:
    environment.hand_enabled: true
    environment.hand_frequency_hz: 0.6
    environment.hand_amplitude: 0.0659  # [rad] calibrated: tools/calibrate_testbed.py
    environment.hand_stiffness: 1000.0
    environment.hand_damping: 10.0
  events:
    - {at: 0.0, label: "no DOB"}
    - {at: 2.0833, set: {dob_enabled: true}, label: "DOB"}
  report:
    - {metric: peak_felt_torque_N_m, name: "peak torque felt at the output", without: "no DOB",
       with: "DOB", paper: {without: 4.8, with: 1.0}}
    - {metric: rms_felt_torque_N_m, name: "RMS torque felt at the output", without: "no DOB",
       with: "DOB"}
