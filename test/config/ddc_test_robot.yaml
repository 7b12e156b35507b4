# The robot of diff_drive_controller's test parameter file (diff_drive_controller_jazzy.yaml:
# wheel_separation 0.40 m, wheel_radius 0.02 m) as a ddmr_twin robot file: a 2 kg toy with
# two casters. Every value but the two dimensions is an ASSUMPTION of this test.
/**:
  ros__parameters:
    robot:
      name: ddc_test_robot
      body:
        mass: 2.0
        yaw_inertia: 0.03
        com_x: 0.08
        com_y: 0.0
        com_height: 0.05
      drive_wheels:
        radius: 0.02
        track_width: 0.40
        inertia: 4.0e-6
        rolling_resistance_left: 0.02
        rolling_resistance_right: 0.02
        tire_pressure: 100000.0
        friction_coefficient: 0.8
      casters:
        wheel_base: 0.2
        track_width: 0.2
        trail: 0.01
        rolling_resistance: 0.02
        tire_pressure: 100000.0
        friction_coefficient: 0.8
        wheel_radius: 0.01
      motor:
        torque_constant: 0.01
        gear_ratio: 10.0
        drivetrain_efficiency: 0.9
        nominal_torque: 0.05
        peak_torque: 0.15
        no_load_current_left: 0.05
        no_load_current_right: 0.05
        winding_resistance: 1.0
