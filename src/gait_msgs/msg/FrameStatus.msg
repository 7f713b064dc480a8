# The outcome of one input image, from gait_fitter. Exactly one per image that reached the chain.

string REASON_NONE="none"                     # fitted normally
string REASON_NO_MASK="no_mask"               # no mask with this stamp arrived within the sync window
string REASON_NO_PERSON="no_person"           # the mask is empty or too small
string REASON_NO_CYCLE="no_gait_cycle"        # no key frame yet (and none came within the hold window)
string REASON_BAD_ENCODING="bad_encoding"     # unsupported or inconsistent image encoding
string REASON_EMPTY_IMAGE="empty_image"       # 0 x 0 image
string REASON_TOO_LARGE="too_large"           # image larger than the supported size
string REASON_BAD_STEP="bad_step"             # step or data size inconsistent with width
string REASON_SIZE_MISMATCH="size_mismatch"   # mask size differs from the image size
string REASON_DUPLICATE_STAMP="duplicate_stamp"
string REASON_OUT_OF_ORDER="out_of_order"     # stamp older than the previous image's
string REASON_CLOCK_JUMP="clock_jump"         # stamp jumped backwards; the chain was reset
string REASON_SHED="shed"                     # dropped under overload

uint8 OUTCOME_FITTED=0                        # a JointState with this stamp was published
uint8 OUTCOME_SKIPPED=1                       # no JointState; reason says why

string TIMING_INTERPOLATED="between_key_frames"  # phase from the key frames on both sides
string TIMING_EXTRAPOLATED="after_last_key_frame"  # phase extrapolated from the last key frame and period
string TIMING_BEFORE_FIRST="before_first_key_frame"  # phase extrapolated back from the first key frame
string TIMING_PER_FRAME="per_frame"           # per-frame fitting mode: no motion-model timing

std_msgs/Header header          # stamp: the image's stamp
uint32 frame_index              # index of the image
uint8 outcome                   # OUTCOME_*
string reason                   # REASON_*
string detail                   # human-readable detail
string timing                   # TIMING_* when fitted, empty otherwise

float64 rqi                     # overlap / union of the projected model and the silhouette (0..1); NaN if skipped
float64 phase                   # gait phase (0..1, 0 = right heel strike); NaN if skipped
float64 kappa                   # hip scale factor in use (1 = normative)
float64 knee_scale              # knee curve scale factor
float64 shoulder_scale          # shoulder curve scale factor
float64 elbow_scale             # elbow curve scale factor
int64 prev_key_frame_index      # key frame before this frame, -1 if none
int64 next_key_frame_index      # key frame after this frame, -1 if none (not yet known)
float64 person_height_m         # estimated standing height used for the body model (m)
float64 shoulder_offset         # offset added to the scaled shoulder curve (rad; + = arms further forward)
float64 hip_offset              # offset added to both scaled hip curves (rad; + = thighs further forward)
float64 knee_offset             # offset added to both scaled knee curves (rad; + = more flexed)
float64 trunk_lean              # forward lean of the upper body about the hip line (rad; + = forward; 0 = held upright)
# How well the silhouettes determined each factor: its posterior SD from the curvature of the factor search's
# objective (prior + image evidence). Near the prior SD (FitterConfig *_sd) the images said little; NaN before
# the first factor search, with tuning off, and in per-frame mode.
float64 knee_scale_sd           # posterior SD of knee_scale (factor units, 1 = the whole normative curve)
float64 shoulder_scale_sd       # posterior SD of shoulder_scale (factor units)
float64 elbow_scale_sd          # posterior SD of elbow_scale (factor units)
float64 shoulder_offset_sd      # posterior SD of shoulder_offset (rad)
float64 hip_offset_sd           # posterior SD of hip_offset (rad)
float64 knee_offset_sd          # posterior SD of knee_offset (rad)
float64 trunk_lean_sd           # posterior SD of trunk_lean (rad)
float64 kappa_sd                # posterior SD of kappa (prior + footprint steps); NaN where a silhouette estimate enters
