"""The one list of policy names (no heavy imports: the CLI reads it before anything loads torch)."""

#: Policies trained by ``sg-dqn-nav train`` (``sg_dqn_nav.learners``): SG-DQN, the dueling DQN (trained at
#: planning depth 0) and the value-network baselines LM-SARL and MP-RGL-Onestep (``sg_dqn_nav.value_baselines``).
LEARNED_POLICIES = ("sg_dqn", "dueling_dqn", "lm_sarl", "mp_rgl")

#: The learned policies whose network is a value V(s) with a one-step lookahead (the others learn Q).
VALUE_POLICIES = ("lm_sarl", "mp_rgl")

#: The methods of the paper's Tables I/II, in its order.
TABLE_POLICIES = ("orca", "lm_sarl", "mp_rgl", "dueling_dqn", "sg_dqn")

#: Every policy ``evaluate``, ``table`` and the planner node accept: the learned ones and ORCA.
POLICY_NAMES = LEARNED_POLICIES + ("orca",)

#: How figures name the methods (the paper's names).
METHOD_LABELS = {"orca": "ORCA", "lm_sarl": "LM-SARL", "mp_rgl": "MP-RGL-Onestep", "dueling_dqn": "dueling DQN",
                 "sg_dqn": "SG-DQN"}
