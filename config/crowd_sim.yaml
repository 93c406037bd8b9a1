# crowd_sim node (sg_dqn_nav/ros/sim_node.py): the declared defaults, generated from CrowdSimSettings
# (python -m sg_dqn_nav.ros.config_files --write config). Use with
#   crowd_sim --ros-args --params-file config/crowd_sim.yaml -p episodes:=20
# (-p after the file overrides it). Times: s; the node itself never uses sim time (it is the clock).
crowd_sim:
  ros__parameters:
    scenario: simple            # 'simple' (5 circle-crossing humans) or 'complex' (+5 square-crossing)
    phase: test                 # case family: 'train', 'val' or 'test' (held-out cases)
    first_case: 0               # case id of the first episode; episode i runs case first_case + i
    episodes: 1                 # number of episodes to run before the node exits (code 0)
    lockstep: false             # step as soon as the command answering the current state arrives (else step on a
                                # wall timer, see real_time_factor)
    real_time_factor: 1.0       # sim seconds per wall second when lockstep is false
    cmd_timeout: 1.0            # lockstep: wall seconds to wait for a command before stepping with zero velocity;
                                # otherwise: sim seconds after which a command is stale (robot stops)
    wait_for_subscribers: 1     # before the first step, wait until /odom and /humans (or, with publish_detections,
                                # people_detections) each have this many matched subscribers (and, in lockstep,
                                # /cmd_vel a publisher); 0 = at once
    startup_timeout: 0.0        # wall seconds to wait for those subscribers before giving up (exit code 1); 0 waits
                                # forever
    publish_markers: true       # publish the RViz MarkerArray on crowd_sim/markers
    marker_period: 0.1          # wall seconds between two MarkerArrays at least (display only: a fast lockstep run
                                # need not build one per state, RViz cannot show them), and one for the first and
                                # the last state of every episode; 0 = one per state. Nothing is built while
                                # crowd_sim/markers has no subscriber
    frame_id: map               # world frame of the humans, the goal and the markers
    odom_frame_id: odom         # frame of the odometry pose (identical to the world frame here)
    base_frame_id: base_link    # the robot's body frame (odometry child frame, cmd_vel frame)
    exit_flush_timeout: 10.0    # wall seconds the node waits, after its last episode, until every reliable
                                # subscriber has acknowledged what it published, before it exits: a reader that lags
                                # (a recorder on a loaded machine) still gets the last states and reports, which
                                # nobody can resend once the node is gone; 0 = exit at once
    enable_stamped_cmd_vel: false  # read /cmd_vel as geometry_msgs/TwistStamped (a planner with
                                   # enable_stamped_cmd_vel)
    publish_detections: false   # also publish what a people detector would see on people_detections
                                # (geometry_msgs/PoseArray in sensor_frame_id): positions with detection_noise,
                                # detection_miss_rate and detection_false_rate
    detection_noise: 0.05       # detections' Gaussian position noise per axis, m
    detection_miss_rate: 0.1    # probability that a person is not detected in a frame
    detection_false_rate: 0.0   # expected false detections per frame (within 5 m of the robot)
    detection_seed: 0           # seeds the detections' noise (each episode: its own stream from this seed and its
                                # case id)
    sensor_frame_id: base_laser  # frame of the detections: the sensor, mounted at (sensor_x, sensor_y, sensor_yaw)
                                 # in the body frame
    sensor_x: 0.0               # m
    sensor_y: 0.0               # m
    sensor_yaw: 0.0             # rad
    sim: ""                     # simulator settings 'KEY=VALUE;KEY=VALUE' (crowd_sim_node.config.SimConfig fields,
                                # reward.X, orca.X), as `sg-dqn-nav evaluate --sim`, e.g.
                                # 'timeout_rule=time_limit;reward.goal_radius=0.2'; '' = the scenario's defaults
