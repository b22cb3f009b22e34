# ROS4HRI 2D skeleton, 18 points in the OpenPose COCO order
std_msgs/Header header
uint8 NOSE = 0
uint8 NECK = 1
uint8 RIGHT_SHOULDER = 2
uint8 RIGHT_ELBOW = 3
uint8 RIGHT_WRIST = 4
uint8 LEFT_SHOULDER = 5
uint8 LEFT_ELBOW = 6
uint8 LEFT_WRIST = 7
uint8 RIGHT_HIP = 8
uint8 LEFT_HIP = 11
NormalizedPointOfInterest2D[18] skeleton
