# What gait_keyframes knows after one frame. One message per Tracks message, so the fitter can time every frame.

std_msgs/Header header          # stamp: the image's stamp
uint32 frame_index              # index of the image
string status                   # "ok" or the reason forwarded from the tracker (see FrameStatus REASON_*)
string detail                   # human-readable detail; empty when ok

bool has_trajectory
float64 trajectory_y            # raw trajectory value of this frame (stabilised px, y down)

KeyFrame[] key_frames           # the most recent confirmed key frames, oldest first (bounded window)
Footprint[] footprints          # the most recent confirmed footprints, oldest first (bounded window)
uint32[] peak_frame_indices     # the most recent confirmed mid-stance (peak) frames, oldest first
uint64[] peak_stamps_ns         # their image stamps (ns since the epoch of the stream's clock)

float64 half_period_s           # current estimate of half a gait cycle (s); NaN until known
float64 cadence_steps_per_min   # steps per minute (= 60 / half_period_s); NaN until known
uint32 lag_frames               # upper bound of the confirmation lag of events (frames)
