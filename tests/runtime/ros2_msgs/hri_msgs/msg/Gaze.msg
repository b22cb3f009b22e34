# REP-155: the gaze of one person (sender id) at another (receiver id); an empty id is the robot
std_msgs/Header header
string sender
string receiver
