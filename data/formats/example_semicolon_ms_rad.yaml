# An example of another lab's layout: two lines of preamble, then a header with its own column names,
# semicolon-separated, time in milliseconds, Unity euler angles in radians, a true/false tracking flag.
#
#   # exported by HeadLogger 2.1
#   # session 12
#   t_ms;head_yaw;head_pitch;head_roll;is_tracked
#   0;0.0123;6.2501;0.0007;true
delimiter: ";"
header: true
skip_rows: 2
columns:
  time: t_ms
  yaw: head_yaw
  pitch: head_pitch
  roll: head_roll
  tracked: is_tracked
time_unit: ms
angle_unit: rad
time_origin: first_sample
yaw_offset_deg: 0
