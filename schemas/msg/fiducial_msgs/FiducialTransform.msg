# fiducial_msgs/FiducialTransform (UbiquityRobotics/fiducials, aruco_detect): one tag's pose in the camera frame
int32 fiducial_id
geometry_msgs/Transform transform
float64 image_error
float64 object_error
float64 fiducial_area
