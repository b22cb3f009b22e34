# The gazemimic node's parameters (docs/ros2.md): `ros2 launch gazemimic_ros gazemimic.launch.py
# model:=... params_file:=this.yaml`, or `gazemimic robot ... --ros-args --params-file this.yaml`.
# `ros2 param set /gazemimic NAME VALUE` takes perception.frame, objects, tf_timeout, skeleton_timeout,
# hfov, vfov and robot.marker_frame from the next step; the others are read-only while it runs (the
# topics and types make its endpoints, the joints' limits bound its smoothing). Every value is range-checked as the
# --perception / --robot ros2: spec is; a bad one is refused with the reason.
gazemimic:
  ros__parameters:
    autostart: true                  # configure + activate at start-up (else: ros2 lifecycle set)
    perception:
      frame: base_link               # people are located in this frame (REP-103: x ahead, y left)
      bodies: /humans/bodies         # ROS4HRI (REP-155): <bodies>/tracked, body_<id> TF, <id>/skeleton2d
      voices: /humans/voices         # <voices>/tracked, <id>/is_speaking
      persons: /humans/persons       # <persons>/tracked, <id>/body_id, <id>/voice_id
      stimuli: /gazemimic/stimuli    # the room's objects' stimuli (std_msgs/String JSON)
      objects: room                  # room (the model card's places) or tf (object_<id> frames)
      tf_timeout: 0.5                # s: a TF older than this by its header stamp is stale
      skeleton_timeout: 0.5          # s
      hfov: 60.0                     # deg: the camera's field of view, to lift 2D skeletons
      vfov: 45.0
    robot:
      type: joint_angles             # joint_angles (naoqi_driver) | joint_state | joint_trajectory | float64_array
      topic: /joint_angles           # joint_trajectory: /head_controller/joint_trajectory
      joint: HeadYaw                 # the pan joint's name (a ros2_control robot: its URDF's)
      limit: 119.5                   # deg, +-: the joint's range (at most 119.5 for NAO, 180 for others)
      pitch_joint: ""                # the tilt joint (NAO: HeadPitch); "" for none: the head only pans
      pitch_limit: 29.5              # deg, +-: the tilt joint's range (NAO: 29.5 down; up to 90 for others)
      state: /joint_states           # where the head's position is read (resync); "" for none
      gaze: /humans/interactions/gazing   # hri_msgs/Gaze of whom it looks at; "" for none
      diagnostics: /diagnostics      # diagnostic_msgs/DiagnosticArray, once a second; "" for none
      markers: /gazemimic/markers    # visualization_msgs/MarkerArray for RViz; "" for none
      marker_frame: base_link
