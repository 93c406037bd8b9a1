# planner node (sg_dqn_nav/ros/planner_node.py): the declared defaults. Against the simulator add
#   -p use_sim_time:=true   (and -p lockstep:=true for a lockstep simulator).
planner:
  ros__parameters:
    policy: sg_dqn              # sg_dqn / dueling_dqn / orca
    model: ""                   # checkpoint; "" = the shipped model of the scenario
    scenario: simple            # the scenario the model was trained for
    planning_depth: -1          # SG-DQN depth d; -1 = policy default (sg_dqn 1, dueling_dqn 0)
    planning_width: 10          # SG-DQN width k
    robot_radius: 0.3           # m
    v_pref: 1.0                 # m/s, also the top speed
    state_timeout: 0.5          # wall s without a new state -> zero velocity
    goal_tolerance: 0.3         # m; zero velocity closer than this to the goal
    lockstep: false             # true: answer states only (no control timer, no watchdog zeros)
    threads: 1                  # torch intra-op threads for sg_dqn / dueling_dqn
    require_policy: true        # exit at start-up (code 2) if the policy/model cannot be loaded
