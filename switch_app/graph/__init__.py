"""Skill graph over a motion library: build, cache, plan, sample (layer: graph).

Import only switch_app.motion, switch_app.robot and switch_app.paths from here (import-linter).
"""

from switch_app.graph.build import build_graph as build_graph
from switch_app.graph.build import cross_skill_neighbours as cross_skill_neighbours
from switch_app.graph.cache import GraphCacheError as GraphCacheError
from switch_app.graph.cache import GraphCacheWarning as GraphCacheWarning
from switch_app.graph.cache import graph_key as graph_key
from switch_app.graph.cache import load_graph as load_graph
from switch_app.graph.cache import load_or_build as load_or_build
from switch_app.graph.cache import save_graph as save_graph
from switch_app.graph.config import GraphCfg as GraphCfg
from switch_app.graph.costs import hop_cost as hop_cost
from switch_app.graph.costs import num_buffer_nodes as num_buffer_nodes
from switch_app.graph.entry import Candidates as Candidates
from switch_app.graph.entry import EntryIndex as EntryIndex
from switch_app.graph.features import StateFeaturizer as StateFeaturizer
from switch_app.graph.features import clip_features as clip_features
from switch_app.graph.features import feature_distance as feature_distance
from switch_app.graph.features import library_features as library_features
from switch_app.graph.features import robot_state_features as robot_state_features
from switch_app.graph.planners import PLANNERS as PLANNERS
from switch_app.graph.planners import GraphSearchPlanner as GraphSearchPlanner
from switch_app.graph.planners import NearestNeighbourPlanner as NearestNeighbourPlanner
from switch_app.graph.planners import Plan as Plan
from switch_app.graph.planners import PlannedPath as PlannedPath
from switch_app.graph.planners import Planner as Planner
from switch_app.graph.planners import PlannerCfg as PlannerCfg
from switch_app.graph.planners import Segment as Segment
from switch_app.graph.planners import TargetSet as TargetSet
from switch_app.graph.planners import ValueTable as ValueTable
from switch_app.graph.planners import commandable_skills as commandable_skills
from switch_app.graph.planners import compute_values as compute_values
from switch_app.graph.planners import make_entry_index as make_entry_index
from switch_app.graph.planners import make_planner as make_planner
from switch_app.graph.planners import path_usage as path_usage
from switch_app.graph.planners import reconstruct_path as reconstruct_path
from switch_app.graph.planners import target_prefix as target_prefix
from switch_app.graph.sampling import AugmentedTrajectory as AugmentedTrajectory
from switch_app.graph.sampling import augmented_trajectory as augmented_trajectory
from switch_app.graph.sampling import sample_augmented_trajectories as sample_augmented_trajectories
from switch_app.graph.skill_graph import SkillGraph as SkillGraph
from switch_app.graph.skill_graph import make_graph as make_graph
