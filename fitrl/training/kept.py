"""Which actor a finished run would have kept under another selection key, read back without retraining.

A training run logs every evaluation (``logs/eval.jsonl``); :func:`fitrl.training.trainer.kept_step`
replays them through the trainer's own ranking. Here that replay is tied to a run folder:
:func:`kept_steps` gives the step each select mode keeps, and :func:`resolve_which` turns the actor name
``kept:MODE`` into the weights that hold that step's actor (``best``, ``final`` or ``step:N``, the latter
kept with ``eval.keep_actors=true``), so ``fitrl distill --teacher kept:validation_worst`` and
``fitrl evaluate --which kept:mean`` take another key's choice of a finished run.

Examples:
    >>> check_which_arg("kept:validation_worst"), check_which_arg("step:15008")
    ('kept:validation_worst', 'step:15008')
    >>> resolve_which("runs/any", "best")  # anything but kept:MODE is returned as it is
    'best'
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from fitrl.models.saved_actor import read_meta, weights_file
from fitrl.training.config import SELECT_MODES, VALIDATION_SELECT_MODES

__all__ = ["check_which_arg", "kept_steps", "read_evals", "resolve_which"]

EVAL_LOG = Path("logs") / "eval.jsonl"
_KEPT = f"'kept:MODE' (MODE: {', '.join(SELECT_MODES)})"


def read_evals(run_dir: str | os.PathLike) -> list[dict]:
    """The training evaluations a run logged, in order (``logs/eval.jsonl``); a missing log names the run."""
    f = Path(run_dir) / EVAL_LOG
    if not f.is_file():
        raise FileNotFoundError(f"{f} not found: {run_dir} is not a finished training run (a distilled student "
                                "keeps no training evaluations)")
    return [json.loads(line) for line in f.read_text().splitlines() if line.strip()]


def _select_untrained(run_dir: Path) -> bool:
    from omegaconf import OmegaConf

    cfg = run_dir / "config.yaml"
    return bool(OmegaConf.load(cfg).eval.get("select_untrained", False)) if cfg.is_file() else False


def kept_steps(run_dir: str | os.PathLike, evals: list[dict] | None = None) -> dict[str, int | None]:
    """The step each select mode keeps from the run's evaluations (``evals``, read from the run when not given;
    the validation modes only where every evaluation has validation cells), through
    :func:`fitrl.training.trainer.kept_step`."""
    from fitrl.training.trainer import kept_step

    run_dir = Path(run_dir)
    evals, untrained = read_evals(run_dir) if evals is None else evals, _select_untrained(run_dir)
    modes = [m for m in SELECT_MODES if m not in VALIDATION_SELECT_MODES or all(e.get("validation") for e in evals)]
    return {m: kept_step(evals, m, untrained) for m in modes}


def _mode(which: str) -> str | None:
    head, sep, mode = str(which).partition(":")
    if head != "kept" or not sep:
        return None
    if mode not in SELECT_MODES:
        raise ValueError(f"which={which!r}: expected {_KEPT}")
    return mode


def resolve_which(run_dir: str | os.PathLike, which: str) -> str:
    """``which`` with ``kept:MODE`` replaced by the weights of the step MODE keeps in ``run_dir``: ``best`` or
    ``final`` where that step's actor is one of those, else ``step:N`` (a run trained with
    ``eval.keep_actors=true``). A step whose actor the run did not keep, or a validation mode on a run
    without validation cells, is an error naming it; any other ``which`` is returned unchanged."""
    mode = _mode(which)
    if mode is None:
        return which
    run_dir = Path(run_dir)
    steps = kept_steps(run_dir)
    if mode not in steps:
        raise ValueError(f"which={which!r}: {run_dir} was trained without eval.validation cells, so it has no "
                         f"{mode!r} ranking (modes it has: {', '.join(steps)})")
    step = steps[mode]
    if step is None:
        raise ValueError(f"which={which!r}: {run_dir} logged no training evaluation")
    weights = read_meta(run_dir).get("weights", {})
    for name in ("best", "final", f"step:{step}"):
        if weights.get(name, {}).get("step") == step and (run_dir / weights_file(name)).exists():
            return name
    raise FileNotFoundError(f"which={which!r}: {mode!r} keeps step {step}, whose actor {run_dir} did not keep "
                            "(train with eval.keep_actors=true to keep every evaluated actor)")


def check_which_arg(which: str) -> str:
    """``which`` if it names an actor (``final``, ``best``, ``step:N`` or ``kept:MODE``); an argparse ``type``
    whose error names the value."""
    import argparse

    try:
        mode = _mode(which)
    except ValueError as e:  # kept:<unknown mode>
        raise argparse.ArgumentTypeError(str(e)) from None
    try:
        if mode is None:
            weights_file(which)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"{e}; or {_KEPT}") from None
    return which
