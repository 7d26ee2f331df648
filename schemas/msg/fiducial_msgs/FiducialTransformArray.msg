# fiducial_msgs/FiducialTransformArray: the tags found in one image
Header header
int32 image_seq
FiducialTransform[] transforms
