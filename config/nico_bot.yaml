# Nico Bot: 86 kg survey DDMR (thesis Sec. 4.3, Tables 4.6 and 4.7, calibration 4.3.1.1).
# Valid as a ROS 2 --params-file and read by the offline tools (python -m ddmr_twin ...).
# SI units throughout: m, kg, N, Pa, rad. "ASSUMPTION" marks every value not in the thesis.
/**:
  ros__parameters:
    robot:
      name: nico_bot
      body:
        mass: 86.1                # M_G [kg], Table 4.7
        yaw_inertia: 13.1         # I_G [kg m^2], Table 4.7 (an estimate, Sec. 4.3.1.2)
        com_x: 0.257              # d1 [m], Table 4.6
        com_y: 0.0                # -L1 [m], Table 4.6 (L1 = 0)
        com_height: 0.35          # ASSUMPTION h1 [m]: not given in the thesis
      drive_wheels:
        radius: 0.167             # r1 [m], Table 4.6
        track_width: 0.836        # 2 L2 [m], Table 4.6
        inertia: 0.06             # ASSUMPTION I_W [kg m^2]: not given (about 4 kg wheel)
        rolling_resistance_left: 0.096   # k1L [-], calibrated, Sec. 4.3.1.1
        rolling_resistance_right: 0.172  # k1R [-], calibrated, Sec. 4.3.1.1
        tire_pressure: 29000.0    # p [Pa] = 29 kPa, Table 4.7
        friction_coefficient: 0.77  # mu0 [-], concrete, Sec. 4.3.1.1
        scrub_torque_scale: 0.45  # measured contact patch gives 45 % of M1, M2, Sec. 4.3.1.1
      casters:
        wheel_base: 0.86          # d3 [m], Table 4.6
        track_width: 0.552        # 2 L3 [m], Table 4.6
        trail: 0.0525             # d4 [m], Table 4.6
        rolling_resistance: 0.0314  # k2 [-], measured total, Sec. 4.3.1.1
        tire_pressure: 90000.0    # p [Pa] = 90 kPa, Table 4.7
        friction_coefficient: 0.77  # mu0 [-], concrete, Sec. 4.3.1.1
        relaxation_angle: 0.2530727  # theta_F [rad] = 14.5 deg, Sec. 5
        scrub_torque_scale: 1.0   # measured patch gives 94 %: left unchanged, Sec. 4.3.1.1
        enabled: true
      motor:
        # The thesis measured torque against current (Fig. 4.41, not reproduced) and the
        # no-load currents; the torque constant and limits are ASSUMPTIONS.
        torque_constant: 0.05     # ASSUMPTION k_t [N m/A]
        gear_ratio: 30.0          # ASSUMPTION G [-]
        drivetrain_efficiency: 0.85  # ASSUMPTION eta [-]
        nominal_torque: 1.2       # ASSUMPTION [N m] at the motor shaft
        peak_torque: 3.5          # ASSUMPTION [N m] at the motor shaft
        no_load_current_left: 2.55  # I0 [A], Sec. 4.3.1.1
        no_load_current_right: 2.75 # I0 [A], Sec. 4.3.1.1
        winding_resistance: 0.2   # ASSUMPTION R [ohm]
      terrain:
        slope_primary: 0.0        # theta_2p [rad]; Table 4.8 lists the field slopes
        slope_secondary: 0.0      # theta_2s [rad]
        gravity: 9.81
      model:
        standstill_speed: 0.005   # ASSUMPTION [m/s] stiction regularisation (docs/MODEL.md)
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
        max_velocity: 1.0          # [m/s]; .nan disables a limit
        max_acceleration: 0.5      # [m/s^2]
        max_deceleration: -1.0     # [m/s^2] (<= 0, diff_drive_controller)
    angular:
      z:
        max_velocity: 1.0          # [rad/s]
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
      residual_warn: 20.0         # [N] |measured - model drive force| WARN
      loop_lateness_limit: 0.002  # [s]
