# A footprint: static silhouette boundary points clustered around one mid-stance (trajectory peak), from gait_keyframes.

std_msgs/Header header          # stamp: the stamp of the mid-stance (peak) image
uint32 peak_frame_index         # index of the mid-stance (peak) image
geometry_msgs/Point image_point # contact point in the peak image (px: x = column, y = row; z = 0)
geometry_msgs/Point stabilised_point  # the same point in stabilised reference px (z = 0)
uint32 first_frame_index        # first frame of the interval its static points were seen in
uint32 last_frame_index         # last frame of that interval
uint32 n_points                 # static points clustered into this footprint

bool has_floor_position         # camera geometry allowed a floor position
geometry_msgs/Point floor_position  # contact point on the floor (m, frame gait_ground, z = 0); valid if has_floor_position

float64 step_length_px          # distance to the previous footprint (stabilised px); NaN for the first
float64 step_length_m           # the same on the floor (m); NaN when unknown
float64 stride_length_m         # distance to the footprint before the previous one (m), same foot; NaN when unknown
