"""Command-line flags built from the config dataclasses of :mod:`cgm_lite.config`, so that no default or
help text is written twice: ``--value.sigma``, ``--gae.lam``, ``--train.steps`` ... one per field, its
help the field's comment, its default "the preset's value" (a flag not given is absent from the parsed
arguments, so ``--model.ablation none`` still means None).
"""
from __future__ import annotations

import argparse
import dataclasses
import inspect
import io
import tokenize
import typing
from functools import lru_cache

from cgm_lite.config import STAGES, RunConfig


@lru_cache(maxsize=None)
def field_comments(cls) -> dict[str, str]:
    """The trailing ``# comment`` of each field line in ``cls``'s source (its help text)."""
    out, src = {}, inspect.getsource(cls)
    tokens = list(tokenize.generate_tokens(io.StringIO(src).readline))
    names = {f.name for f in dataclasses.fields(cls)}
    for i, tok in enumerate(tokens):
        if tok.type == tokenize.COMMENT and i:
            line = src.splitlines()[tok.start[0] - 1].strip()
            name = line.split(":", 1)[0].strip()
            if name in names and name not in out:
                out[name] = tok.string.lstrip("#").strip()
    return out


def _parser_for(tp):
    """(argparse keyword arguments) for a field's type."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is bool or set(args) == {bool, str}:  # bool | str: train.bf16, whose "auto" is the flag left out
        return {"action": argparse.BooleanOptionalAction}
    if tp in (int, float, str):
        return {"type": tp}
    if origin is tuple:
        return {"type": args[0], "nargs": len(args)}
    if set(args) == {float, str}:  # a number or a keyword such as "act"
        return {"type": lambda s: _number_or_word(s)}
    if set(args) == {str, type(None)}:  # e.g. ablation: a letter or none
        return {"type": lambda s: None if s.lower() == "none" else s}
    if set(args) == {float, type(None)}:  # e.g. grad_clip: a number or none
        return {"type": lambda s: None if s.lower() == "none" else float(s)}
    raise TypeError(f"no command-line parser for the type {tp}")


def _number_or_word(text: str):
    try:
        return float(text)
    except ValueError:
        return text


# fields the data or --algo set (see cgm_lite.agents.registry), not a flag
SKIP = {"model": {"obs_dim", "act_dim", "conditioning", "cond_scale"}, "mlp": {"obs_dim", "act_dim"}}


def add_config_flags(parser: argparse.ArgumentParser, aliases: dict[str, str] | None = None) -> None:
    """Add ``--<section>.<field>`` for every field of every section of :class:`RunConfig`.

    ``aliases`` maps a short flag to a field, e.g. ``{"--steps": "train.steps"}``.
    """
    by_field = {v: k for k, v in (aliases or {}).items()}
    hints_run = typing.get_type_hints(RunConfig)
    for section in STAGES:
        cls = hints_run[section]
        group = parser.add_argument_group(f"{section} settings ({cls.__name__}; default: the preset's)")
        hints, comments = typing.get_type_hints(cls), field_comments(cls)
        for f in dataclasses.fields(cls):
            if f.name in SKIP.get(section, ()):
                continue
            key = f"{section}.{f.name}"
            names = [f"--{key}"] + ([by_field[key]] if key in by_field else [])
            kind = _parser_for(hints[f.name])
            if "action" not in kind:
                kind["metavar"] = f.name.upper()
            group.add_argument(*names, dest=key, default=argparse.SUPPRESS, help=comments.get(f.name, ""),
                               **kind)


def config_changes(args: argparse.Namespace) -> dict[str, dict]:
    """The flags a user gave, as ``{"train": {"steps": 100}, ...}`` (for :meth:`RunConfig.override`)."""
    changes: dict[str, dict] = {}
    for key, value in vars(args).items():
        if "." in key:
            section, name = key.split(".", 1)
            changes.setdefault(section, {})[name] = tuple(value) if isinstance(value, list) else value
    return changes
