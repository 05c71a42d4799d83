"""``load_human_hand``: one entry point for every hand backend."""

from __future__ import annotations

from dataclasses import fields

from c2dex_flow.hand.anny_hand import AnnyHand, AnnyHandConfig
from c2dex_flow.hand.base import HumanHand
from c2dex_flow.hand.mano import ManoConfig, ManoHand

BACKENDS = {"anny": (AnnyHand, AnnyHandConfig), "mano": (ManoHand, ManoConfig)}


def load_human_hand(name: str = "anny", side: str = "right", **options) -> HumanHand:
    """A hand model: ``"anny"`` (open, the default) or ``"mano"`` (needs ``model_dir=``).

    ``options`` are the fields of the backend's config (:class:`AnnyHandConfig`,
    :class:`ManoConfig`), e.g. ``load_human_hand("mano", "left", model_dir=d, use_pca=True)``.
    """
    if name not in BACKENDS:
        raise ValueError(f"unknown hand model {name!r}; choose one of {sorted(BACKENDS)}")
    cls, config_cls = BACKENDS[name]
    known = {f.name for f in fields(config_cls)} - {"side"}
    unknown = sorted(set(options) - known)
    if unknown:
        raise TypeError(
            f"hand model {name!r} takes no option {unknown[0]!r}; known: {sorted(known)}"
        )
    return cls(config_cls(side=side, **options))
