"""Corner selection, KLT tracking, camera-motion compensation and the head/shoulder trajectory, without ROS."""
