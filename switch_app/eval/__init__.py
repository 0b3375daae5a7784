"""Evaluation and deployment runtime: Runtime, trial plans, metrics, reports (layer: eval).

Import only layers below (train, scheduler, sim, policy, reference, graph, motion, robot).
"""

from switch_app.eval.levels import LEVELS as LEVELS
from switch_app.eval.levels import PushCfg as PushCfg
from switch_app.eval.levels import PushEvent as PushEvent
from switch_app.eval.levels import PushRecoveryCfg as PushRecoveryCfg
from switch_app.eval.levels import TrialPlan as TrialPlan
from switch_app.eval.levels import make_plans as make_plans
from switch_app.eval.levels import make_push_recovery_plans as make_push_recovery_plans
from switch_app.eval.levels import parse_levels as parse_levels
from switch_app.eval.metrics import FAIL_THRESHOLD as FAIL_THRESHOLD
from switch_app.eval.metrics import METRIC_NAMES as METRIC_NAMES
from switch_app.eval.metrics import TrackingTrace as TrackingTrace
from switch_app.eval.metrics import first_failure as first_failure
from switch_app.eval.metrics import g_mpbpe as g_mpbpe
from switch_app.eval.metrics import max_reward as max_reward
from switch_app.eval.metrics import mpbae as mpbae
from switch_app.eval.metrics import mpbpe as mpbpe
from switch_app.eval.metrics import mpbve as mpbve
from switch_app.eval.metrics import mpjpe as mpjpe
from switch_app.eval.metrics import mpjve as mpjve
from switch_app.eval.metrics import normalised_reward as normalised_reward
from switch_app.eval.metrics import per_frame_errors as per_frame_errors
from switch_app.eval.metrics import trace_sums as trace_sums
from switch_app.eval.report import LevelSummary as LevelSummary
from switch_app.eval.report import RecoverySummary as RecoverySummary
from switch_app.eval.report import markdown_table as markdown_table
from switch_app.eval.report import recovery_table as recovery_table
from switch_app.eval.report import summarise as summarise
from switch_app.eval.report import summarise_recovery as summarise_recovery
from switch_app.eval.runtime import Command as Command
from switch_app.eval.runtime import EStop as EStop
from switch_app.eval.runtime import Push as Push
from switch_app.eval.runtime import Release as Release
from switch_app.eval.runtime import Reset as Reset
from switch_app.eval.runtime import Runtime as Runtime
from switch_app.eval.runtime import RuntimeCfg as RuntimeCfg
from switch_app.eval.runtime import SetPlanner as SetPlanner
from switch_app.eval.runtime import SwitchSkill as SwitchSkill
from switch_app.eval.trials import PolicySpec as PolicySpec
from switch_app.eval.trials import TrialCfg as TrialCfg
from switch_app.eval.trials import TrialResult as TrialResult
from switch_app.eval.trials import TrialTask as TrialTask
from switch_app.eval.trials import run_tasks as run_tasks
