"""Key frames (trajectory valleys), mid-stance peaks, static points and footprints, without ROS."""
