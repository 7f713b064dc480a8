# Parameters of the gait nodes, shared by the live chain (--params-file) and `process` (offline).
# Every parameter is documented in the README; unlisted ones keep their defaults.
gait_tracker:
  ros__parameters:
    input_qos: sensor_data      # 'sensor_data' (best effort; any camera driver) or 'reliable'
    sync_window_s: 0.1          # a mask stamp this far ahead means this image's mask will not come
    mask_timeout_s: 0.5         # wall-clock wait for a mask when the mask stream stalls (live only)
    clock_jump_s: 1.0           # a stamp this far back restarts the stream
gait_keyframes:
  ros__parameters:
    input_qos: sensor_data
    sync_window_s: 0.1
    mask_timeout_s: 0.5
    clock_jump_s: 1.0
    camera_height_m: 1.0        # optical centre above the floor, for floor positions of footprints
    camera_pitch_rad: 0.0
gait_fitter:
  ros__parameters:
    input_qos: sensor_data
    sync_window_s: 0.1
    mask_timeout_s: 0.5
    idle_flush_s: 2.0
    clock_jump_s: 1.0
    camera_height_m: 1.0
    camera_pitch_rad: 0.0
    publish_model_mask: true
    mode: keyframe              # 'keyframe' (tuned at key frames, the paper) or 'per_frame' (baseline)
