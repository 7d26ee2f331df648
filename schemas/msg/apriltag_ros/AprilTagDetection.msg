# apriltag_ros/AprilTagDetection (AprilRobotics/apriltag_ros, ROS 1): a tag (or a bundle of tags) and its pose
int32[] id
float64[] size
geometry_msgs/PoseWithCovarianceStamped pose
