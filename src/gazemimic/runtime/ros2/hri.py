"""ROS4HRI's (REP-155) message constants the runtime reads, pure: hri_msgs/Skeleton2D's points."""

SKELETON_POINTS = 18  # hri_msgs/Skeleton2D: OpenPose COCO order
SK = {  # the points the arms are lifted from
    "neck": 1,
    "shoulder_right": 2,
    "elbow_right": 3,
    "hand_right": 4,
    "shoulder_left": 5,
    "elbow_left": 6,
    "hand_left": 7,
    "hip_right": 8,
    "hip_left": 11,
}
