"""The one list of policy names (no heavy imports: the CLI reads it before anything loads torch)."""

#: Policies trained by ``sg-dqn-nav train`` (``sg_dqn_nav.learners``).
LEARNED_POLICIES = ("sg_dqn", "dueling_dqn")

#: Every policy ``evaluate``, ``table`` and the planner node accept: the learned ones and ORCA.
POLICY_NAMES = LEARNED_POLICIES + ("orca",)
