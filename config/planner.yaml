# planner node (sg_dqn_nav/ros/planner_node.py): the declared defaults, generated from PlannerNodeSettings
# (python -m sg_dqn_nav.ros.config_files --write config). Against the simulator add
#   -p use_sim_time:=true   (and -p lockstep:=true for a lockstep simulator).
planner:
  ros__parameters:
    policy: sg_dqn              # 'sg_dqn' (graph attention + planning), 'dueling_dqn' (trained at d = 0),
                                # 'lm_sarl', 'mp_rgl' (value network + one-step lookahead) or 'orca'
    model: ""                   # checkpoint of a learned policy; '' = the policy's shipped model of the scenario
    scenario: simple            # scenario the model was trained for: 'simple' or 'complex'
    planning_depth: -1          # SG-DQN planning depth d; -1 = the policy's default (sg_dqn 1, dueling_dqn 0)
    planning_width: 10          # SG-DQN planning width k (actions expanded per level)
    robot_kinematics: holonomic  # 'holonomic' (cmd_vel linear.x, linear.y) or 'unicycle' (a differential-drive
                                 # base: linear.x and angular.z); a model trained for another robot is refused
    rotation_constraint: 3.141592653589793  # unicycle: the largest turn in one control step, rad (the model's)
    enable_stamped_cmd_vel: false  # publish /cmd_vel as geometry_msgs/TwistStamped (Nav2's name; what Jazzy's
                                   # diff_drive_controller takes), stamped with the answered state's time and
                                   # base_frame_id; false = Twist (what crowd_sim and the recorder read)
    base_frame_id: base_link    # the robot's body frame: the frame of the stamped commands
    people_input: cloud         # 'cloud': the crowd from /humans (sensor_msgs/PointCloud2 x, y, vx, vy, radius, id
                                # in the odometry frame); 'detections': people from people_detections
                                # (geometry_msgs/PoseArray, positions only, in a sensor frame or a world frame),
                                # tracked into the crowd (sg_dqn_nav.tracking: ids, velocities, births and deaths)
    sensor_x: 0.0               # detections: the sensor's mount in the body frame, m (used when the detections'
                                # frame is not map / odom)
    sensor_y: 0.0               # m
    sensor_yaw: 0.0             # rad
    person_radius: 0.3          # detections: the radius given to every tracked person, m
    robot_radius: 0.3           # robot radius, m
    v_pref: 1.0                 # robot preferred (and top) speed, m/s
    state_timeout: 0.5          # wall seconds without a new state after which a zero Twist is published
    goal_tolerance: 0.3         # distance to the goal under which the command is zero, m
    lockstep: false             # answer states only (no control timer, no watchdog zeros): for a lockstep simulator
    threads: 1                  # torch intra-op threads for the learned policies (one small decision per step)
    autostart: true             # configure and activate at start-up (a plain node, `ros2 run sg_dqn_nav planner`);
                                # false = wait in the unconfigured state for a lifecycle manager (~/change_state:
                                # configure, activate, deactivate, cleanup)
    require_policy: true        # exit at start-up (code 2, one line) when the policy or its model cannot be loaded:
                                # a robot must not run a planner that is not there; false = stay up, publish zero
                                # velocity
