"""The instructor dashboard: the lambda / sigma / sigma2 explorers and the trained agents on one page.

    make dashboard          # Voilà on 127.0.0.1 serving notebooks/dashboard.ipynb (no code cells shown)

    from cgm_lite.view.dashboard import Dashboard
    Dashboard()             # the same page inside a notebook

Built only from the library: ``load_dataset`` (a dataset missing from the cache is generated, with the
stage shown), ``fit_value`` / ``relabel`` / ``fit_predictor`` (the advantage stage of the lesson preset on
``size`` transitions), the three explorers of :mod:`cgm_lite.view.widgets`, and for the rollout panel a
checkpoint's agent, ``evaluate`` (one episode, its normalised score), an off-screen MuJoCo video and the
meshcat view. Long actions after the page is up (another dataset, an episode) run in a background thread
with a progress bar and a status line, so the page stays live; the controls are disabled meanwhile and a
click that still arrives is ignored and said so. The first dataset is loaded before the page shows
(Voilà shows its spinner meanwhile).
"""
from __future__ import annotations

import tempfile
import threading
import time
from html import escape
from pathlib import Path

import ipywidgets as w
import numpy as np

from cgm_lite.config import preset
from cgm_lite.data.regenerated import NAMES, ROOT, cache_path, load_dataset, recipe
from cgm_lite.experiments.pipeline import EVAL_SEED, load_agent
from cgm_lite.experiments.rollout import evaluate, make_env
from cgm_lite.view import meshcat_view, render
from cgm_lite.view.widgets import explorer_data, explorers

CHECKPOINTS = ROOT / "data" / "checkpoints"
STYLE = """<style>
.cgm-dash { font-size: 17px; } .cgm-dash .widget-label, .cgm-dash .widget-readout,
.cgm-dash .widget-dropdown select, .cgm-dash button { font-size: 16px; }
.cgm-dash h2 { margin: 4px 0; }
</style>"""


def shipped_checkpoints(root: Path = CHECKPOINTS) -> dict[str, Path]:
    """{"hopper-medium-replay / cgm": path} of every checkpoint under ``root`` (dataset/algo/checkpoint.pt)."""
    return {f"{p.parent.parent.name} / {p.parent.name}": p for p in sorted(Path(root).glob("*/*/checkpoint.pt"))}


def agent_for(dataset: str, labels) -> str | None:
    """The agent the rollout panel offers first for ``dataset``: its CGM checkpoint, else its first one, else
    None (no checkpoint of that dataset is shipped: the choice stays as it was)."""
    mine = [label for label in labels if label.startswith(f"{dataset} / ")]
    return f"{dataset} / cgm" if f"{dataset} / cgm" in mine else (mine[0] if mine else None)


class Dashboard:
    """One page: a dataset chooser with its card, the three explorers in tabs, and a rollout panel."""

    def __init__(self, dataset: str = "hopper-medium-replay", size: int = 30_000,
                 checkpoints: Path = CHECKPOINTS, episode_seed: int = EVAL_SEED):
        self.size, self.episode_seed = size, episode_seed
        self.checkpoints = shipped_checkpoints(checkpoints)
        self.busy = threading.Lock()
        self.thread: threading.Thread | None = None
        self.ds = None
        self.datasets = w.Dropdown(options=list(NAMES), value=dataset, description="dataset",
                                   layout=w.Layout(width="420px"))
        self.card = w.HTML()
        self.progress = w.IntProgress(min=0, max=1, layout=w.Layout(width="300px"))
        self.status = w.HTML()
        self.explorers = [w.VBox() for _ in range(3)]
        self.agent_choice = w.Dropdown(options=list(self.checkpoints), description="agent",
                                       layout=w.Layout(width="420px"))
        self.run_button = w.Button(description="Run one episode", button_style="primary",
                                   layout=w.Layout(width="200px"))
        self.score = w.HTML()
        self.video = w.HTML()
        self.scene = w.HTML()
        rollout = w.VBox([w.HTML("One evaluation episode of a trained agent (Alg. 1, testing), reset seed "
                                 f"{episode_seed}: its normalised score, a video and the 3-D view."),
                          w.HBox([self.agent_choice, self.run_button]), self.score,
                          w.HBox([self.video, self.scene])])
        self.tabs = w.Tab(children=[*self.explorers, rollout])
        for i, title in enumerate(("λ: GAE labels (Eq. 6)", "σ: the expectile (Eq. 4)",
                                   "σ2: the predictor c(s) (Eq. 7)", "agents: a rollout")):
            self.tabs.set_title(i, title)
        self.page = w.VBox([w.HTML(STYLE + "<h2>CGM workbook: the instructor's page</h2>"),
                            w.HBox([self.datasets, self.progress, self.status]), self.card, self.tabs])
        self.page.add_class("cgm-dash")
        self.loaded: str | None = None  # the dataset the explorers show
        self.datasets.observe(self._on_dataset, names="value")
        self.run_button.on_click(lambda _: self.start(self.run_episode))
        self.load(dataset)  # the first dataset before the page shows

    # -- long actions
    def start(self, fn, *args) -> bool:
        """Run ``fn`` in a background thread unless one runs already (then the click is ignored). The
        controls are disabled while it runs."""
        if not self.busy.acquire(blocking=False):
            self.say("busy: the current action is still running; that click was ignored")
            return False
        self.datasets.disabled = self.run_button.disabled = self.agent_choice.disabled = True

        def work():
            try:
                fn(*args)
            except Exception as e:  # noqa: BLE001 - shown in the page, the page stays usable
                self.say(f"<b>error</b>: {escape(str(e))}")
            finally:
                self.datasets.disabled = self.run_button.disabled = self.agent_choice.disabled = False
                self.busy.release()
        self.thread = threading.Thread(target=work, daemon=True)
        self.thread.start()
        return True

    def say(self, text: str) -> None:
        self.status.value = text

    def step(self, i: int, n: int, text: str) -> None:
        self.progress.max, self.progress.value = n, i
        self.say(text)

    def _on_dataset(self, change) -> None:
        if change["new"] == self.loaded:
            return
        if not self.start(self.load, change["new"]):
            self.datasets.value = self.loaded  # the chooser keeps saying what the page shows

    # -- the dataset and the explorers
    def load(self, name: str) -> None:
        """Load (or generate) ``name`` at ``size`` transitions, fit V and c(s), rebuild the explorers."""
        cached = cache_path(name, self.size, 0).exists()
        n = sum(k for _, k in recipe(name, self.size, 0)["segments"])
        self.step(0, 5, f"{name}: " + ("loading" if cached else f"generating {n:,} transitions (first use)"))
        ds = load_dataset(name, size=self.size, progress=False)
        cfg = preset("lesson")
        data = explorer_data(ds, cfg, lambda i, n, text: self.step(i, n, f"{name}: {text}"))
        lam, sigma, sigma2 = explorers(data, cfg)
        texts = ("λ mixes the one-step TD error (λ = 0) and the Monte-Carlo advantage (λ = 1): left, the labels "
                 "along one episode; right, their bias² and variance over the whole dataset.",
                 "σ tilts the squared loss: the σ-expectile of the episodes' first-state returns walks from "
                 "their mean (σ = 0.5) to their maximum (σ → 1). V uses σ = 0.5 here.",
                 "c(s) is the σ2-expectile of the advantage labels given the state: per bin of V(s) (exact) "
                 "and the fitted predictor (dotted).")
        for box, ex, text in zip(self.explorers, (lam, sigma, sigma2), texts):
            box.children = [w.HTML(text), ex.widget]
        self.lam, self.sigma, self.sigma2 = lam, sigma, sigma2
        self.ds, self.loaded = ds, name
        self.card.value = (f"<b>{name}</b> ({ds.env_id}): {len(ds):,} transitions, {len(ds.episode_slices()):,} episodes, "
                           f"mean episode return {float(np.mean(ds.episode_returns())):.1f}; V, GAE and c(s) with "
                           "the lesson preset")
        pick = agent_for(name, self.checkpoints)
        if pick is not None and not str(self.agent_choice.value).startswith(f"{name} / "):
            self.agent_choice.value = pick  # an agent of the chosen dataset, not the first in the list
        self.step(5, 5, f"{name}: ready")

    # -- the rollout panel
    def run_episode(self) -> None:
        """One evaluation episode of the chosen checkpoint: score, video, meshcat view."""
        if not self.checkpoints:
            self.say("no checkpoint under data/checkpoints/")
            return
        choice = self.agent_choice.value  # read once: the label of everything below
        agent = load_agent(self.checkpoints[choice])
        if self.ds is not None and agent.env_id != self.ds.env_id:
            self.say(f"<b>{escape(choice)}</b> acts in {agent.env_id}, the chosen dataset {escape(str(self.loaded))} "
                     f"is {self.ds.env_id}: choose a dataset of {agent.env_id} (or another agent)")
            return
        self.step(0, 3, f"{choice}: running one episode")
        t0 = time.time()
        res = evaluate(agent, episodes=1, seed=self.episode_seed, record_states=True)
        self.score.value = (f"<b>{escape(choice)}</b>: normalised score <b>{res.normalized[0]:.1f}</b> (return "
                            f"{res.returns[0]:.1f}, {int(res.lengths[0])} steps, {time.time() - t0:.1f} s)")
        qpos = res.qpos[0]
        env = make_env(agent.env_id)
        try:
            sim, camera = render.mujoco_env(env)
            model, fps = sim.model, 0.5 / sim.dt  # every 2nd state, in real time
            with tempfile.TemporaryDirectory(prefix="cgm-dashboard-") as tmp:  # the page embeds both files
                out = Path(tmp)
                self.step(1, 3, f"{choice}: rendering the video")
                if render.available():
                    frames = render.render_states(model, qpos[::2], width=400, height=300, **camera)
                    video = render.save_video(frames, out / "rollout.mp4", fps=max(1, round(fps)))
                    self.video.value = render.show_video(video, width=400)._repr_html_()
                else:
                    self.video.value = "video unavailable here (no off-screen OpenGL): see `python -m cgm_lite doctor`"
                self.step(2, 3, f"{choice}: building the 3-D view")
                page = meshcat_view.export_html(model, qpos[::2], out / "scene.html", fps=fps)
                self.scene.value = meshcat_view.show(page, height=420).data.replace("width: 100%", "width: 560px", 1)
        finally:
            env.close()
        self.step(3, 3, f"{choice}: done")

    def _ipython_display_(self):
        from IPython.display import display
        display(self.page)
