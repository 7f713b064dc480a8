rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 3160000000
  files:
  - duration:
      nanoseconds: 3160000000
    message_count: 332
    path: default.mcap
    starting_time:
      nanoseconds_since_epoch: 1765000000000000000
  message_count: 332
  relative_file_paths:
  - default.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1765000000000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 80
    topic_metadata:
      name: /camera/camera_info
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/CameraInfo
      type_description_hash: 
        RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275
  - message_count: 80
    topic_metadata:
      name: /camera/image_raw
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Image
      type_description_hash: 
        RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47
  - message_count: 80
    topic_metadata:
      name: /camera/mask
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Image
      type_description_hash: 
        RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47
  - message_count: 80
    topic_metadata:
      name: /ground_truth/joint_states
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 6
    topic_metadata:
      name: /ground_truth/key_frames
      offered_qos_profiles: []
      serialization_format: cdr
      type: gait_msgs/msg/KeyFrame
      type_description_hash: 
        RIHS01_3ac4cc76e0cd7a51d9755e672c7d0386c82a34eb4e100a46b1c25ec0ab281e58
  - message_count: 6
    topic_metadata:
      name: /ground_truth/footprints
      offered_qos_profiles: []
      serialization_format: cdr
      type: gait_msgs/msg/Footprint
      type_description_hash: 
        RIHS01_4b86316fda0d0a20353bf8ab6c99497e6d2805389040938bd2bd8c93ba08d7ca
  version: 9
