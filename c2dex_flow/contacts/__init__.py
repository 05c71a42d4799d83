"""Contact observation and stabilisation (paper Sec. III-A, steps 1–3).

``observe_contacts`` (silhouette overlap, camera rays, normal test) → ``stable_segments``
(articulation and relative-pose stability) → ``stable_contacts`` (DBSCAN medoid per segment
and vertex) → ``frame_targets`` (or ``framewise_targets`` without stabilisation).

Exports are plain imports so that the engine's code fingerprints follow them.
"""

from c2dex_flow.contacts.observe import ContactObservations, observe_contacts
from c2dex_flow.contacts.segments import (
    frame_steps,
    hand_segments,
    rays_in_object,
    smooth_signals,
    stable_segments,
    wrist_in_object,
)
from c2dex_flow.contacts.stable import (
    StableContacts,
    dominant_medoid,
    frame_targets,
    framewise_targets,
    stable_contacts,
)

__all__ = [
    "ContactObservations",
    "StableContacts",
    "dominant_medoid",
    "frame_steps",
    "frame_targets",
    "framewise_targets",
    "hand_segments",
    "observe_contacts",
    "rays_in_object",
    "smooth_signals",
    "stable_contacts",
    "stable_segments",
    "wrist_in_object",
]
