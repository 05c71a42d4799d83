"""Contact observations (paper Sec. III-A, step 1): silhouette overlap, camera rays, normal test.

For every frame, the hand vertices whose projection falls where the hand's and the posed
object's silhouettes overlap are candidates. A ray from the camera centre through each
candidate hits the object surface; the hit is an observation when the hand normal opposes
the surface normal there (w = −n_h·n_o / (‖n_h‖‖n_o‖) > γ_n) and, **our addition** (the
paper states no 3-D test), when the hit lies within `max_distance` of the vertex: the ray
test alone accepts any vertex whose normal faces the object, however far in front of or
behind the surface it floats. Hit and vertex lie on one camera ray, so the test bounds the
along-ray gap — exactly the error the ray construction is there to absorb — and must leave
room for a monocular hand's depth error: on the synthhoi-v2 dev set (docs/tuning.md) the
median |gap| of truly touching vertices is 1–5 cm per sequence, and the pipeline uses 5 cm
with the "nearest" hit (the function's default, 2 cm, is the synthhoi-v1-era value).
`depth_window` optionally measures the gap from the hand's estimated depth offset instead
(`depth_offsets`): per frame, a quantile of the normal-consistent hits' gaps within the window.
The median (`depth_quantile` 0.5) did not help on the dev set: most candidates float in front of
the surface (positive gaps), so the median follows them. A low quantile follows the hand's
closest approach, where its touching vertices are (docs/tuning.md, "The gate anchored at the
closest approach").

The rays are cast against the object mesh in its own frame (one BVH for the whole
sequence, all frames in one call): ray origins and directions are moved into the object
frame, so the hits are canonical points directly.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import trimesh

from c2dex_flow.geometry.camera import PinholeCamera
from c2dex_flow.geometry.raster import silhouette
from c2dex_flow.io.hoi import CameraTrack

HIT_MODES = ("first", "nearest")


@dataclass
class ContactObservations:
    """Flat per-observation arrays (one row per accepted (frame, hand vertex) pair)."""

    frame: np.ndarray  # (N,) int64
    vertex: np.ndarray  # (N,) int64 hand vertex index
    point_cam: np.ndarray  # (N, 3) ray hit in the camera frame
    point_canonical: np.ndarray  # (N, 3) ray hit in the object frame
    score: np.ndarray  # (N,) normal consistency w

    def __len__(self) -> int:
        return len(self.frame)

    @classmethod
    def empty(cls) -> ContactObservations:
        return cls(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)),
                   np.zeros(0))

    def columns(self) -> dict[str, np.ndarray]:
        """The arrays by name (a table's columns)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_columns(cls, columns: dict[str, np.ndarray]) -> ContactObservations:
        return cls(
            frame=np.asarray(columns["frame"], np.int64).reshape(-1),
            vertex=np.asarray(columns["vertex"], np.int64).reshape(-1),
            point_cam=np.asarray(columns["point_cam"], np.float64).reshape(-1, 3),
            point_canonical=np.asarray(columns["point_canonical"], np.float64).reshape(-1, 3),
            score=np.asarray(columns["score"], np.float64).reshape(-1),
        )


def check_finite(name: str, array: np.ndarray, valid: np.ndarray | None = None) -> None:
    """ValueError naming `name` and the first frame with a NaN or inf (frames where `valid`)."""
    finite = np.isfinite(array.reshape(len(array), int(np.prod(array.shape[1:])))).all(axis=1)
    if valid is not None:
        finite |= ~valid
    if not finite.all():
        bad = np.flatnonzero(~finite)
        raise ValueError(f"{name} contains NaN or inf at frame {int(bad[0])} ({len(bad)} frame(s) in all)")


def _check_inputs(hand_vertices, hand_normals, hand_faces, object_poses, camera, valid):
    V = np.asarray(hand_vertices, np.float64)
    N = np.asarray(hand_normals, np.float64)
    P = np.asarray(object_poses, np.float64)
    if V.ndim != 3 or V.shape[-1] != 3:
        raise ValueError(f"hand_vertices needs shape (T, V, 3), got {V.shape}")
    T = len(V)
    if N.shape != V.shape:
        raise ValueError(f"hand_normals has shape {N.shape}, hand_vertices {V.shape}")
    if P.shape != (T, 4, 4):
        raise ValueError(f"object_poses needs shape ({T}, 4, 4), got {P.shape}")
    E = np.asarray(camera.world_to_cam, np.float64)
    E = np.broadcast_to(E, (T, 4, 4)) if E.shape == (4, 4) else E
    if E.shape != (T, 4, 4):
        raise ValueError(f"camera.world_to_cam needs shape ({T}, 4, 4), got {E.shape}")
    F = np.asarray(hand_faces, np.int64)
    if F.ndim != 2 or F.shape[1] != 3:
        raise ValueError(f"hand_faces needs shape (F, 3), got {F.shape}")
    ok = np.ones(T, bool) if valid is None else np.asarray(valid, bool).reshape(-1)
    if ok.shape != (T,):
        raise ValueError(f"valid needs shape ({T},), got {ok.shape}")
    for name, arr in (("hand_vertices", V), ("hand_normals", N), ("object_poses", P),
                      ("camera.world_to_cam", E)):
        check_finite(name, arr, ok)
    return V, N, F, P, E, ok


def _crop(cam: PinholeCamera, u0: int, v0: int, u1: int, v1: int) -> PinholeCamera:
    """The camera's pixel window [u0, u1) × [v0, v1) as a camera of its own (same pixel grid)."""
    K = cam.K.copy()
    K[0, 2] -= u0
    K[1, 2] -= v0
    return PinholeCamera(K, cam.world_to_cam, u1 - u0, v1 - v0)


def _candidates(cam: PinholeCamera, verts: np.ndarray, faces: np.ndarray, obj_world: np.ndarray,
                obj_faces: np.ndarray, supersample: int) -> np.ndarray:
    """Indices of the vertices whose projection lies in the hand ∩ object silhouette.

    Both silhouettes are rendered only over the window of pixels the hand's vertices fall in
    (an integer shift of the image grid: the masks match the full-image ones there, up to
    floating-point rounding on pixel boundaries).
    """
    uv, z = cam.project(verts)
    px = np.round(uv).astype(np.int64)
    inside = (z > 0) & (px[:, 0] >= 0) & (px[:, 0] < cam.width) & (px[:, 1] >= 0) & (px[:, 1] < cam.height)
    idx = np.flatnonzero(inside)
    if not len(idx):
        return idx
    (u0, v0), (u1, v1) = px[idx].min(axis=0), px[idx].max(axis=0) + 1
    window = _crop(cam, int(u0), int(v0), int(u1), int(v1))
    u, v = px[idx, 0] - u0, px[idx, 1] - v0
    over = silhouette(window, obj_world, obj_faces, supersample)[v, u]
    idx, u, v = idx[over], u[over], v[over]
    if not len(idx):  # no vertex over the object: skip the hand's silhouette
        return idx
    return idx[silhouette(window, verts, faces, supersample)[v, u]]


def _cast(mesh: trimesh.Trimesh, origins: np.ndarray, directions: np.ndarray, targets: np.ndarray,
          hit: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ray index, hit point, face index) per ray that hits: the first hit, or the one nearest its target."""
    locations, ray, tri = mesh.ray.intersects_location(origins, directions, multiple_hits=hit == "nearest")
    ray = np.asarray(ray, np.int64)
    if hit == "nearest" and len(ray):
        gap = np.linalg.norm(locations - targets[ray], axis=1)
        order = np.lexsort((gap, ray))  # by ray, nearest first
        first = np.ones(len(order), bool)
        first[1:] = ray[order][1:] != ray[order][:-1]
        keep = order[first]
        locations, ray, tri = locations[keep], ray[keep], tri[keep]
    return ray, np.asarray(locations, np.float64), np.asarray(tri, np.int64)


def silhouette_candidates(V: np.ndarray, F: np.ndarray, object_mesh: trimesh.Trimesh, P: np.ndarray,
                          E: np.ndarray, camera: CameraTrack, valid: np.ndarray,
                          supersample: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """(frame, vertex) of every hand vertex whose projection lies in the hand ∩ object
    silhouette, over the valid frames (V (T, Vh, 3) world, P object → world, E world → camera)."""
    obj_v = np.asarray(object_mesh.vertices, np.float64)
    obj_f = np.asarray(object_mesh.faces, np.int64)
    K = np.asarray(camera.K, np.float64)
    frames, verts = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)]
    for t in np.flatnonzero(valid):
        cam = PinholeCamera(K, E[t], int(camera.width), int(camera.height))
        idx = _candidates(cam, V[t], F, obj_v @ P[t, :3, :3].T + P[t, :3, 3], obj_f, supersample)
        frames.append(np.full(len(idx), t, np.int64))
        verts.append(idx)
    return np.concatenate(frames), np.concatenate(verts)


def depth_offsets(frame: np.ndarray, gap: np.ndarray, n_frames: int, window: float,
                  sigma: float = 3.0, quantile: float = 0.5) -> np.ndarray:
    """(n_frames,) the hand's along-ray depth offset per frame: the `quantile` of the signed gaps
    (hit distance − vertex distance from the camera) of the frame's hits within ±`window`,
    smoothed over time (Gaussian, σ frames; frames without hits take the weighted neighbours'
    value, 0 if none). A monocular hand's depth error is common to its vertices and slow; a true
    contact's hit lies at that offset from its vertex. Vertices hovering over the object lie in
    front of its surface (larger gaps), so a low quantile finds the touching ones (module doc)."""
    from scipy.ndimage import gaussian_filter1d

    if not 0.0 <= quantile <= 1.0:  # NaN too
        raise ValueError(f"depth_quantile must lie in [0, 1], got {quantile}")
    inside = np.abs(gap) <= window
    offset = np.zeros(n_frames)
    has = np.zeros(n_frames)
    for t in np.unique(frame[inside]):
        offset[t] = np.quantile(gap[inside & (frame == t)], quantile)
        has[t] = 1.0
    if not has.any():
        return offset
    num = gaussian_filter1d(offset * has, sigma, mode="nearest")
    den = gaussian_filter1d(has, sigma, mode="nearest")
    return np.where(den > 1e-3, num / np.maximum(den, 1e-12), 0.0)


def observe_contacts(
    hand_vertices: np.ndarray,
    hand_normals: np.ndarray,
    hand_faces: np.ndarray,
    object_mesh: trimesh.Trimesh,
    object_poses: np.ndarray,
    camera: CameraTrack,
    gamma_n: float,
    max_distance: float | None = 0.02,
    *,
    hit: str = "first",
    depth_window: float | None = None,
    depth_quantile: float = 0.5,
    valid: np.ndarray | None = None,
    supersample: int = 4,
    candidates: tuple[np.ndarray, np.ndarray] | None = None,
) -> ContactObservations:
    """Contact observations of a sequence (see the module docstring).

    hand_vertices, hand_normals: (T, V, 3) in the world frame; hand_faces: (F, 3);
    object_mesh: in the object frame; object_poses: (T, 4, 4) object → world;
    camera: intrinsics and (T, 4, 4) world → camera. gamma_n: keep w > gamma_n.
    max_distance: metres between a vertex and its hit (None: no distance test).
    hit: "first" (the first surface along the ray, as in the paper) or "nearest" (of all
    the ray's hits, the one nearest the vertex: also sees contacts on the far side of the
    object). depth_window: when given, the distance test is taken relative to the hand's
    along-ray depth offset (`depth_offsets`, estimated from the normal-consistent hits whose
    gap is within this window, at their `depth_quantile`) instead of the vertex itself, and hits
    whose own gap lies outside the window are none (module docstring, "our addition").
    valid: (T,) frames to use (others yield nothing and may hold NaN).
    supersample: silhouette supersampling (see `silhouette`).
    candidates: (frame, vertex) from `silhouette_candidates` when already computed (they
    depend only on the geometry, not on the tests that follow).
    """
    if hit not in HIT_MODES:
        raise ValueError(f"hit must be one of {HIT_MODES}, got {hit!r}")
    if depth_window is not None and not depth_window > 0:  # NaN too
        raise ValueError(f"depth_window must be > 0 m (None: the gap from the vertex), got {depth_window}")
    if not 0.0 <= depth_quantile <= 1.0:
        raise ValueError(f"depth_quantile must lie in [0, 1], got {depth_quantile}")
    V, N, F, P, E, ok = _check_inputs(hand_vertices, hand_normals, hand_faces, object_poses, camera, valid)
    if candidates is None:
        candidates = silhouette_candidates(V, F, object_mesh, P, E, camera, ok, supersample)
    frame, vertex = (np.asarray(a, np.int64) for a in candidates)
    if not len(frame):
        return ContactObservations.empty()

    # everything in the object frame: x_obj = R^T (x_world − t)
    R, t = P[frame, :3, :3], P[frame, :3, 3]
    centre_world = -np.einsum("nji,nj->ni", E[frame, :3, :3], E[frame, :3, 3])
    origin = np.einsum("nji,nj->ni", R, centre_world - t)
    target = np.einsum("nji,nj->ni", R, V[frame, vertex] - t)
    direction = target - origin
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    ray, point, tri = _cast(object_mesh, origin, direction, target, hit)

    n_h = np.einsum("nji,nj->ni", R[ray], N[frame[ray], vertex[ray]])  # hand normal in the object frame
    n_o = object_mesh.face_normals[tri]
    denom = np.linalg.norm(n_h, axis=1) * np.linalg.norm(n_o, axis=1)
    score = -np.einsum("ni,ni->n", n_h, n_o) / np.maximum(denom, 1e-12)
    keep = score > gamma_n
    if max_distance is not None:
        # hit and vertex lie on one camera ray: their distance is the signed along-ray gap
        gap = np.linalg.norm(point - origin[ray], axis=1) - np.linalg.norm(target[ray] - origin[ray], axis=1)
        if depth_window is not None:
            keep &= np.abs(gap) <= depth_window
            gap = gap - depth_offsets(frame[ray][keep], gap[keep], len(V), depth_window,
                                      quantile=depth_quantile)[frame[ray]]
        keep &= np.abs(gap) <= max_distance
    ray, point, score = ray[keep], point[keep], score[keep]
    order = np.lexsort((vertex[ray], frame[ray]))  # by frame, then vertex
    ray, point, score = ray[order], point[order], score[order]
    f = frame[ray]
    obj_to_cam = E[f] @ P[f]
    point_cam = np.einsum("nij,nj->ni", obj_to_cam[:, :3, :3], point) + obj_to_cam[:, :3, 3]
    return ContactObservations(f, vertex[ray], point_cam, point, score)
