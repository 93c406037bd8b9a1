# crowd_sim node (sg_dqn_nav/ros/sim_node.py): the declared defaults. Use with
#   crowd_sim --ros-args --params-file config/crowd_sim.yaml -p episodes:=20
# (-p after the file overrides it). Times: s; the node itself never uses sim time (it is the clock).
crowd_sim:
  ros__parameters:
    scenario: simple            # simple = 5 circle-crossing humans; complex = +5 square-crossing
    phase: test                 # train / val / test (held-out) case family
    first_case: 0               # episode i runs case first_case + i
    episodes: 1                 # the node exits (code 0) after this many episodes
    lockstep: false             # true: step as soon as the command answering the state arrives
    real_time_factor: 1.0       # lockstep false: one 0.25 s step every 0.25 / real_time_factor wall s
    cmd_timeout: 1.0            # lockstep: wall s to wait for a command; else: sim s until a command is stale
    wait_for_subscribers: 1     # start when /odom and /humans each have this many subscribers
                                # (and, in lockstep, /cmd_vel a publisher); 0 = at once
    startup_timeout: 0.0        # give up (exit 1) after this many wall s of waiting; 0 = forever
    publish_markers: true       # RViz MarkerArray on /crowd_sim/markers
    frame_id: map               # world frame (humans, goal, markers)
    odom_frame_id: odom         # odometry frame, identical to map here
    base_frame_id: base_link    # robot body frame (odometry child frame and cmd_vel frame)
    sim: ""                     # simulator settings "KEY=VALUE;KEY=VALUE" (SimConfig fields, reward.X, orca.X),
                                # e.g. "timeout_rule=time_limit;reward.goal_radius=0.2"; "" = the scenario's
