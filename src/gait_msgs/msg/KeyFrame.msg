# A key frame: a valley of the head/shoulder height (double support, maximal hip angles), from gait_keyframes.

std_msgs/Header header          # stamp: the stamp of the key-frame image
uint32 frame_index              # index of the key-frame image (as in Tracks.frame_index)
uint32 confirmed_frame_index    # index of the frame at which the key frame was confirmed (lag = this - frame_index)
float64 trajectory_y            # smoothed trajectory value at the key frame (stabilised px, y down)
float64 half_period_s           # time since the previous key frame (s): half a gait cycle; NaN for the first
