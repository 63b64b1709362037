rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    pps_bt.compacted_hz: '5'
    pps_bt.control_dt: '0.02'
    pps_bt.dialogue: put_duck_in_basket
    pps_bt.format: pps-bt-bag/2
    pps_bt.perception: oracle
    pps_bt.seed: '0'
    pps_bt.tree_recipe: pps_bt.experiments.replay_tree:handover_tree
  duration:
    nanoseconds: 21420000000
  files:
  - duration:
      nanoseconds: 21420000000
    message_count: 1324
    path: put_duck_in_basket.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 1324
  relative_file_paths:
  - put_duck_in_basket.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 230
    topic_metadata:
      name: /opc/events
      offered_qos_profiles: []
      serialization_format: cdr
      type: pps_bt_msgs/msg/OpcEvent
      type_description_hash: 
        RIHS01_9cfe0d575a92fd2d8677cd69d318c6cbf5c295ca508524cc7f6bf2354832f99a
  - message_count: 216
    topic_metadata:
      name: /control/command
      offered_qos_profiles: []
      serialization_format: cdr
      type: pps_bt_msgs/msg/ControlCommand
      type_description_hash: 
        RIHS01_3bbdc22afe540ff9a2321f7fa8ad3c9e73c022447dfa46309003e1aae9621019
  - message_count: 108
    topic_metadata:
      name: /truth/partner
      offered_qos_profiles: []
      serialization_format: cdr
      type: pps_bt_msgs/msg/BodyParts
      type_description_hash: 
        RIHS01_ef2111144c72d2220c2d253dbec8fb4a8c4fa642affa96b25efe72070d719fc8
  - message_count: 108
    topic_metadata:
      name: /clock/sim
      offered_qos_profiles: []
      serialization_format: cdr
      type: pps_bt_msgs/msg/SimClock
      type_description_hash: 
        RIHS01_bc9661ac977c125503aa9ae3c7b863dfe9e4665b6a874daea4c1514e42caa432
  - message_count: 108
    topic_metadata:
      name: /joint_states
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 108
    topic_metadata:
      name: /tf
      offered_qos_profiles: []
      serialization_format: cdr
      type: tf2_msgs/msg/TFMessage
      type_description_hash: 
        RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087
  - message_count: 108
    topic_metadata:
      name: /skin/pressures
      offered_qos_profiles: []
      serialization_format: cdr
      type: pps_bt_msgs/msg/SkinPressures
      type_description_hash: 
        RIHS01_bab3de6d1644bc1f37a4bf289bc7f37caa09f4383a7feff30b0e500909d4cf28
  - message_count: 108
    topic_metadata:
      name: /perception/people
      offered_qos_profiles: []
      serialization_format: cdr
      type: pps_bt_msgs/msg/BodyParts
      type_description_hash: 
        RIHS01_ef2111144c72d2220c2d253dbec8fb4a8c4fa642affa96b25efe72070d719fc8
  - message_count: 108
    topic_metadata:
      name: /perception/objects
      offered_qos_profiles: []
      serialization_format: cdr
      type: pps_bt_msgs/msg/ObjectStates
      type_description_hash: 
        RIHS01_b7436c5d05e3232c161f8f9e7f0a323956b8a65bb4baf334cec90de2f3bc71ba
  - message_count: 6
    topic_metadata:
      name: /dialogue
      offered_qos_profiles: []
      serialization_format: cdr
      type: pps_bt_msgs/msg/DialogueLine
      type_description_hash: 
        RIHS01_9b6c7701312c8e640a66bae541b363f89a700256840d83ed8bf74148be9a1372
  - message_count: 21
    topic_metadata:
      name: /tree/status
      offered_qos_profiles: []
      serialization_format: cdr
      type: pps_bt_msgs/msg/TreeStatus
      type_description_hash: 
        RIHS01_ae87fbecb4aaa52ae5df8a66fbee7b79e245494de787b15c5668db92c005c811
  - message_count: 1
    topic_metadata:
      name: /run/task
      offered_qos_profiles: []
      serialization_format: cdr
      type: pps_bt_msgs/msg/TaskStart
      type_description_hash: 
        RIHS01_c09fb45696dec4700a4ce2d12aa12e8cdf8af4211c23add7d3fbb6c73b8ec49e
  - message_count: 2
    topic_metadata:
      name: /control/gaze
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PointStamped
      type_description_hash: 
        RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897
  - message_count: 15
    topic_metadata:
      name: /control/hand_closure
      offered_qos_profiles: []
      serialization_format: cdr
      type: pps_bt_msgs/msg/HandClosure
      type_description_hash: 
        RIHS01_f76f6166723d2015b0d0de50ddfdc995c109494b9fcadf0d34225cc65f4ea6b4
  - message_count: 77
    topic_metadata:
      name: /pps/activations
      offered_qos_profiles: []
      serialization_format: cdr
      type: pps_bt_msgs/msg/PPSActivation
      type_description_hash: 
        RIHS01_01ae342eb83a1d32e46d5f9b37e7f26aa51a56e8ea84e7defb4ae45e63c6eebc
  version: 9
