# The simplified Solidworks Motion comparison vehicle (thesis Sec. 4.2.1, Table 4.3).
# Casters, rolling resistance and contact patches are ignored as in Sec. 4.2.1, so its motion
# does not depend on the normal loads; the geometry needed only for the loads is ASSUMED.
# SI units throughout: m, kg, N, Pa, rad. "ASSUMPTION" marks every value not in the thesis.
/**:
  ros__parameters:
    robot:
      name: solidworks_test_vehicle
      body:
        mass: 1570.31             # M_G [kg], Table 4.3
        yaw_inertia: 2075.15      # I_G [kg m^2], Table 4.3
        com_x: 0.793              # d1 [m], Table 4.3
        com_y: -0.395             # -L1 [m]: L1 = 0.395 m to the right, Table 4.3
        com_height: 0.5           # ASSUMPTION h1 [m] (loads only)
      drive_wheels:
        radius: 0.25              # r1 [m], Table 4.3
        track_width: 2.25         # 2 L2 [m], Table 4.3
        inertia: 0.9              # I_W [kg m^2], Table 4.3
        rolling_resistance_left: 0.0   # ignored, Sec. 4.2.1
        rolling_resistance_right: 0.0  # ignored, Sec. 4.2.1
        tire_pressure: 200000.0   # ASSUMPTION [Pa]; unused: scrub_torque_scale is 0
        friction_coefficient: 1.0 # ASSUMPTION mu0 [-] (traction margin only)
        scrub_torque_scale: 0.0   # contact patches ignored, Sec. 4.2.1
      casters:
        wheel_base: 2.0           # ASSUMPTION d3 [m] (loads only; casters are off)
        track_width: 2.25         # ASSUMPTION 2 L3 [m] = 2 L2
        trail: 0.1                # ASSUMPTION d4 [m] (unused: casters off)
        rolling_resistance: 0.0   # ignored, Sec. 4.2.1
        tire_pressure: 200000.0   # ASSUMPTION [Pa] (unused)
        friction_coefficient: 1.0 # ASSUMPTION (unused)
        relaxation_angle: 0.2530727
        scrub_torque_scale: 0.0   # contact patches ignored, Sec. 4.2.1
        enabled: false            # casters ignored, Sec. 4.2.1
      motor:
        torque_constant: 0.12     # ASSUMPTION (Table 4.4 prescribes wheel torques directly)
        gear_ratio: 40.0          # ASSUMPTION
        drivetrain_efficiency: 1.0  # ASSUMPTION
        nominal_torque: 10.0      # ASSUMPTION [N m] at the motor shaft
        peak_torque: 30.0         # ASSUMPTION [N m]
      terrain:
        slope_primary: 0.0        # theta_2 [rad]; Table 4.4 tests 5-8 use 2 deg
        slope_secondary: 0.0
        gravity: 9.81
      model:
        standstill_speed: 0.005
        speed_dependent_friction: true
        load_passes: 2
        allow_com_outside_support: false
    # ---- twin node parameters (table: docs/NODE_REFERENCE.md; or `node --help`) ----
    mode: sim                     # sim | hardware (CAN motor controllers: can.*, docs/HARDWARE.md)
    physics_rate: 1000.0          # [Hz] forward model + PI wheel loops (Sec. 5.1: 1 ms)
    control_rate: 100.0           # [Hz] command limiter -> wheel set-points
    publish_rate: 50.0            # [Hz] odom, joint_states, force topics
    diagnostics_rate: 1.0         # [Hz] /diagnostics
    use_stamped_vel: true         # cmd_vel is geometry_msgs/TwistStamped
    cmd_vel_timeout: 0.5          # [s] then brake to zero within max_deceleration
    linear:
      x:
        max_velocity: 0.5          # [m/s]; .nan disables a limit
        max_acceleration: 0.2      # [m/s^2]
        max_deceleration: -0.4     # [m/s^2] (<= 0, diff_drive_controller)
    angular:
      z:
        max_velocity: 0.5          # [rad/s]
        max_acceleration: 1.0     # [rad/s^2]
        max_deceleration: -2.0     # [rad/s^2] (<= 0, diff_drive_controller)
    wheel_controller:
      bandwidth: 10.0             # [rad/s] PI wheel velocity loop (sim)
      damping: 1.0
    sim:
      initial_heading: 0.0        # theta_1i [rad] on the plane of robot.terrain
    enable_odom_tf: true          # needs tf2_ros; a one-time warning without it
    diagnostics:
      traction_margin_warn: 0.2   # WARN below; ERROR when a drive force exceeds mu N
      residual_warn: 300.0         # [N] |measured - model drive force| WARN
      loop_lateness_limit: 0.002  # [s]
