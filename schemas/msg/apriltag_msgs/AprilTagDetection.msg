# apriltag_msgs/AprilTagDetection (ROS 2 apriltag_ros by christianrauch): one tag in one image, no pose
# (the node publishes each tag's pose on /tf as the transform camera -> <family>:<id>)
string family
int32 id
int32 hamming
float32 goodness
float32 decision_margin
float64[2] centre
float64[8] corners
float64[9] homography
