# Meta Quest 2 CenterEyeAnchor log, as written by the head_trajectory Unity logger
# (tests/fixtures/real/quest2_center_eye_traj1.txt). No header; comma-separated; columns:
#   0 .NET local ticks, 1 .NET UTC ticks (100 ns), 2-8 UTC year, month, day, hour, minute, second,
#   millisecond, 9-11 position x y z (m), 12-15 rotation quaternion x y z w (Unity, left-handed, y up).
# UTC ticks, not local ones, so a daylight-saving change mid-session cannot make time jump.
delimiter: ","
header: false
skip_rows: 0
columns:
  time: 1
  qx: 12
  qy: 13
  qz: 14
  qw: 15
time_unit: dotnet_ticks
angle_unit: deg          # unused: quaternions carry no angle unit
time_origin: first_sample
yaw_offset_deg: 0
