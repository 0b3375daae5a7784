"""Online skill scheduler: entry check, planners, e-stop and recovery (layer: scheduler).

Import only switch_app.graph, .reference, .motion, .robot and .paths from here (import-linter);
the runtime that owns MuJoCo and the policy lives in switch_app.eval.
"""

from switch_app.scheduler.config import SchedulerCfg as SchedulerCfg
from switch_app.scheduler.config import make_planner_cfg as make_planner_cfg
from switch_app.scheduler.entry import EntryDecision as EntryDecision
from switch_app.scheduler.entry import gather_candidates as gather_candidates
from switch_app.scheduler.entry import select_entry as select_entry
from switch_app.scheduler.intents import EStop as EStop
from switch_app.scheduler.intents import Intent as Intent
from switch_app.scheduler.intents import Release as Release
from switch_app.scheduler.intents import RequestSkill as RequestSkill
from switch_app.scheduler.intents import SetPlanner as SetPlanner
from switch_app.scheduler.planning import EntryPlanner as EntryPlanner
from switch_app.scheduler.planning import PlanRequest as PlanRequest
from switch_app.scheduler.planning import PlanResult as PlanResult
from switch_app.scheduler.safety import EStopState as EStopState
from switch_app.scheduler.safety import is_stationary as is_stationary
from switch_app.scheduler.scheduler import MODES as MODES
from switch_app.scheduler.scheduler import OnlineScheduler as OnlineScheduler
from switch_app.scheduler.track import Track as Track
from switch_app.scheduler.track import build_track as build_track
from switch_app.scheduler.track import describe_track as describe_track
