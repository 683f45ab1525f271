"""The OT reward framework of Section 3 (Figure 1, Table 1) and its presets.

```python
rewarder = make_rewarder("otil", demos)          # demos: list of (T_i, d)
rewards = rewarder(agent_obs)                    # (T,) float32
rewarder.last_info                               # chosen demos, costs, solver diagnostics
```
"""

from otil.rewards.aggregate import AGGREGATES, aggregate, concat_demos
from otil.rewards.costs import COSTS, cosine, euclidean, sqeuclidean
from otil.rewards.errors import RewarderInputError
from otil.rewards.preprocess import PREPROCESSORS, Preprocessor, make_preprocessor
from otil.rewards.presets import OVERRIDES, PAPER_PRESETS, PRESETS, SCALES, make_rewarder, preset_defaults, resolve_config
from otil.rewards.config import GROMOV_SOLVERS, SOLVERS, RewarderConfig
from otil.rewards.rewarder import Rewarder
from otil.rewards.squash import SQUASHES, squash

__all__ = [
    "AGGREGATES", "COSTS", "GROMOV_SOLVERS", "OVERRIDES", "PAPER_PRESETS", "PREPROCESSORS", "PRESETS", "SCALES", "SOLVERS",
    "SQUASHES", "Preprocessor", "Rewarder", "RewarderConfig", "RewarderInputError", "aggregate", "concat_demos",
    "cosine", "euclidean", "make_preprocessor", "make_rewarder", "preset_defaults", "resolve_config", "sqeuclidean", "squash",
]
