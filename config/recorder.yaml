# recorder node (sg_dqn_nav/ros/recorder_node.py): the declared defaults, generated from RecorderSettings
# (python -m sg_dqn_nav.ros.config_files --write config).
recorder:
  ros__parameters:
    output_dir: bags            # folder for the bags (created if missing); one sub-folder per episode
    policy: ""                  # policy name for the bags' metadata; '' = read it from /planner/info
    topics:                     # topics to record (names of msg_adapters.topics.TOPICS)
      - /clock
      - odom
      - humans
      - goal_pose
      - crowd_sim/markers
      - crowd_sim/step
      - crowd_sim/episode
      - cmd_vel
      - planner/info
    split_grace: 5.0            # wall seconds after an episode report before its bag is written even if some of its
                                # messages are still missing (longer than Fast DDS's 3 s heartbeat, on which a
                                # reader that stalled gets what it missed)
    enable_stamped_cmd_vel: false  # record /cmd_vel as geometry_msgs/TwistStamped (a planner with
                                   # enable_stamped_cmd_vel); its commands are then filed by their stamps
    fast_bag_yaml: true         # write the bags' metadata.yaml and QoS strings with sg_dqn_nav.ros.bag_yaml (the
                                # same documents, about 5x faster a bag than rosbags' ruamel.yaml); false = rosbags'
                                # own ruamel.yaml
