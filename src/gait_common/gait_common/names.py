"""Joint names, topic names and frame ids: the single source of truth for every gait package."""

#: JointState order of the 12-DOF walking model (limb names follow REP-155).
JOINT_NAMES = (
    'torso_x', 'torso_y', 'torso_z', 'torso_yaw',
    'l_p_hip', 'r_p_hip', 'l_knee', 'r_knee',
    'l_p_shoulder', 'r_p_shoulder', 'l_elbow', 'r_elbow',
)
#: Index of each joint in :data:`JOINT_NAMES`.
JOINT_INDEX = {name: i for i, name in enumerate(JOINT_NAMES)}

#: Ground frame (REP-103, z up); see docs/design.md.
GROUND_FRAME = 'gait_ground'
#: Root link of the URDF.
ROOT_LINK = 'gait_ground'

# Default topic names (relative, so a namespace or remap moves them).
TOPIC_IMAGE = 'camera/image_raw'
TOPIC_MASK = 'camera/mask'
TOPIC_CAMERA_INFO = 'camera/camera_info'
TOPIC_TRACKS = 'gait/tracks'
TOPIC_CYCLE = 'gait/cycle'
TOPIC_KEY_FRAMES = 'gait/key_frames'
TOPIC_FOOTPRINTS = 'gait/footprints'
TOPIC_JOINT_STATES = 'gait/joint_states'
TOPIC_MODEL_MASK = 'gait/model_mask'
TOPIC_STATUS = 'gait/status'
TOPIC_ROBOT_DESCRIPTION = 'gait/robot_description'
TOPIC_MARKERS = 'gait/body_markers'
TOPIC_DIAGNOSTICS = '/diagnostics'

# Ground truth topics written by the synthetic bag generator.
TOPIC_GT_JOINT_STATES = 'ground_truth/joint_states'
TOPIC_GT_KEY_FRAMES = 'ground_truth/key_frames'
TOPIC_GT_FOOTPRINTS = 'ground_truth/footprints'
