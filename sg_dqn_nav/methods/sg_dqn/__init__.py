"""SG-DQN (paper §III): a dueling Q network on a graph-attention encoding of the crowd, an environment model of the
humans trained jointly, and the online rollout planner that refines Q with it (Eq. 12).

- ``networks``: the graph encoder, the dueling Q head, the environment model (``ModelConfig``);
- ``planner``: the rollout planner, batched over states and candidates;
- ``policy``: the checkpoint and the policy object (``make_policy``);
- ``learner``: Q-learning with the model's loss (``Learner``).
"""
from .learner import SGDQNLearner as Learner
from .policy import make_policy

__all__ = ["Learner", "make_policy"]
