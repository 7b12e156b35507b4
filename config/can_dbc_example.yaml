# Hardware mode over CAN with a DBC-described motor controller (config/generic_motor_controller.dbc).
# Use together with a robot file:
#   ros2 run ddmr_twin twin_node --ros-args --params-file config/nico_bot.yaml \
#     --params-file config/can_dbc_example.yaml -p can.channel:=vcan0
# and the emulator on the other end of the bus:
#   python -m ddmr_twin can-emulator --robot nico_bot --interface socketcan --channel vcan0 \
#     --params-file config/can_dbc_example.yaml
/**:
  ros__parameters:
    mode: hardware
    can:
      interface: socketcan
      channel: can0
      bitrate: 500000
      protocol: dbc
      left:
        direction: 1              # forward wheel rotation is the controller's positive sense
      right:
        direction: -1             # mirrored mounting
      feedback_timeout: 0.1       # [s]
      dbc:
        file: generic_motor_controller.dbc   # a path, or a name in config/
        left_id_offset: 0         # MotorCommand 0x100, MotorFeedback 0x110, MotorStatus 0x120
        right_id_offset: 1        # 0x101, 0x111, 0x121
        velocity_setpoint: MotorCommand.VelocitySetpoint
        velocity_setpoint_scale: 60.0     # rpm per motor rev/s
        enable: MotorCommand.Enable
        position: MotorFeedback.EncoderCount
        position_unit: counts
        counts_per_revolution: 4096.0
        counter_bits: 16          # wraps every 16 motor revolutions
        velocity: MotorFeedback.Speed
        velocity_scale: 60.0      # rpm per motor rev/s
        current: MotorFeedback.Current
        current_scale: 1.0
        fault: MotorStatus.Fault
        bus_voltage: MotorStatus.BusVoltage
