"""ROS-free pieces shared by the gait packages: names, camera model, image checks, stamp sync."""
