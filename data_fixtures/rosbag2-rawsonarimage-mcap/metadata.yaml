rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    sonarlab.generator: data_fixtures/gen_rosbag.py
    sonarlab.message: raw_sonar_image
    sonarlab.mounting: zero=200,direction=1,unit=grad
    sonarlab.raw_angle_unit: rad
    sonarlab.sonarlab_format: '1'
    sonarlab.sonarlab_version: 0.1.0
    sonarlab.source_raw_angle_unit: grad
    sonarlab.speed_of_sound: '1500'
  duration:
    nanoseconds: 2950000000
  files:
  - duration:
      nanoseconds: 2950000000
    message_count: 60
    path: rosbag2-rawsonarimage-mcap.mcap
    starting_time:
      nanoseconds_since_epoch: 1780308000000000000
  message_count: 60
  relative_file_paths:
  - rosbag2-rawsonarimage-mcap.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1780308000000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 60
    topic_metadata:
      name: /sonar
      offered_qos_profiles: ''
      serialization_format: cdr
      type: marine_acoustic_msgs/msg/RawSonarImage
      type_description_hash: 
        RIHS01_668954b8ea9854ec5c25c3ebdbdd9d53452169c7e1e365cad5baf0dc56ac9607
  version: 8
