"""cgm_lite: the small library behind the CGM workbook (one module per idea of the paper).

Pipeline order (no import goes backwards):
    data -> scores -> value / gae / predictor -> convformer / dual_attention / decoder / cgm, baselines
    -> pretrain -> train -> rollout -> render / meshcat_view -> widgets
"""
from cgm_lite import glbackend as _glbackend

_glbackend.configure()  # must run before anything imports mujoco (see cgm_lite/glbackend.py)

__version__ = "0.1.0"
