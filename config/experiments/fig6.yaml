# The paper's Fig. 6 as a recorded run: a 0.05 rad reference step with Kpi = 100 N*m/rad,
# Kdi = 7.36 N*m*s/rad on the actuator with friction (config/testbed_calibration.yaml),
# torque gains of Table I, first without the DOB, then with it (switched on through the
# parameter service while the output rests). Between the two the reference returns to 0.
experiment:
  name: fig6
  title: "Fig. 6: 0.05 rad reference steps with friction"
  params_file: [../valkyrie_hip.yaml, ../testbed_calibration.yaml]   # later ones override
  duration: 4.0                       # [s] sim time
  seed: 6
  controller:
    Kpi: 100.0
    Kdi: 7.36
    dob_enabled: false
  simulator: {}
  events:
    - {at: 0.1, reference: 0.05, label: "no DOB"}
    - {at: 1.3, reference: 0.0, label: "no DOB, back to 0"}
    - {at: 2.5, set: {dob_enabled: true}}
    - {at: 2.8, reference: 0.05, label: "DOB"}
  report:
    - {metric: rise_time_s, name: "rise time 10-90 % of the step", without: "no DOB",
       with: "DOB", paper: {without: "slow", with: "faster"}}
    - {metric: rise_time_to_settled_s, name: "rise time 10-90 % of where it settled",
       without: "no DOB", with: "DOB", paper: {without: "slow", with: "faster"}}
    - {metric: steady_state_error_rad, name: "steady-state error", without: "no DOB",
       with: "DOB", paper: {without: "large", with: "about 0"}}
    - {metric: rms_error_vs_desired_rad, name: "RMS error to the desired (13)",
       without: "no DOB", with: "DOB", paper: {without: "large", with: "small"}}
