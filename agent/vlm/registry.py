"""The one scorer registry: every scorer name the project accepts, and the factory.

Names (one spelling each, as the CLIs take them with ``--scorer``):

* ``firelite``: the project's wildfire dual encoder trained in twins
  (:class:`agent.vlm.firelite.FireLiteScorer`; ``model`` is a weights folder, default the
  shipped weights);
* ``clip``: Hugging Face CLIP (:class:`agent.vlm.clip.ClipScorer`; ``model`` is a local folder
  or a hub model id);
* ``open-clip``: ``open_clip`` ViT-B-32 (:class:`agent.vlm.clip.OpenClipScorer`; ``model`` is a
  local checkpoint file);
* ``heuristic``: the hand-written colour statistic (:class:`agent.vlm.base.ColorHeuristicScorer`),
  **not a VLM**: the ablation floor.

:func:`make_scorer` builds one by name, optionally wrapped in a normalisation
(:class:`agent.vlm.clip.ProjectedScorer`, :class:`agent.vlm.clip.StandardisedScorer`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from agent.errors import ConfigError, ScorerUnavailableError
from agent.vlm.base import ColorHeuristicScorer, Scorer
from agent.vlm.captions import BASELINE_PROMPT

__all__ = [
    "DEFAULT_SCORER",
    "NORMALISATIONS",
    "SCORERS",
    "make_scorer",
    "scorer_provenance",
    "shared_scorer",
]

#: Scorer names :func:`make_scorer` accepts (all but ``heuristic`` need model files).
SCORERS = ("firelite", "clip", "open-clip", "heuristic")
#: The default scorer of training and evaluation: a vision-language model trained in twins
#: (the heuristic stays as the ablation floor).
DEFAULT_SCORER = "firelite"
#: Normalisations :func:`make_scorer` accepts.
NORMALISATIONS = ("none", "vlmrm", "standardise")


def make_scorer(
    name: str,
    *,
    device: str = "cpu",
    model: str | Path | None = None,
    normalise: str = "none",
    baseline_prompt: str = BASELINE_PROMPT,
    alpha: float = 1.0,
) -> Scorer:
    """Build a scorer by name, optionally normalised.

    Args:
        name: One of :data:`SCORERS`.
        device: ``"cpu"``, ``"cuda"`` or ``"auto"`` (the torch scorers).
        model: Weights: a firelite weights folder, a CLIP folder or Hugging Face model id
            (downloaded where there is internet, unless ``HF_HUB_OFFLINE=1``), an open_clip
            checkpoint file (``None``: the scorer's default).
        normalise: One of :data:`NORMALISATIONS` (``"none"``: the paper's cosine).
        baseline_prompt: VLM-RM baseline prompt.
        alpha: VLM-RM projection strength.

    Returns:
        The scorer.

    Raises:
        ConfigError: Unknown name or normalisation.
        ScorerUnavailableError: The scorer's model files or library are missing.
    """
    if name not in SCORERS:
        raise ConfigError(f"unknown scorer {name!r}; choose one of {', '.join(SCORERS)}")
    if normalise not in NORMALISATIONS:
        raise ConfigError(
            f"unknown normalise={normalise!r}; choose one of {', '.join(NORMALISATIONS)}"
        )
    scorer: Scorer
    try:
        if name == "heuristic":
            scorer = ColorHeuristicScorer()
        elif name == "firelite":
            from agent.vlm.firelite import DEFAULT_WEIGHTS_DIR, FireLiteScorer

            scorer = FireLiteScorer(model or DEFAULT_WEIGHTS_DIR, device=device)
        elif name == "clip":
            from agent.vlm.clip import ClipScorer

            offline = os.environ.get("HF_HUB_OFFLINE", "").lower() in ("1", "true", "yes")
            scorer = ClipScorer(model, device=device, local_files_only=offline)
        else:
            from agent.vlm.clip import OpenClipScorer

            if model is None:
                raise ScorerUnavailableError("scorer open-clip needs a checkpoint file (model=...)")
            scorer = OpenClipScorer(model, device=device)
    except ScorerUnavailableError:
        raise
    except (ImportError, OSError) as exc:  # a missing library or weights file
        raise ScorerUnavailableError(
            f"scorer {name} cannot be loaded: {type(exc).__name__}: {exc}"
        ) from exc
    if normalise == "vlmrm":
        from agent.vlm.clip import ProjectedScorer

        return ProjectedScorer(scorer, baseline_prompt, alpha)
    if normalise == "standardise":
        from agent.vlm.clip import StandardisedScorer

        return StandardisedScorer(scorer)
    return scorer


def scorer_provenance(scorer: Scorer) -> dict[str, Any]:
    """What a run records about its scorer: name, weights and their digests.

    Scorers report themselves (``provenance()``); a normalising wrapper records its base.
    """
    report = getattr(scorer, "provenance", None)
    if callable(report):
        found: dict[str, Any] = report()
        return found
    base = getattr(scorer, "base", None)
    if base is not None:
        return {"scorer": scorer.name, "base": scorer_provenance(base)}
    return {"scorer": scorer.name}


_SHARED: dict[tuple[str, str | None, str], Scorer] = {}


def shared_scorer(name: str, model: str | Path | None = None, device: str = "cpu") -> Scorer:
    """One scorer per process and (name, weights, device), made on first use.

    The envs of a process share it (and its prompt cache): its forward keeps no state, so
    envs stepped one after the other or at once on threads (:class:`agent.rl.vec.ThreadVecEnv`,
    whose envs fill the prompt cache at their first reset, before the threads start) get what a
    scorer of their own would give; a long-lived worker loads the weights once instead of once
    per episode. Only for the stateless scorers :func:`make_scorer` builds without
    normalisation.
    """
    key = (name, None if model is None else str(model), device)
    found = _SHARED.get(key)
    if found is None:
        found = _SHARED[key] = make_scorer(name, device=device, model=model)
    return found
