# apriltag_msgs/AprilTagDetectionArray: the tags of one image (header: the image's)
std_msgs/Header header
AprilTagDetection[] detections
