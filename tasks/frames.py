"""Decode the sequence's video into frames + an index table, checked against the perception."""

import cv2
import numpy as np

from c2dex_flow.io.video import frame_digest, iter_frames, match_frame_count, probe_video


def extract_frames(ctx):
    video = ctx.source.files["video"]
    info = probe_video(video)
    expected, what = ctx.source.adapter.expected_frames(ctx.source)
    frames = list(iter_frames(video))
    if info.n_frames and len(frames) < info.n_frames:
        raise ValueError(f"{video}: truncated: header says {info.n_frames} frames, decoded {len(frames)}")
    keep = match_frame_count(video, len(frames), expected, what, ctx.params["frames.resample"])
    ext = ctx.params["frames.image_format"]
    quality = [cv2.IMWRITE_JPEG_QUALITY, ctx.params["frames.jpeg_quality"]] if ext == "jpg" else []
    digests, stamps = [], []
    for i, src in enumerate(keep):
        _, stamp, image = frames[src]
        cv2.imwrite(str(ctx.out.path(f"frames/{i:06d}.{ext}")), image, quality)
        digests.append(frame_digest(image))
        stamps.append(stamp)
    n = len(keep)
    return {"table": {"frame": np.arange(n), "source_frame": np.asarray(keep),
                      "timestamp": np.asarray(stamps),
                      "width": np.full(n, info.width), "height": np.full(n, info.height),
                      "digest": digests}}
