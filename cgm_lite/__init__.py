"""cgm_lite: the small library behind the CGM workbook, one sub-package per stage of the method.

The sub-packages, in pipeline order (an import only ever points to an earlier one):

    data/         the offline datasets: container, regenerated D4RL-style levels, loaders, behaviour
                  policies, D4RL scores, the observation normaliser
    advantage/    the advantage module (Eq. 2-7): expectile regression, V(s), GAE relabelling, c(s)
    mdi/          the MDI module (Eq. 8-16): windows, ConvFormer, dual attention, decoder, CGM, pre-training
    agents/       the baselines (DT, ACT-style, BC, RvS-R, IQL, CQL) and the one registry of algorithms
    experiments/  training with exact resume, the test-time loop and evaluation, the whole pipeline
    view/         off-screen renders and videos, meshcat 3-D scenes, the lambda / sigma / sigma2 explorers
    exercises/    the checkers of the notebooks' exercises, one module per notebook
    cli/          ``python -m cgm_lite ...``

and four cross-cutting helpers every stage may import: ``config`` (every setting and the two presets),
``utils`` (argument checks, seeding, atomic writes), ``layers`` (the one MLP builder) and ``glbackend``
(MuJoCo's off-screen GL backend, chosen here, before anything imports mujoco).
"""
from cgm_lite import glbackend as _glbackend

_glbackend.configure()  # must run before anything imports mujoco (see cgm_lite/glbackend.py)

__version__ = "0.2.0"
