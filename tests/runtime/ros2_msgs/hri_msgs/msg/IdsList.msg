# ROS4HRI (REP-155): a list of ids, e.g. /humans/bodies/tracked
std_msgs/Header header
string[] ids
