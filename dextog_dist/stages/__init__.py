"""The engine's stages, each implemented once: the CLI, the loop's roles, ``amplify`` and the
evaluation all call these.

* ``synthesize``: analytic (or task-guided) grasps for one object, then the lift test;
* ``rule_filter``: a task's rule over task-agnostic grasps -> rule records;
* ``generate``: DexDiffu samples with the run's sampling settings -> refinement -> the task's
  rule and the collision filter, with their metrics;
* ``verify``: task success in DexTOG-v1 by a PPO policy or the scripted controller.
"""

from dextog_dist.stages.generation import Generated, generate
from dextog_dist.stages.rules import filter_dataset, rule_filter
from dextog_dist.stages.synthesis import Synthesized, synthesize, synthesize_dataset
from dextog_dist.stages.verification import verdicts, verify

__all__ = ["Generated", "Synthesized", "filter_dataset", "generate", "rule_filter", "synthesize",
           "synthesize_dataset", "verdicts", "verify"]
