# The paper's Fig. 5 as a recorded run: a 0.05 rad reference step with Kpi = 100 N*m/rad,
# Kdi = 7.36 N*m*s/rad on the ideal plant, three times in one lockstep run: without the DOB,
# with it (switched on through the parameter service), and without it at Kpt = 5 A/(N*m)
# (Kdt raised to 0.0355 A*s/(N*m) to keep the torque loop's damping ratio, 0.969).
# The paper's simulation is linear, so the current limit is lifted (see the README), and it
# has no derivative filters: the run's are at 500 Hz, a tenth of the control rate, closer to
# the filter-free equations than the 250 Hz default (rise times at 250 Hz: 420.0, 40.2 and
# 77.8 ms; filter-free model: 421.0, 41.6, 79.6 ms). Higher, the Kpt = 5 step's derivative
# kick exceeds even the lifted current limit.
experiment:
  name: fig5
  title: "Fig. 5: 0.05 rad reference steps on the ideal plant"
  params_file: ../valkyrie_hip.yaml   # relative to this file
  duration: 4.5                       # [s] sim time
  seed: 1
  controller:                         # -p overrides at start
    Kpi: 100.0
    Kdi: 7.36
    dob_enabled: false
    current_limit: 100000.0
    derivative_cutoff_hz: 500.0
  simulator: {}
  events:                             # in sim time [s]
    - {at: 0.1, reference: 0.05, label: "no DOB"}
    - {at: 1.3, set: {dob_enabled: true}}
    - {at: 1.6, reference: 0.0, label: "DOB"}
    - {at: 2.8, set: {dob_enabled: false, Kpt: 5.0, Kdt: 0.0355}}
    - {at: 3.1, reference: 0.05, label: "no DOB, Kpt = 5"}
  report:                             # the study's table: segments compared, by label
    - {metric: desired_rise_time_s, name: "desired (13): rise time 10-90 %", without: "no DOB",
       paper: {without: 0.029}}
    - {metric: rise_time_s, name: "rise time 10-90 %", without: "no DOB", with: "DOB",
       paper: {without: 0.420, with: 0.042}}
    - {metric: rise_time_s, name: "rise time 10-90 %, Kpt = 5", without: "no DOB, Kpt = 5",
       paper: {without: 0.080}}
