# The paper's Fig. 9 as a recorded run: hysteresis. The controller renders a stiffness of
# Kpi = 100 N*m/rad with a little damping, Kdi = 1 N*m*s/rad (the paper gives no Kdi; with
# Kdi = 0 and the DOB on, eqs. (14)-(15) are unstable, pole at s = +0.50 +- 19.25j rad/s, and
# the controller refuses the switch; Kdi = 1 alone makes a loop 0.57 N*m wide) while a person
# flexes the output between about +-30 N*m: a hand, a spring-damper (1000 N*m/rad,
# 10 N*m*s/rad) pulling it along a 0.33 rad sinusoid at 0.15 Hz (the paper does not give the
# speed; see ../testbed_calibration.yaml). The torque is the load cell's (external_torque).
# The DOB is switched on after 1.25 cycles, at a turning point of the motion.
experiment:
  name: fig9
  title: "Fig. 9: hysteresis, Kpi = 100 N*m/rad, output flexed by a hand (+-30 N*m, 0.15 Hz)"
  params_file: [../valkyrie_hip.yaml, ../testbed_calibration.yaml]
  duration: 14.0                      # 2.1 cycles
  seed: 9
  controller:
    Kpi: 100.0
    Kdi: 1.0
    dob_enabled: false
  simulator:
    environment.hand_enabled: true
    environment.hand_frequency_hz: 0.15
    environment.hand_amplitude: 0.33  # [rad]: +-30 N*m through Kpi and the hand in series
    environment.hand_stiffness: 1000.0
    environment.hand_damping: 10.0
  events:
    - {at: 0.0, label: "no DOB"}
    - {at: 8.3333, set: {dob_enabled: true}, label: "DOB"}
  report:
    - {metric: loop_width_at_zero_N_m, name: "hysteresis: torque range at zero position",
       without: "no DOB", with: "DOB", paper: {without: 11.0, with: 5.0}}
    - {metric: stiffness_N_m_per_rad, name: "fitted stiffness (ideal 100 N*m/rad)",
       without: "no DOB", with: "DOB", paper: {without: "off 100", with: "closer to 100"}}
    - {metric: peak_felt_torque_N_m, name: "peak load-cell torque", without: "no DOB",
       with: "DOB", paper: {without: 30.0, with: 30.0}}
