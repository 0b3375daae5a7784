"""PPO training of the whole-body tracking policy with the paper's curricula (layer: train)."""

from switch_app.train.checkpoint import CheckpointError as CheckpointError
from switch_app.train.checkpoint import load_checkpoint as load_checkpoint
from switch_app.train.checkpoint import save_checkpoint as save_checkpoint
from switch_app.train.config import PRESETS as PRESETS
from switch_app.train.config import AblationCfg as AblationCfg
from switch_app.train.config import PpoCfg as PpoCfg
from switch_app.train.config import TrainConfig as TrainConfig
from switch_app.train.config import with_control_rate as with_control_rate
from switch_app.train.curriculum import CurriculumCfg as CurriculumCfg
from switch_app.train.curriculum import curriculum_values as curriculum_values
from switch_app.train.runner import Runner as Runner
from switch_app.train.sampling import AdaptiveTrajectorySampler as AdaptiveTrajectorySampler
from switch_app.train.sampling import SamplingCfg as SamplingCfg
from switch_app.train.sampling import edges_from_graph as edges_from_graph
from switch_app.train.sampling import nearest_pose_edges as nearest_pose_edges
from switch_app.train.vecenv import TrackingVecEnv as TrackingVecEnv
