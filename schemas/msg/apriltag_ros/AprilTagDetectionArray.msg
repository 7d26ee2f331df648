# apriltag_ros/AprilTagDetectionArray: the tags found in one image
Header header
AprilTagDetection[] detections
