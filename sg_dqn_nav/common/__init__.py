"""The floor every method stands on; it imports only the simulator (``crowd_sim_node``).

- ``registry``: the one table of methods and the names derived from it (torch-free);
- ``settings``: the methods' torch-free settings (``PlannerConfig``, the Q network forms, renamed settings);
- ``policy``: the policy protocol, state validation and the episode frame;
- ``layers``: seed-stacked layers; ``optim``: ``SeedAdam``; ``learner``: the learner skeleton and the model loss;
- ``successors``: one lookahead step of candidate actions; ``decision``: the traced world-frame decision;
- ``checkpoint``: the checkpoint format and reader, the shipped models.
"""
