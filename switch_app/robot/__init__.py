"""Unitree G1 model facts, MjSpec build and balance-corrected standing (layer: robot)."""

from switch_app.robot.g1 import RobotCfg as RobotCfg
from switch_app.robot.g1 import build_spec as build_spec
from switch_app.robot.g1 import default_qpos as default_qpos
from switch_app.robot.g1 import load_model as load_model
from switch_app.robot.g1 import robot_cfg as robot_cfg
from switch_app.robot.stand import StandCfg as StandCfg
from switch_app.robot.stand import StandController as StandController
