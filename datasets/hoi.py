"""HOI-trajectory adapter: your own hand–object captures (layout: c2dex_flow/io/capture.py).

  <root>/<seq>/meta.json, hand.npz, object.npz, object.obj [, video.mp4]
  (or root = one such sequence folder). Write it from any capture, or with
  `c2dex convert --from grab|arctic|geneoh-taco|t800-grab SRC --out <root>/<seq>`; docs/own-data.md.

Options:
  root           the folder of sequences
  limit          optional: only the first N sequences
  mano_dir       optional: MANO_RIGHT.pkl + MANO_LEFT.pkl. With it, MANO parameters in hand.npz are
                 used as given (backend "mano"; set hand.mano_dir too); without it, or when hand.npz
                 holds only keypoints or vertices, the open anny hand is fitted (backend "anny")
  gravity        optional [x, y, z] in the capture's world frame, overriding meta.json's
  fit_iterations optional: Adam iterations of the anny fit (default: hand/fit.py)
  virtual_camera optional: fixed (default) | follow: where there is no meta.json camera, the
                 virtual one looks at the object's mean position from one place, or follows
                 the object (c2dex_flow/io/capture_track.py; an object carried far stays in view)
  upstream_root  optional: <upstream_root>/<seq>/{dynhamr/, sam3d/, ob_in_cam/ or poses.json}, your
                 Dyn-HaMR, SAM 3D and tracker runs on the sequence's video.mp4. Without it the
                 perception is the capture itself (the HOI is known; the method starts from it)

Ground truth: the capture in the camera frame (meta.json's camera, else a virtual one looking
at the object: c2dex_flow/io/capture_track.py); contact labels by the metrics' definition (the
hand model's vertices within 3 mm of the object; held: the object moved > 1 cm), for Table III.
The anny fit's residual (mean and max per keypoint, mm) is logged once per sequence by the
ground-truth task.
"""

from __future__ import annotations

import logging
from functools import lru_cache
from pathlib import Path

ADAPTER = "hoi"
OPTIONS = {"root": "path", "limit": "count", "mano_dir": "path", "gravity": "any",
           "fit_iterations": "count", "upstream_root": "path", "virtual_camera": "str"}
log = logging.getLogger("c2dex_datasets.hoi")


def _root(options) -> Path:
    from c2dex_flow.io.adapter_support import option_path

    return option_path(options, "root")


def _folder(options, seq: str) -> Path:
    from c2dex_flow.io.capture import META

    root = _root(options)
    return root if (root / META).is_file() and root.name == seq else root / seq


def sequences(options):
    from c2dex_flow.io.adapter_support import apply_limit, planning_errors
    from c2dex_flow.io.capture import list_sequences

    with planning_errors():
        seqs = list_sequences(_root(options))
    return apply_limit(seqs, options)


def sources(seq, options):
    from c2dex_flow.io.adapter_support import option_path, planning_errors, upstream_sources
    from c2dex_flow.io.capture import HAND, META, OBJECT, mesh_file, read_meta

    folder = _folder(options, seq)
    with planning_errors():
        meta = read_meta(folder)
        files = {"meta": folder / META, "hand": folder / HAND, "object": folder / OBJECT,
                 "mesh": mesh_file(folder, meta)}
    if (folder / "video.mp4").is_file():
        files["video"] = folder / "video.mp4"
    upstream = option_path(options, "upstream_root")
    if upstream is not None:
        files.update(upstream_sources(upstream / seq))
    return files


def expected_frames(source):
    """(frame count, what says so): the frames of object.npz."""
    from c2dex_flow.io.validate import read_npz

    return len(read_npz(source.files["object"])["poses"]), str(source.files["object"])


def _gravity(options):
    from c2dex_flow.io.adapter_support import unit_vector

    return unit_vector(options.get("gravity"), f"dataset adapter '{ADAPTER}': option gravity")


def _mano_file(options, side: str) -> Path | None:
    from c2dex_flow.io.adapter_support import mano_model, option_path

    return None if option_path(options, "mano_dir") is None else mano_model(options, ADAPTER, side)


def _virtual(options) -> str:
    from c2dex_flow.flow.errors import PipelineError
    from c2dex_flow.io.capture_track import VIRTUAL_MODES

    mode = options.get("virtual_camera", "fixed")
    if mode not in VIRTUAL_MODES:
        raise PipelineError(f"dataset adapter '{ADAPTER}': option virtual_camera must be one of "
                            f"{', '.join(VIRTUAL_MODES)}, got {mode!r}")
    return mode


@lru_cache(maxsize=2)
def _track(folder: str, mano: str | None, gravity: tuple | None, iterations: int | None, stamp: tuple,
           virtual: str = "fixed"):
    """(HOITrack, fit summary or None) of a folder (cached per process while its files are unchanged)."""
    import numpy as np

    from c2dex_flow.hand.fit import KeypointFitConfig
    from c2dex_flow.io.capture import HAND, read_capture
    from c2dex_flow.io.capture_track import capture_track, fitted_hand, mano_hand

    capture = read_capture(folder)
    if capture.mano is not None and mano is not None:
        hand = mano_hand(capture, Path(mano))
    elif capture.keypoints is None and capture.vertices is None:
        from c2dex_flow.io.errors import FormatError

        raise FormatError(Path(folder) / HAND, "holds only MANO parameters: set the dataset option mano_dir "
                                               "(MANO's model files), or add keypoints (T, 21, 3)")
    else:
        config = KeypointFitConfig() if iterations is None else KeypointFitConfig(
            iterations=iterations, shape_iterations=min(KeypointFitConfig.shape_iterations, iterations // 5))
        hand = fitted_hand(capture, Path(folder) / HAND, config)
    g = None if gravity is None else np.asarray(gravity, np.float64)
    return capture_track(capture, hand, g, virtual), hand.fit


def _load(source):
    folder = source.files["meta"].parent
    stamp = tuple((p.stat().st_size, p.stat().st_mtime_ns) for p in source.files.values() if p.is_file())
    mano = _mano_file(source.options, _side(source))
    g = _gravity(source.options)
    return _track(str(folder), None if mano is None else str(mano), None if g is None else tuple(g),
                  source.options.get("fit_iterations"), stamp, _virtual(source.options))


def _side(source) -> str:
    from c2dex_flow.io.capture import read_meta

    return read_meta(source.files["meta"].parent)["side"]


def load_perception(source):
    import copy

    from c2dex_flow.io.adapter_support import load_upstream_track

    if "dynhamr" not in source.files:  # the capture is its own estimate
        return copy.deepcopy(_load(source)[0])
    track, _ = _load(source)
    n, what = expected_frames(source)
    return load_upstream_track(source.files, fps=track.fps, side=track.hand.side, width=track.camera.width,
                               height=track.camera.height, gravity_camera=track.gravity, backend="mano",
                               object_name=track.object.name, n_frames=n, what=what)


def load_ground_truth(source):
    """(HOITrack in the camera frame, contact labels of the hand model on the capture, or None
    where the object mesh cannot be closed into a solid)."""
    import copy

    from c2dex_flow.hand import load_human_hand
    from c2dex_flow.io.capture_track import contact_labels

    track, fit = _load(source)
    if fit is not None:
        level = logging.WARNING if fit["max_mm"] > 20.0 else logging.INFO
        log.log(level, "%s: anny hand fitted to the capture: residual mean %.2f mm, max %.2f mm per keypoint",
                source.seq, fit["mean_mm"], fit["max_mm"])
    track = copy.deepcopy(track).check(source.files["hand"])
    mano = _mano_file(source.options, track.hand.side)
    model = load_human_hand("mano", track.hand.side, model_dir=mano.parent) if track.hand.backend == "mano" \
        else load_human_hand("anny", track.hand.side)
    try:
        contacts = contact_labels(track, model)
    except ValueError as exc:  # a mesh that cannot be repaired: the evaluations that need one say so
        log.warning("%s: no contact labels: %s", source.seq, str(exc).splitlines()[0])
        contacts = None
    return track, contacts
