rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 8366500000
  files:
  - duration:
      nanoseconds: 8366500000
    message_count: 395
    path: rosbag2-ping360-custom-sqlite3.db3
    starting_time:
      nanoseconds_since_epoch: 1780308000000000000
  message_count: 395
  relative_file_paths:
  - rosbag2-ping360-custom-sqlite3.db3
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1780308000000000000
  storage_identifier: sqlite3
  topics_with_message_count:
  - message_count: 240
    topic_metadata:
      name: /ping360/data
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensors/msg/Ping360
      type_description_hash: 
        RIHS01_ad53e4432dad490b51c3866129bbc887c38ce5cdfd01d94a82b457b05783e0e7
  - message_count: 120
    topic_metadata:
      name: /imu
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 35
    topic_metadata:
      name: /depth
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float32
      type_description_hash: 
        RIHS01_7170d3d8f841f7be3172ce5f4f59f3a4d7f63b0447e8b33327601ad64d83d6e2
  version: 9
