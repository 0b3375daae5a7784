"""Policy inference from shipped checkpoints, torch or ONNX Runtime (layer: policy)."""

from switch_app.policy.policy import Policy as Policy
from switch_app.policy.policy import PolicyError as PolicyError
from switch_app.policy.policy import onnx_metadata as onnx_metadata
from switch_app.policy.policy import set_scheduler_settings as set_scheduler_settings
