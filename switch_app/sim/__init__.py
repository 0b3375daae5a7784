"""Batched MuJoCo whole-body tracking env, its rewards, observations and prior (layer: sim)."""

from switch_app.sim.env import EnvCfg as EnvCfg
from switch_app.sim.env import TerminationCfg as TerminationCfg
from switch_app.sim.env import TrackingEnv as TrackingEnv
from switch_app.sim.observations import ObsCfg as ObsCfg
from switch_app.sim.prior import BalancePriorCfg as BalancePriorCfg
from switch_app.sim.rewards import RewardCfg as RewardCfg
from switch_app.sim.rewards import RewardTerm as RewardTerm
from switch_app.sim.state import RobotState as RobotState
