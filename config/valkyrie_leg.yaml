# One Valkyrie leg: six SEAs in one controller and one simulator. ROS 2 parameter file:
#   ros2 run sea_control_node sea_control_node --ros-args --params-file config/valkyrie_leg.yaml
#   ros2 run sea_plant_sim_node sea_plant_sim_node --ros-args --params-file config/valkyrie_leg.yaml
# and sea_core.params.load_parameter_file(). SI units; per-joint rows are <joint>.<name>.
#
# MEASURED vs ASSUMED. Only one plant is published: Table I of Mehling, Holley, O'Malley ("the
# Valkyrie hip SEA", single-axis testbed of Fig. 2, 5 kHz). It is hip_pitch below, value for value
# (which hip axis the paper's actuator is, it does not say: hip_pitch is an assumption). Every
# other plant value is an ASSUMPTION, marked "assumed" with its reason: plausible, not measured.
# Sources looked for: Paine et al., "Actuator control for the NASA-JSC Valkyrie humanoid robot:
# a decoupled dynamics approach ...", J. Field Robotics 32(3), 2015 (ref. [18] of the paper: one
# DOB torque controller per SEA, decentralized, which is what this file sets up) and Radford et
# al., "Valkyrie: NASA's first bipedal humanoid robot", J. Field Robotics 32(3), 2015 (a 44 DOF
# SEA robot; 1.9 m and 125 kg per IEEE Spectrum, "NASA JSC unveils Valkyrie DRC robot", 2013).
# Per-joint spring rates, gears, motors or inertias of the leg were not found in the text
# available here, so none is quoted from them: the segment masses below are guesses for a
# 125 kg robot.
#
# Modelling simplifications (assumed): each joint is an independent rotary SEA with a constant
# load inertia JL (a real leg couples its joints and JL changes with the pose; JL here is the
# segment outboard of the joint, swinging, no gravity). Valkyrie's ankle is, to our knowledge,
# driven by two linear SEAs through a parallel linkage (unverified here); ankle_pitch/ankle_roll
# are that pair as two equivalent rotary SEAs (N = screw lead x linkage lever), coupling ignored.
#
# Gains (derived, not measured): the torque loop keeps Table I's loop gain N*kt*Kpt = 6 and its
# damping ratio 0.97 of the fixed-output loop (eq. 9: N^2 Jm s^2 + (N^2 bm + N kt k Kdt) s +
# k (1 + N kt Kpt)); the impedance damping keeps Fig. 5's ratio Kdi = 1.9 sqrt(Kpi JL) (0.95 of
# critical, eq. 12). wq, derivative_cutoff_hz, current_limit and dob_enabled are Table I / the
# paper's for every joint (the defaults). Every joint's set is stable, DOB on and off, in the
# continuous model (14)-(15) and at 5 kHz (test/test_valkyrie_leg.py checks it).
sea_control_node:
  ros__parameters:
    joints: [hip_yaw, hip_roll, hip_pitch, knee, ankle_pitch, ankle_roll]
    control_rate_hz: 5000.0      # common to all joints; the paper's 5 kHz [Hz]
    hip_yaw:
      Kpi: 150.0                 # assumed: a moderate yaw stiffness [N*m/rad]
      Kdi: 8.06                  # 1.9 sqrt(Kpi JL) [N*m*s/rad]
      Kpt: 1.5                   # 6/(N kt) [A/(N*m)]
      Kdt: 0.018                 # damping ratio 0.97 of eq. (9) [A*s/(N*m)]
      wq: 188.5                  # Table I [rad/s]
      nominal:                   # = sea_plant_sim_node hip_yaw.plant (a perfect model)
        Jm: 8.0e-5
        bm: 0.005
        JL: 0.12
        bL: 0.0
        k: 2500.0
        kt: 0.04
        N: 100.0
    hip_roll:
      Kpi: 300.0                 # assumed: stiffer than hip_pitch's Fig. 5 value, carries the leg
      Kdi: 46.54
      Kpt: 1.0                   # Table I (same actuator as hip_pitch)
      Kdt: 0.0143                # Table I (the 0.97 rule gives it again)
      wq: 188.5
      nominal:
        Jm: 0.00013
        bm: 0.0076
        JL: 2.0
        bL: 0.0
        k: 3700.0
        kt: 0.05
        N: 120.0
    hip_pitch:                   # Table I, Fig. 5 gains: as config/valkyrie_hip.yaml
      Kpi: 100.0
      Kdi: 7.36
      Kpt: 1.0
      Kdt: 0.0143
      wq: 188.5
      nominal:
        Jm: 0.00013
        bm: 0.0076
        JL: 0.15
        bL: 0.0
        k: 3700.0
        kt: 0.05
        N: 120.0
    knee:
      Kpi: 300.0                 # assumed
      Kdi: 25.49
      Kpt: 0.75
      Kdt: 0.0117
      wq: 188.5
      nominal:
        Jm: 0.00013
        bm: 0.0076
        JL: 0.6
        bL: 0.0
        k: 5000.0
        kt: 0.05
        N: 160.0
    ankle_pitch:
      Kpi: 100.0                 # assumed
      Kdi: 3.29
      Kpt: 0.857
      Kdt: 0.0132
      wq: 188.5
      nominal:
        Jm: 5.0e-5
        bm: 0.003
        JL: 0.03
        bL: 0.0
        k: 3000.0
        kt: 0.035
        N: 200.0
    ankle_roll:
      Kpi: 80.0                  # assumed
      Kdi: 2.08
      Kpt: 0.857
      Kdt: 0.0146
      wq: 188.5
      nominal:
        Jm: 5.0e-5
        bm: 0.003
        JL: 0.015
        bL: 0.0
        k: 2000.0
        kt: 0.035
        N: 200.0
sea_plant_sim_node:
  ros__parameters:
    joints: [hip_yaw, hip_roll, hip_pitch, knee, ankle_pitch, ankle_roll]
    hip_yaw:
      plant:                     # eqs. (1)-(2); ALL ASSUMED: a smaller actuator than the hip's
        Jm: 8.0e-5               # assumed: smaller motor, yaw needs less torque [kg*m^2]
        bm: 0.005                # assumed: scaled with the motor [N*m*s/rad]
        JL: 0.12                 # assumed: leg about its long axis, slender segments [kg*m^2]
        bL: 0.0                  # as Table I [N*m*s/rad]
        k: 2500.0                # assumed: softer spring for the lower torque range [N*m/rad]
        kt: 0.04                 # assumed: smaller motor [N*m/A]
        N: 100.0                 # assumed: N kt = 4 N*m/A, 120 N*m at 30 A [-]
    hip_roll:
      plant:                     # assumed: the same actuator as hip_pitch (Table I), except JL
        Jm: 0.00013
        bm: 0.0076
        JL: 2.0                  # assumed: the whole leg, ~17 kg at ~0.35 m gyration [kg*m^2]
        bL: 0.0
        k: 3700.0
        kt: 0.05
        N: 120.0
    hip_pitch:
      plant:                     # Table I, every value (JL = 0.15 is the testbed's lever arm)
        Jm: 0.00013
        bm: 0.0076
        JL: 0.15
        bL: 0.0
        k: 3700.0
        kt: 0.05
        N: 120.0
    knee:
      plant:                     # assumed: the hip's motor, more reduction and a stiffer spring
        Jm: 0.00013              # as Table I
        bm: 0.0076               # as Table I
        JL: 0.6                  # assumed: shank and foot, about 8 kg, below the knee [kg*m^2]
        bL: 0.0
        k: 5000.0                # assumed: stiffer for the knee's larger stance torques [N*m/rad]
        kt: 0.05                 # as Table I
        N: 160.0                 # assumed: N kt = 8 N*m/A, 240 N*m at 30 A [-]
    ankle_pitch:
      plant:                     # assumed: the linear pair as one equivalent rotary SEA
        Jm: 5.0e-5               # assumed: smaller motors [kg*m^2]
        bm: 0.003                # assumed: scaled with the motor [N*m*s/rad]
        JL: 0.03                 # assumed: the foot, about 2 kg, about the ankle [kg*m^2]
        bL: 0.0
        k: 3000.0                # assumed: the two springs in common mode [N*m/rad]
        kt: 0.035                # assumed [N*m/A]
        N: 200.0                 # assumed: screw and lever, N kt = 7 N*m/A, 210 N*m at 30 A [-]
    ankle_roll:
      plant:                     # assumed: as ankle_pitch, the springs in differential mode
        Jm: 5.0e-5
        bm: 0.003
        JL: 0.015                # assumed: the foot is narrower than long [kg*m^2]
        bL: 0.0
        k: 2000.0                # assumed: a shorter lever about the roll axis [N*m/rad]
        kt: 0.035
        N: 200.0
