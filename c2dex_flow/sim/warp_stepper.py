"""MuJoCo Warp stepping of `BatchSim`'s copies (`BatchSim(stepper="warp")`, `sim.backend: warp`).

The same scene (the `MjModel` `scene.py` builds, unchanged) is put on a Warp device once as
`nworld = n` worlds (`mujoco_warp.put_model` / `put_data`). A frame uploads the copies'
FULLPHYSICS states (time, qpos, qvel, act: the host `BatchSim.state` stays the source of truth,
so `reset`, `snapshot` and `restore` work as with the CPU steppers), their servo targets, and per
substep the wrist's mocap target, steps all worlds `substeps` times with `mujoco_warp.step`, and
reads the states back, the final ones and those before the last substep. Contact forces and
fingertip sites are then read on the host from a CPU forward pass of the latter with the last
substep's targets (`BatchSim._settle`): the forward pass of the frame's last step, which the CPU
steppers read, so every reader returns the same quantities (to float32, and to the solver's
tolerance: the host pass starts from the copy's stored warm start, which Warp does not update).

Warp computes in float32: a copy's rollout equals the CPU stepper's to about 1e-5 m over a few
hundred steps on the test scenes (tests/test_sim_warp.py), not bit for bit. The device is CUDA
where Warp finds one, else Warp's CPU device (for tests and development: kernels compile once,
about a minute, into Warp's kernel cache, then ~100 physics steps/s per world on one core — the
CPU steppers are far faster on CPU). `mujoco-warp` is an optional dependency (`pip install
'.[warp]'`); nothing imports it unless this stepper is asked for.
"""

from __future__ import annotations

import mujoco
import numpy as np

from c2dex_flow.geometry._warp_runtime import quiet_warp

_PARTS = (("time", mujoco.mjtState.mjSTATE_TIME), ("qpos", mujoco.mjtState.mjSTATE_QPOS),
          ("qvel", mujoco.mjtState.mjSTATE_QVEL), ("act", mujoco.mjtState.mjSTATE_ACT))


def warp_import():
    """(warp, mujoco_warp), or a one-line error saying how to install them."""
    try:
        import warp

        with quiet_warp():            # mujoco_warp initialises Warp on import: no banner
            import mujoco_warp
    except ImportError as exc:
        raise RuntimeError(f"sim.backend 'warp' needs MuJoCo Warp: pip install '.[warp]' ({exc})") from None
    return warp, mujoco_warp


class WarpStepper:
    """`n` worlds of `model` on a Warp device (module docstring)."""

    def __init__(self, model: mujoco.MjModel, n: int, device: str | None = None,
                 nconmax: int = 256, njmax: int = 2048):
        wp, mjw = warp_import()
        self._wp, self._mjw = wp, mjw
        self.device = device or ("cuda" if wp.is_cuda_available() else "cpu")
        full = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.slices: dict[str, slice] = {}
        at = 0
        for name, spec in _PARTS:
            size = mujoco.mj_stateSize(model, spec)
            self.slices[name] = slice(at, at + size)
            at += size
        if at != mujoco.mj_stateSize(model, full):
            raise ValueError(f"warp stepper: the scene's state has {mujoco.mj_stateSize(model, full) - at} "
                             "entries besides time, qpos, qvel and act (plugins?), which Warp does not hold")
        self.n = n
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        with quiet_warp(), wp.ScopedDevice(self.device):
            self.model = mjw.put_model(model)
            self.data = mjw.put_data(model, data, nworld=n, nconmax=nconmax, njmax=njmax)
        self.naconmax = int(self.data.naconmax)

    def run(self, state: np.ndarray, ctrl: np.ndarray, path_pos: np.ndarray, path_quat: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
        """Step every world from `state` (n, nstate) with servo targets `ctrl` (n, nu) and the
        wrist's mocap targets per substep `path_pos` (n, S, 3), `path_quat` (n, S, 4) wxyz:
        (the states before the last substep, the states after the S substeps), each (n, nstate)
        float64."""
        wp, mjw, d = self._wp, self._mjw, self.data
        S = path_pos.shape[1]
        with quiet_warp(), wp.ScopedDevice(self.device):   # (the first frame compiles, quietly)
            self._upload(state)
            d.ctrl.assign(np.asarray(ctrl, np.float32))
            before = state
            for j in range(S):
                if j == S - 1:
                    before = self._download(state)
                d.mocap_pos.assign(np.ascontiguousarray(path_pos[:, j, None], np.float32))
                d.mocap_quat.assign(np.ascontiguousarray(path_quat[:, j, None], np.float32))
                mjw.step(self.model, d)
            contacts = int(d.nacon.numpy()[0])
            if contacts > self.naconmax:
                raise RuntimeError(f"warp stepper: {contacts} contacts over the "
                                   f"{self.naconmax} allocated: raise nconmax")
            return before, self._download(state)

    def _upload(self, state: np.ndarray) -> None:
        d, s = self.data, self.slices
        d.time.assign(state[:, s["time"]][:, 0].astype(np.float32))
        d.qpos.assign(state[:, s["qpos"]].astype(np.float32))
        d.qvel.assign(state[:, s["qvel"]].astype(np.float32))
        if s["act"].stop > s["act"].start:
            d.act.assign(state[:, s["act"]].astype(np.float32))

    def _download(self, like: np.ndarray) -> np.ndarray:
        d, s = self.data, self.slices
        out = np.empty_like(like)
        out[:, s["time"]] = d.time.numpy()[:, None]
        out[:, s["qpos"]] = d.qpos.numpy()
        out[:, s["qvel"]] = d.qvel.numpy()
        if s["act"].stop > s["act"].start:
            out[:, s["act"]] = d.act.numpy()
        return out


__all__ = ["WarpStepper", "warp_import"]
