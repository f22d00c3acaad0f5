rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    sonarlab.generator: data_fixtures/gen_rosbag.py
    sonarlab.message: sonar_echo
    sonarlab.mounting: zero=200,direction=1,unit=grad
    sonarlab.raw_angle_unit: rad
    sonarlab.sonarlab_format: '1'
    sonarlab.sonarlab_version: 0.1.0
    sonarlab.source_raw_angle_unit: grad
    sonarlab.speed_of_sound: '1500'
  duration:
    nanoseconds: 6950000000
  files:
  - duration:
      nanoseconds: 6950000000
    message_count: 140
    path: rosbag2-sonarecho-sqlite3.db3
    starting_time:
      nanoseconds_since_epoch: 1780308000000000000
  message_count: 140
  relative_file_paths:
  - rosbag2-sonarecho-sqlite3.db3
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1780308000000000000
  storage_identifier: sqlite3
  topics_with_message_count:
  - message_count: 140
    topic_metadata:
      name: /sonar
      offered_qos_profiles: ''
      serialization_format: cdr
      type: ping360_sonar_msgs/msg/SonarEcho
      type_description_hash: 
        RIHS01_f6b64dd06056b9c03a3b1ebb0aec711bf7c8a1f2957dad63c5d6b960afb4e26f
  version: 8
