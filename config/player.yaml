# player node (sg_dqn_nav/ros/player_node.py): the declared defaults, generated from PlayerSettings
# (python -m sg_dqn_nav.ros.config_files --write config); set bag:=<folder>.
player:
  ros__parameters:
    bag: ""                     # the bag folder to play (required)
    rate: 1.0                   # bag seconds per wall second; 0 = as fast as possible
    clock: true                 # publish /clock from the bag times (a recorded /clock is then skipped)
    topics: [""]                # topics to play (resolved names as recorded); [''] = all
    delay: 0.0                  # wall seconds to wait before playing (after the subscribers)
    wait_for_subscribers: 0     # wait until the publishers have this many matched subscriptions in total before
                                # playing
