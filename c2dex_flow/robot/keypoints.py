"""The 21 human hand keypoints that robot keypoints correspond to (MANO/MediaPipe order).

Names match `c2dex_flow.hand.KEYPOINT_NAMES`: wrist, then thumb, index, middle, ring, little,
joints 1–3 from the palm out and the tip last. Maps may also use the anatomical aliases
(`thumb_cmc`, `thumb_mcp`, `thumb_ip`; `<finger>_mcp`, `_pip`, `_dip`).
"""

from __future__ import annotations

FINGERS: tuple[str, ...] = ("thumb", "index", "middle", "ring", "little")

KEYPOINT_NAMES: tuple[str, ...] = ("wrist",) + tuple(
    f"{finger}{k}" for finger in FINGERS for k in ("1", "2", "3", "_tip")
)

#: Indices of the five tips (thumb, index, middle, ring, little): 4, 8, 12, 16, 20.
TIP_INDICES: tuple[int, ...] = tuple(KEYPOINT_NAMES.index(f"{f}_tip") for f in FINGERS)

#: Anatomical names accepted in hand maps.
KEYPOINT_ALIASES: dict[str, str] = {
    "thumb_cmc": "thumb1", "thumb_mcp": "thumb2", "thumb_ip": "thumb3",
    **{f"{f}_{joint}": f"{f}{k}" for f in FINGERS[1:]
       for k, joint in (("1", "mcp"), ("2", "pip"), ("3", "dip"))},
}
