# The testbed's non-idealities, calibrated once on the paper's numbers WITHOUT the DOB.
#
# The paper gives no friction, sensor or human data; its experiments (Figs. 6-9) show what
# they do. This file adds them to the simulated actuator for config/experiments/fig6-9.yaml
# (after config/valkyrie_hip.yaml: a later --params-file overrides an earlier one).
#
# How it was found (re-run: make calibrate, i.e. tools/calibrate_testbed.py; it plays the
# experiment files offline through sea_core, ~60x faster than the ROS lockstep runs, and
# prints the values and what they give):
#   1. motor_coulomb: the motor-side Coulomb friction, solved (scipy brentq) so that Fig. 9's
#      hysteresis run WITHOUT the DOB has a loop 11 N*m wide at zero position (paper: 11 N*m).
#      Most of that width (9.2 N*m without friction) is the reflected motor damping
#      N^2 bm = 109 N*m*s/rad, which the torque loop without DOB only divides by
#      1 + N kt Kpt = 7, and Kdi = 1 N*m*s/rad; the rest is friction (about 2 N Fc / 7). It
#      depends on how fast the person flexes the joint, which the paper does not say:
#      fig9.yaml assumes 0.15 Hz (a slow flex, 6.7 s per cycle).
#      Result: motor_coulomb = 0.0535 N*m (width 11.00 N*m).
#   2. Fig. 8's hand amplitude (environment.hand_amplitude in fig8.yaml): solved so that the
#      run WITHOUT the DOB feels a 4.8 N*m peak torque (paper: 4.8 N*m) at the paper's 0.6 Hz.
#      Result: 0.0659 rad (peak 4.80 N*m).
#   3. Sensors: torque noise and encoder resolution of a typical SEA (not calibrated; small
#      against every metric). Stribeck and output-bearing friction: none (nothing in the
#      paper's no-DOB data asks for them).
# Figs. 6 and 7 (steady-state errors) were not used: the paper gives no number for them.
# Nothing here was tuned toward a number WITH the DOB; those are predictions.
sea_plant_sim_node:
  ros__parameters:
    nonideal:
      motor_coulomb: 0.0535              # [N*m] at the motor shaft (6.4 N*m at the output)
      torque_noise_std: 0.02             # [N*m]
      encoder_resolution: 4.79e-05       # [rad] (2 pi / 2^17, a 17-bit absolute encoder)
