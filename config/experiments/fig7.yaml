# The paper's Fig. 7 as a recorded run: Kpi = 1000 N*m/rad, Kdi = 23.27 N*m*s/rad (critically
# damped), reference held at 0, a 1.8 kg mass dropped on a 0.25 m lever at the output
# (m g L = 4.41 N*m; the paper rounds to 4.5), on the actuator with friction. The simulator
# drops the mass at 0.1 s, lifts it at 1.0 s, drops it again at 1.5 s and lifts it at 2.4 s;
# the DOB is switched on at 1.2 s, while no mass hangs on the lever. The desired (12) and the
# model (14) of the analysis use the plant's JL = 0.15 kg*m^2; the hanging mass adds
# m L^2 = 0.1125 kg*m^2, so the measured transients are slower than both (the paper, too,
# sees slower transients with its dropped mass; the steady state does not depend on it).
experiment:
  name: fig7
  title: "Fig. 7: 4.41 N*m external torque steps (1.8 kg on a 0.25 m lever) with friction"
  params_file: [../valkyrie_hip.yaml, ../testbed_calibration.yaml]
  duration: 2.6
  seed: 7
  controller:
    Kpi: 1000.0
    Kdi: 23.27
    dob_enabled: false
  simulator:
    environment.torque_profile: mass_drop
    environment.drop_mass: 1.8        # [kg]
    environment.drop_arm_length: 0.25 # [m]
    environment.torque_start: 0.1     # [s] first drop
    environment.torque_duration: 0.9  # [s] the mass hangs this long, then is lifted
    environment.torque_period: 1.4    # [s] dropped again this much later
  events:
    - {at: 0.1, label: "no DOB"}
    - {at: 1.0, label: "lifted, no DOB"}
    - {at: 1.2, set: {dob_enabled: true}}
    - {at: 1.5, label: "DOB"}
    - {at: 2.4, label: "lifted, DOB"}
  report:
    - {metric: steady_state_error_rad, name: "steady-state deflection error", without: "no DOB",
       with: "DOB", paper: {without: "large", with: "about 0"}}
    # (Not the 2 % settling time: the band is 0.09 mrad, and where friction lets the output
    # stop inside or outside it moves the time by 100 ms between runs.)
    - {metric: rise_time_to_settled_s, name: "rise time 10-90 % of where it settled",
       without: "no DOB", with: "DOB", paper: {without: "slow", with: "faster"}}
    - {metric: rms_error_vs_desired_rad, name: "RMS error to the desired (12)",
       without: "no DOB", with: "DOB"}
