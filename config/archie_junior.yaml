# Archie Junior: 1 t over-arch vineyard DDMR (thesis Sec. 5, Tables 5.1 and 5.2).
# Valid as a ROS 2 --params-file and read by the offline tools (python -m ddmr_twin ...).
# SI units throughout: m, kg, N, Pa, rad. "ASSUMPTION" marks every value not in the thesis.
/**:
  ros__parameters:
    robot:
      name: archie_junior
      body:
        mass: 1042.0              # M_G [kg], Table 5.2
        yaw_inertia: 2153.0       # I_G [kg m^2] about G, Table 5.2
        com_x: 1.632              # d1 [m], Table 5.1
        com_y: 0.0                # -L1 [m], Table 5.1 (L1 = 0)
        com_height: 1.164         # h1 [m], Table 5.1
      drive_wheels:
        radius: 0.38              # r1 [m], Table 5.1
        track_width: 1.882        # 2 L2 [m], Table 5.1
        inertia: 2.75             # I_W [kg m^2], Table 5.2
        rolling_resistance_left: 0.09   # k1 [-], Sec. 5 (Petterson and Gooch)
        rolling_resistance_right: 0.09  # k1 [-], Sec. 5
        tire_pressure: 34473.8    # p [Pa] = 5 psi, Sec. 5
        friction_coefficient: 0.7 # mu0 [-], Sec. 5 (grass on firm ground)
        scrub_torque_scale: 1.0   # ASSUMPTION: contact patch as computed from load and pressure
      casters:
        wheel_base: 3.727         # d3 [m], Table 5.1
        track_width: 1.514        # 2 L3 [m], Table 5.1
        trail: 0.130              # d4 [m], Table 5.1
        rolling_resistance: 0.06  # k2 [-], Sec. 5
        tire_pressure: 75842.3    # p [Pa] = 11 psi, Sec. 5
        friction_coefficient: 0.7 # mu0 [-], Sec. 5
        relaxation_angle: 0.2530727  # theta_F11,12max [rad] = 14.5 deg, Sec. 5 / 4.1.2.3
        scrub_torque_scale: 1.0   # ASSUMPTION: contact patch as computed
        enabled: true
      motor:
        # ASSUMPTION: the thesis gives no motor data for Archie Junior except a gearbox of
        # ~95 % efficiency; 80 % drivetrain efficiency is used for its case study (Sec. 5.6).
        torque_constant: 0.12     # ASSUMPTION k_t [N m/A] (48 V class BLDC)
        gear_ratio: 40.0          # ASSUMPTION G [-]
        drivetrain_efficiency: 0.8  # eta [-], Sec. 5.6
        nominal_torque: 8.0       # ASSUMPTION [N m] at the motor shaft (256 N m at the wheel)
        peak_torque: 24.0         # ASSUMPTION [N m] at the motor shaft (768 N m at the wheel)
        no_load_current_left: 1.0   # ASSUMPTION I0 [A]
        no_load_current_right: 1.0  # ASSUMPTION I0 [A]
        winding_resistance: 0.05  # ASSUMPTION R [ohm]
      terrain:
        slope_primary: 0.0        # theta_2p [rad]; the studies set 5 deg (Table 5.3)
        slope_secondary: 0.0      # theta_2s [rad]
        gravity: 9.81             # g [m/s^2]
      model:
        standstill_speed: 0.005   # ASSUMPTION [m/s] stiction regularisation (docs/MODEL.md)
        speed_dependent_friction: true  # (3.50)
        load_passes: 2            # loads <-> accelerations fixed-point passes (docs/MODEL.md)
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
        max_acceleration: 0.1      # [m/s^2]
        max_deceleration: -0.2     # [m/s^2] (<= 0, diff_drive_controller)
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
      residual_warn: 200.0         # [N] |measured - model drive force| WARN
      loop_lateness_limit: 0.002  # [s]
