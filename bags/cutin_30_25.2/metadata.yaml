rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 10000000000
  files:
  - duration:
      nanoseconds: 10000000000
    message_count: 503
    path: cutin_30_25.2.mcap
    starting_time:
      nanoseconds_since_epoch: 1716422400000000000
  message_count: 503
  relative_file_paths:
  - cutin_30_25.2.mcap
  ros_distro: jazzy
  starting_time:
    nanoseconds_since_epoch: 1716422400000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 1
    topic_metadata:
      name: /road
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 1
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: reach_risk_msgs/msg/RoadGeometry
      type_description_hash: 
        RIHS01_dcb79f4306472f80b901c1d348ba6b78bdbf36f905d2e3d2a62cab0cfc9542dc
  - message_count: 251
    topic_metadata:
      name: /ego_plan
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 50
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: nav_msgs/msg/Path
      type_description_hash: 
        RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b
  - message_count: 251
    topic_metadata:
      name: /tracks
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 50
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: reach_risk_msgs/msg/ObjectTrackArray
      type_description_hash: 
        RIHS01_85add118b6bfe7089e53b6383c6c61048ea715aeaed19aed3cb062f9f405c075
  version: 9
