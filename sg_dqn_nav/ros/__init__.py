"""The ROS wing of sg_dqn_nav: every node (``crowd_sim`` in :mod:`.sim_node`, planner, recorder, player), the
demo bring-up, and all bag I/O (:mod:`.bags`, :mod:`.bag_training`).

Importing this package does not import rclpy; each node module does. The message conversions are in
:mod:`msg_adapters`; the core (:mod:`crowd_sim_node`, the rest of :mod:`sg_dqn_nav`) never imports either.
"""
