"""Every setting of the workbook in one page: one dataclass per stage, one preset name for all of them.

    from cgm_lite.config import preset
    cfg = preset("lesson")                 # a RunConfig: .value .gae .predictor .model .mlp .iql .cql .train
    fit = fit_value(dataset, cfg.value)    # each stage takes its config whole

Each field is commented once, here, where it is defined; ``python -m cgm_lite train --help`` shows
these comments (the flags are built from the fields by :mod:`cgm_lite.cli.flags`).

Defaults are the published settings (the ``paper`` preset); ``lesson`` lists only what it changes:
- ``paper``: the settings the paper reports (batch 64, context 20, dropout 0.1, lr 1e-4, 10k warm-up
  steps, grad-norm clip 0.25, weight decay 1e-4, betas (0.9, 0.999), 300k updates) and, for the
  advantage module ("as in ACT", Gao et al. AAAI 2024), ACT's settings. The paper's Table 2 (the MDI
  layer sizes) is missing from our copy of the text, so the model takes ACT's transformer actor size:
  embedding 128, 2 layers, 2 heads. The convolution window 6 is Decision ConvFormer's (Kim et al. 2024).
- ``lesson``: minutes on a 2-core CPU (notebooks, the grid): a 64-wide, 1-layer model, a larger learning
  rate with a short warm-up, and value / predictor fits that converge in seconds.

This module imports no torch (reading or printing a config does not wait for it).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace

from cgm_lite.utils import check_arg, check_precision

# Ablation II of the paper (Fig. 7, Table 7): the letter -> what changes in the MDI module.
ABLATIONS: dict[str, str] = {
    "a": "ConvFormer -> plain convolution module (conv block + residual, no LayerNorm, no FFN)",
    "b": "ConvFormer -> DT-style causal self-attention block (per modality)",
    "c": "dual Transformer -> DT (one causal Transformer over the interleaved s1, a1, ..., sN, aN)",
    "d": "no ConvFormer (embeddings go straight into the dual Transformer)",
    "e": "no dual Transformer (the ConvFormer outputs go straight to the decoder)",
    "f": "decoder MLP -> DT-style causal Transformer over (AE_hat_1, H_S_1, ..., AE_hat_N, H_S_N)",
}
CONDITIONINGS = ("advantage", "rtg", "none")
NORMALIZATIONS = ("act", "none")
SCHEDULES = ("constant", "cosine")  # a learning-rate group's schedule after the warm-up (make_optimizer)


@dataclass(frozen=True)
class ValueConfig:
    """V_psi(s) by expectile regression with a Polyak target (Eq. 4-5); ACT's settings."""
    sigma: float = 0.5                  # sigma1 of the expectile loss: 0.5 fits the mean, -> 1 the maximum
    gamma: float = 0.99                 # discount of the TD target (relabelling uses the same)
    tau: float = 5e-3                   # Polyak rate of the target network (the paper's alpha, Eq. 5)
    steps: int = 200_000                # updates (ACT: ~200k; 400k on hopper-medium-replay)
    batch_size: int = 256               # transitions per update
    lr: float = 3e-4                    # Adam learning rate
    weight_decay: float = 1e-4          # Adam weight decay
    hidden: int = 256                   # width of the MLP's hidden layers
    n_layers: int = 3                   # hidden layers of the MLP (ACT: 3 x 256)
    reward_scale: float | str = "act"   # "act" = 1000 / (max - min episode return), or a positive number

    def __post_init__(self):
        check_arg("sigma", self.sigma, lo=0.0, hi=1.0, lo_open=True, hi_open=True,
                  what="0.5 = mean, -> 1 = maximum")
        check_arg("gamma", self.gamma, lo=0.0, hi=1.0, lo_open=True)
        check_arg("tau", self.tau, lo=0.0, hi=1.0, lo_open=True)
        for name in ("steps", "batch_size", "hidden", "n_layers"):
            check_arg(name, getattr(self, name), integer=True, lo=1)
        check_arg("lr", self.lr, lo=0.0, lo_open=True)
        check_arg("weight_decay", self.weight_decay, lo=0.0)
        if self.reward_scale != "act":
            check_arg("reward_scale", self.reward_scale, lo=0.0, lo_open=True, what="or 'act'")


@dataclass(frozen=True)
class GAEConfig:
    """D^AE: generalised advantage estimates replace the return-to-go labels (Eq. 2-3, 6); ACT's settings."""
    lam: float = 0.0                    # GAE lambda: 0 = one-step TD error (ACT's MuJoCo value), 1 = Monte Carlo
    normalize: str = "act"              # "act": divide by the std of the nonzero advantages, x adv_scale; "none"
    adv_scale: float = 2.0              # ACT's factor after that division

    def __post_init__(self):
        check_arg("lam", self.lam, lo=0.0, hi=1.0)
        check_arg("normalize", self.normalize, choices=NORMALIZATIONS)
        check_arg("adv_scale", self.adv_scale, lo=0.0, lo_open=True)


@dataclass(frozen=True)
class PredictorConfig:
    """c(s), the advantage asked for at test time, by expectile regression (Eq. 7); ACT's settings."""
    sigma2: float = 0.98                # expectile of the AE labels at s: 0.5 = mean, -> 1 = in-sample maximum
    steps: int = 500_000                # updates (ACT: ~500k)
    batch_size: int = 512               # transitions per update
    lr: float = 3e-4                    # Adam learning rate
    weight_decay: float = 5e-4          # Adam weight decay
    hidden: int = 256                   # width of the MLP's hidden layers
    n_layers: int = 3                   # hidden layers of the MLP (ACT: 3 x 256)

    def __post_init__(self):
        check_arg("sigma2", self.sigma2, lo=0.0, hi=1.0, lo_open=True, hi_open=True,
                  what="0.5 = mean, -> 1 = maximum")
        for name in ("steps", "batch_size", "hidden", "n_layers"):
            check_arg(name, getattr(self, name), integer=True, lo=1)
        check_arg("lr", self.lr, lo=0.0, lo_open=True)
        check_arg("weight_decay", self.weight_decay, lo=0.0)


@dataclass(frozen=True)
class MDIConfig:
    """Sizes and switches of the sequence models (CGM Eq. 8-16, and DT / BC at the same width).

    ``obs_dim`` and ``act_dim`` come from the data: a preset leaves them 0 and :meth:`sized` fills them.
    ``pos_base``: the paper prints Eq. 11 with base 1000; we use Vaswani et al.'s 10000 (Eq. 11 otherwise
    copies the standard formula, so 1000 looks like a typo, and 10000 keeps the slowest wavelength far
    above the longest episode, 1000 steps, so episode timesteps never alias). 1000.0 follows the print.
    """
    obs_dim: int = 0                    # observation size (0 = not known yet; see sized())
    act_dim: int = 0                    # action size (0 = not known yet)
    embed_dim: int = 128                # token width (ACT's actor: 128)
    n_layers: int = 2                   # ConvFormer blocks per modality = dual-Transformer blocks = DT blocks
    n_heads: int = 2                    # attention heads
    context: int = 20                   # K, steps per window (the paper: 20)
    dropout: float = 0.1                # dropout everywhere (the paper: 0.1)
    conv_window: int = 6                # L, taps of each causal 1-D convolution (Decision ConvFormer: 6)
    depthwise: bool = True              # one filter per channel (Decision ConvFormer); False: full Conv1d
    ffn_mult: int = 4                   # hidden width of the feed-forward networks = ffn_mult * embed_dim
    pos_base: float = 10000.0           # base of Eq. 11's sinusoids (see the class docstring)
    conditioning: str = "advantage"     # the per-step scalar: "advantage" (CGM), "rtg" (DT, No-AE), "none" (BC)
    cond_scale: float = 1.0             # the scalar is divided by this (DT: returns / 1000; advantages: 1)
    ablation: str | None = None         # None = full CGM; "a".."f" = ablation II (see ABLATIONS)
    max_timestep: int = 1000            # size of DT's learned timestep table (CGM uses sinusoids)
    fast: bool = True                   # CPU speed paths (same numbers, tested; dropout: same distribution,
                                        # cheaper masks); False = the plain equations and torch's dropout

    def __post_init__(self):
        for name in ("obs_dim", "act_dim"):
            check_arg(name, getattr(self, name), integer=True, lo=0)
        for name in ("embed_dim", "n_layers", "n_heads", "context", "conv_window", "ffn_mult", "max_timestep"):
            check_arg(name, getattr(self, name), integer=True, lo=1)
        if self.embed_dim % self.n_heads:
            raise ValueError(f"embed_dim ({self.embed_dim}) must be divisible by n_heads ({self.n_heads})")
        if self.embed_dim % 2:
            raise ValueError(f"embed_dim must be even (sine/cosine pairs of Eq. 11), got {self.embed_dim}")
        check_arg("dropout", self.dropout, lo=0.0, hi=1.0, hi_open=True)
        check_arg("conditioning", self.conditioning, choices=CONDITIONINGS)
        check_arg("cond_scale", self.cond_scale, lo=0.0, lo_open=True)
        check_arg("pos_base", self.pos_base, lo=1.0, lo_open=True)
        if self.ablation is not None:
            check_arg("ablation", self.ablation, choices=tuple(ABLATIONS), what="or None (the full CGM)")

    def sized(self, obs_dim: int, act_dim: int, **overrides) -> "MDIConfig":
        """This config for data with ``obs_dim`` observations and ``act_dim`` actions (and overrides)."""
        return replace(self, obs_dim=obs_dim, act_dim=act_dim, **overrides)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class MLPConfig:
    """The MLP agents (BC, RvS, IQL, CQL): every network is an MLP on z-scored states (CORL's sizes)."""
    obs_dim: int = 0                    # observation size (0 = not known yet; see sized())
    act_dim: int = 0                    # action size (0 = not known yet)
    hidden: int = 256                   # width of the hidden layers (CORL: 256)
    n_layers: int = 2                   # hidden layers of every network (CORL: 2)
    dropout: float = 0.0                # dropout after each hidden layer of the policy

    def __post_init__(self):
        for name in ("obs_dim", "act_dim"):
            check_arg(name, getattr(self, name), integer=True, lo=0)
        check_arg("hidden", self.hidden, integer=True, lo=1)
        check_arg("n_layers", self.n_layers, integer=True, lo=1)
        check_arg("dropout", self.dropout, lo=0.0, hi=1.0, hi_open=True)

    def sized(self, obs_dim: int, act_dim: int, **overrides) -> "MLPConfig":
        return replace(self, obs_dim=obs_dim, act_dim=act_dim, **overrides)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class IQLConfig:
    """Implicit Q-Learning (Kostrikov et al. 2022): the IQL paper's MuJoCo settings (CORL's hopper-medium config
    has the same but for its Polyak rate, 0.001)."""
    expectile: float = 0.7              # IQL's tau: the expectile of Q(s, a) that V(s) fits (same loss as Eq. 4)
    beta: float = 3.0                   # inverse temperature of the advantage weights exp(beta * (Q - V))
    max_weight: float = 100.0           # the weights are clipped here
    gamma: float = 0.99                 # discount
    tau: float = 5e-3                   # Polyak rate of the target Q networks
    reward_scale: float | str = "act"   # rewards x this: "act" = 1000 / (max - min episode return) (IQL's)
    actor_schedule: str = "constant"    # the policy's learning rate: "constant", or "cosine" from train.lr to 0
                                        # over train.steps (the IQL paper's and CORL's, over their 1M steps)

    def __post_init__(self):
        if self.reward_scale != "act":
            check_arg("reward_scale", self.reward_scale, lo=0.0, lo_open=True, what="or 'act'")
        check_arg("actor_schedule", self.actor_schedule, choices=SCHEDULES)
        check_arg("expectile", self.expectile, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
        check_arg("beta", self.beta, lo=0.0)
        check_arg("max_weight", self.max_weight, lo=0.0, lo_open=True)
        check_arg("gamma", self.gamma, lo=0.0, hi=1.0, lo_open=True)
        check_arg("tau", self.tau, lo=0.0, hi=1.0, lo_open=True)


CQL_INITS = ("pytorch", "corl")


@dataclass(frozen=True)
class CQLConfig:
    """Conservative Q-Learning, CQL(H) for continuous actions (Kumar et al. 2020), CORL's MuJoCo settings."""
    alpha: float = 10.0                 # weight of the conservative penalty (CORL's hopper configs: 10)
    n_actions: int = 10                 # actions sampled per state for the log-sum-exp (random, policy at s, s')
    temperature: float = 1.0            # temperature of the log-sum-exp
    gamma: float = 0.99                 # discount
    tau: float = 5e-3                   # Polyak rate of the target Q networks
    policy_lr_scale: float = 0.1        # the actor's (and entropy's) learning rate = train.lr x this (3e-5 / 3e-4)
    reward_scale: float | str = 1.0     # rewards x this ("act" = 1000 / (max - min episode return)); CORL: raw
    init: str = "pytorch"               # "pytorch": PyTorch's default initialisation; "corl": CORL's (cql.init_corl)

    def __post_init__(self):
        check_arg("init", self.init, choices=CQL_INITS)
        if self.reward_scale != "act":
            check_arg("reward_scale", self.reward_scale, lo=0.0, lo_open=True, what="or 'act'")
        check_arg("alpha", self.alpha, lo=0.0)
        check_arg("n_actions", self.n_actions, integer=True, lo=1)
        check_arg("temperature", self.temperature, lo=0.0, lo_open=True)
        check_arg("gamma", self.gamma, lo=0.0, hi=1.0, lo_open=True)
        check_arg("tau", self.tau, lo=0.0, hi=1.0, lo_open=True)
        check_arg("policy_lr_scale", self.policy_lr_scale, lo=0.0, lo_open=True)


@dataclass(frozen=True)
class TrainConfig:
    """The training loop (every algorithm): AdamW, linear warm-up, clipping; the defaults are the paper's
    settings for CGM, and an algorithm's recipe (RECIPES) changes them for the MLP agents."""
    steps: int = 300_000                # updates (the paper: 300k or 500k)
    batch_size: int = 64                # windows per update
    lr: float = 1e-4                    # peak AdamW learning rate
    warmup_steps: int = 10_000          # linear warm-up from lr / warmup_steps to lr
    weight_decay: float = 1e-4          # AdamW weight decay
    betas: tuple[float, float] = (0.9, 0.999)  # AdamW betas
    grad_clip: float | None = 0.25      # gradient-norm clip (None: no clipping)
    bf16: bool | str = False            # bf16 autocast: true, false (fp32) or auto (bf16 where the CPU has bf16 units)
    checkpoint_every: int = 1_000       # updates between resumable checkpoints
    log_every: int = 100                # updates between loss reports on the progress bar

    def __post_init__(self):
        for name in ("steps", "batch_size", "checkpoint_every", "log_every"):
            check_arg(name, getattr(self, name), integer=True, lo=1)
        check_arg("warmup_steps", self.warmup_steps, integer=True, lo=0)
        check_arg("lr", self.lr, lo=0.0, lo_open=True)
        if self.grad_clip is not None:
            check_arg("grad_clip", self.grad_clip, lo=0.0, lo_open=True, what="or None")
        check_arg("weight_decay", self.weight_decay, lo=0.0)
        check_precision(self.bf16)
        if len(tuple(self.betas)) != 2:
            raise ValueError(f"betas must be two numbers in [0, 1), got {self.betas!r}")
        for b in self.betas:
            check_arg("betas", b, lo=0.0, hi=1.0, hi_open=True)
        object.__setattr__(self, "betas", tuple(float(b) for b in self.betas))


# the sections of a RunConfig (its fields after ``preset``), in pipeline order
STAGES = ("value", "gae", "predictor", "model", "mlp", "iql", "cql", "train")


@dataclass(frozen=True)
class RunConfig:
    """All settings of one run: the advantage module (value, gae, predictor), the sequence models (model),
    the MLP agents (mlp, and iql / cql for their own), and the training loop every algorithm uses (train)."""
    preset: str = "paper"               # the preset this config started from (changes are recorded beside it)
    value: ValueConfig = field(default_factory=ValueConfig)
    gae: GAEConfig = field(default_factory=GAEConfig)
    predictor: PredictorConfig = field(default_factory=PredictorConfig)
    model: MDIConfig = field(default_factory=MDIConfig)
    mlp: MLPConfig = field(default_factory=MLPConfig)
    iql: IQLConfig = field(default_factory=IQLConfig)
    cql: CQLConfig = field(default_factory=CQLConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "RunConfig":
        """The inverse of :meth:`to_dict` (what a checkpoint stores); a field this version does not know
        raises ValueError (a checkpoint of another version)."""
        types = {f.name: f.default_factory for f in fields(cls) if f.name in STAGES}
        try:
            return cls(**{k: v for k, v in d.items() if k not in STAGES},
                       **{k: types[k](**d[k]) for k in STAGES if k in d})
        except TypeError as e:
            raise ValueError(f"these settings do not fit this version of cgm_lite ({e})") from None

    def override(self, changes: dict[str, dict]) -> "RunConfig":
        """A copy with ``{"train": {"steps": 100}, ...}`` applied (unknown names raise ValueError)."""
        parts = {}
        for stage, fields_ in changes.items():
            if stage not in STAGES:
                raise ValueError(f"unknown config section {stage!r}; sections: {', '.join(STAGES)}")
            try:
                parts[stage] = replace(getattr(self, stage), **fields_)
            except TypeError as e:
                raise ValueError(f"{stage}: {e}") from None
        return replace(self, **parts)



PRESETS: dict[str, RunConfig] = {
    # the published settings (every default above)
    "paper": RunConfig(),
    # minutes on this CPU. V and c(s): ACT's tau = 5e-3 lags ~1/tau = 200 updates behind, and a few
    # thousand updates leave V far from converged, so the lesson uses a faster target (tau 0.05), lr 1e-3,
    # 128 units and no weight decay (on hopper-medium-replay: corr ~0.9 with the Monte-Carlo returns).
    # 20k updates: the shipped hopper-medium-replay curves (README, "What the curves say") stop rising after
    # ~10-20k updates at this size, and walker2d-medium-replay went from 3.0 at 3k to 67.3 at 20k (issue
    # #18; README, the default run); `train --quick` keeps a few-minute demo (QUICK_STEPS).
    "lesson": RunConfig(
        preset="lesson",
        value=ValueConfig(steps=3000, lr=1e-3, tau=0.05, hidden=128, weight_decay=0.0),
        predictor=PredictorConfig(steps=2000, batch_size=256, lr=1e-3, hidden=128),
        model=MDIConfig(embed_dim=64, n_layers=1),
        train=TrainConfig(steps=20_000, lr=1e-3, warmup_steps=200, checkpoint_every=500),
    ),
}


# The training recipe of the MLP agents (CORL's BC, IQL, CQL): Adam at 3e-4, batches of 256 transitions,
# no warm-up, no weight decay, no clipping (the sequence models' clip of 0.25 starves an MLP).
MLP_TRAIN = {"batch_size": 256, "lr": 3e-4, "warmup_steps": 0, "weight_decay": 0.0, "grad_clip": None}

# The sequence models choose their precision by the CPU (utils.choose_bf16): bf16 autocast where the CPU
# has bf16 units (there a lesson update takes ~0.8x the fp32 time and the hopper-medium-replay learning
# curve matches fp32's within seed noise), fp32 elsewhere (bf16 is emulated there: several times slower,
# benchmarks/bench_precision.py). --bf16 / --fp32 force one.
SEQ_TRAIN = {"bf16": "auto"}
SEQ = {"lesson": {"train": SEQ_TRAIN}, "paper": {"train": SEQ_TRAIN}}

# Each algorithm's published recipe where it differs from a preset (applied on top of the preset; the
# flags a user gives come last). Sizes stay the preset's at "lesson", so that algorithms compare at one
# scale; at "paper" they are the published ones.
RECIPES: dict[str, dict[str, dict[str, dict]]] = {
    # CGM, its No-AE ablation and the ACT-style actor train with the preset, precision by the CPU (SEQ_TRAIN)
    "cgm": SEQ, "cgm-noae": SEQ, "act": SEQ,
    # Decision Transformer (Chen et al. 2021), MuJoCo: 3 layers, 1 head, 128 wide, 100k updates
    "dt": {"lesson": SEQ["lesson"],
           "paper": {"model": {"n_layers": 3, "n_heads": 1}, "train": SEQ_TRAIN | {"steps": 100_000}}},
    "bc": {"lesson": {"train": MLP_TRAIN}, "paper": {"train": MLP_TRAIN | {"steps": 1_000_000}}},
    # RvS-R (Emmons et al. 2022): 2 x 1024, lr 1e-3, batches of 16384 at full size
    "rvs": {"lesson": {"train": MLP_TRAIN},
            "paper": {"mlp": {"hidden": 1024}, "train": MLP_TRAIN | {"lr": 1e-3, "batch_size": 16384,
                                                                     "steps": 1_000_000}}},
    "iql": {"lesson": {"train": MLP_TRAIN}, "paper": {"train": MLP_TRAIN | {"steps": 1_000_000}}},
    "cql": {"lesson": {"train": MLP_TRAIN}, "paper": {"train": MLP_TRAIN | {"steps": 1_000_000}}},
}


def check_sized(cfg, kind: type) -> None:
    """``cfg`` must be a ``kind`` (MDIConfig or MLPConfig) with the data's sizes: a preset's config has
    obs_dim = act_dim = 0 until ``cfg.sized(obs_dim, act_dim)``."""
    if not isinstance(cfg, kind):
        raise ValueError(f"cfg must be an {kind.__name__}, got {type(cfg).__name__}")
    if cfg.obs_dim < 1 or cfg.act_dim < 1:
        raise ValueError(f"the config has obs_dim={cfg.obs_dim}, act_dim={cfg.act_dim}: give the data's "
                         "sizes with cfg.sized(obs_dim, act_dim)")


DEFAULT_PRESET = "lesson"  # what train / pipeline use unless told otherwise
QUICK_STEPS = 3_000        # `train --quick` / `pipeline --quick`: a demo of a few minutes, not a trained agent


def preset(name: str, algo: str | None = None) -> RunConfig:
    """The RunConfig of a named preset ("lesson" or "paper"), with ``algo``'s recipe applied if given."""
    check_arg("preset", name, choices=tuple(PRESETS))
    if algo is None:
        return PRESETS[name]
    check_arg("algo", algo, choices=tuple(RECIPES))
    return PRESETS[name].override(RECIPES[algo].get(name, {}))
