# Feature tracks on one image, from gait_tracker. One message per input image, whatever happened to it.

std_msgs/Header header          # stamp: the image's stamp; frame_id: the image's frame_id
uint32 frame_index              # 0-based index of the image in the stream, counted by the tracker

string status                   # "ok", or the reason the image was not tracked (see FrameStatus REASON_*)
string detail                   # human-readable detail of the status; empty when ok
bool has_mask                   # a person mask with this image's stamp was used
uint32 image_width              # px
uint32 image_height             # px

# Live tracks, all arrays of the same length N. Image coordinates of this image (px, x = column, y = row).
uint64[] ids                    # stable track ids
float32[] x                     # px
float32[] y                     # px
uint32[] ages                   # frames since the track was born
bool[] is_static                # background (static in the stabilised frame); excluded from the trajectory
bool[] is_head                  # head/shoulder track used for the trajectory

float64[9] homography           # row-major 3x3: this image's pixels -> stabilised reference pixels (identity for a static camera)

# The head/shoulder trajectory point: robust merge of the head tracks, in stabilised px (y down).
bool has_trajectory
float64 trajectory_x            # px (stabilised)
float64 trajectory_y            # px (stabilised), increases downward
uint32 n_head                   # head/shoulder tracks merged into the trajectory point
