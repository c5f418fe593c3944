# The Valkyrie hip SEA of Mehling, Holley, O'Malley, Table I, with the Fig. 5 impedance gains.
# ROS 2 parameter file: the same file feeds
#   ros2 run sea_control_node sea_control_node --ros-args --params-file config/valkyrie_hip.yaml
#   ros2 run sea_plant_sim_node sea_plant_sim_node --ros-args --params-file config/valkyrie_hip.yaml
# and sea_core.params.load_parameter_file(). Units are SI (REP 103); see the README's table.
sea_control_node:
  ros__parameters:
    Kpi: 100.0                   # impedance stiffness, eq. (11) [N*m/rad]
    Kdi: 7.36                    # impedance damping, eq. (11) [N*m*s/rad]
    Kpt: 1.0                     # torque-loop P gain, eq. (8) [A/(N*m)]
    Kdt: 0.0143                  # torque-loop D gain, eq. (8) [A*s/(N*m)]
    wq: 188.5                    # DOB Q(s) cutoff, eq. (10) [rad/s]
    dob_enabled: true
    derivative_cutoff_hz: 250.0  # derivative filters of I(s) and T(s) [Hz]
    current_limit: 30.0          # [A]
    control_rate_hz: 5000.0      # [Hz]
    nominal:                     # plant model inverted by the DOB, eq. (9)
      Jm: 0.00013                # [kg*m^2]
      bm: 0.0076                 # [N*m*s/rad]
      JL: 0.15                   # [kg*m^2]
      bL: 0.0                    # [N*m*s/rad]
      k: 3700.0                  # [N*m/rad]
      kt: 0.05                   # [N*m/A]
      N: 120.0                   # [-]
sea_plant_sim_node:
  ros__parameters:
    plant:                       # the simulated actuator, eqs. (1)-(2)
      Jm: 0.00013
      bm: 0.0076
      JL: 0.15
      bL: 0.0
      k: 3700.0
      kt: 0.05
      N: 120.0
