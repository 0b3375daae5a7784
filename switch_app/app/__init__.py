"""Switch web app: viser scene, panels, skill-graph view, rerun logging, headless (layer: app).

Import only switch_app.eval and the layers below it from here (import-linter); ``switch-app``
(switch_app.cli.app) wires these together.
"""

from switch_app.app.graph_view import GraphView as GraphView
from switch_app.app.graph_view import GraphViewCfg as GraphViewCfg
from switch_app.app.headless import HeadlessCfg as HeadlessCfg
from switch_app.app.headless import ScriptItem as ScriptItem
from switch_app.app.headless import parse_script as parse_script
from switch_app.app.headless import run_headless as run_headless
from switch_app.app.logging import RerunCfg as RerunCfg
from switch_app.app.logging import RerunLogger as RerunLogger
from switch_app.app.logging import read_rrd as read_rrd
from switch_app.app.scene import RobotScene as RobotScene
from switch_app.app.scene import SceneCfg as SceneCfg
from switch_app.app.server import App as App
from switch_app.app.server import ServerCfg as ServerCfg
from switch_app.app.session import Session as Session
from switch_app.app.session import SessionCfg as SessionCfg
