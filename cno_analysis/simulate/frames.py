"""The recorded trajectory of a run: frames every ``stride`` steps plus the last, and the
smallest pair distance of every sample."""

from __future__ import annotations

import array

import numpy as np

__all__ = ["Recorder"]


class Recorder:
    """Frames every ``stride`` steps plus the last; per-sample distances."""

    def __init__(self, n: int, steps: int, stride: int, inverse=None):
        self.stride = stride
        self.inverse = inverse
        frames = len(range(0, steps, stride)) + 1
        self.t = np.zeros(frames)
        # filled now: the pages are faulted in here in one sequential pass, not by the
        # gathers of every frame (measured: 5 ms here against 14 ms there, fig5 N = 1e4)
        self.state = np.empty((frames, n, 3))
        self.state.fill(0.0)
        self.desired = np.empty((frames, n, 2))
        self.desired.fill(0.0)
        self.reference = np.zeros((frames, 2))
        self.mean_nearest = np.zeros(frames)
        self.count = 0
        # 8 bytes a sample (a list of Python floats took ~32): runs may have 1e8 steps
        self.sample_t = array.array("d")
        self.min_dist = array.array("d")
        self.last_frame_k = -1

    def sample(self, k, t, q, Pd, ref4, smallest, near2, radius, final=False):
        self.sample_t.append(float(t))
        self.min_dist.append(float(smallest))
        if final or k % self.stride == 0:
            self.frame(k, t, q, Pd, ref4, near2, radius)

    def frame(self, k, t, q, Pd, ref4, near2, radius):
        """Record a frame (without a sample); once per step k."""
        if self.last_frame_k == k:
            return
        self.last_frame_k = k
        i = self.count
        self.t[i] = t
        if self.inverse is None:
            self.state[i] = q
            self.desired[i] = Pd
        else:   # straight into the frame, without a temporary
            np.take(q, self.inverse, axis=0, out=self.state[i])
            np.take(Pd, self.inverse, axis=0, out=self.desired[i])
        self.reference[i] = ref4[:2]
        near = np.sqrt(near2)
        near = near[near < radius]
        self.mean_nearest[i] = float(np.mean(near)) if near.size else np.nan
        self.count += 1

    def arrays(self):
        c = self.count
        if c == len(self.t):   # every frame filled (a run that ended): no copy needed
            return self.t, self.state, self.desired, self.reference, self.mean_nearest
        return (self.t[:c].copy(), self.state[:c].copy(), self.desired[:c].copy(),
                self.reference[:c].copy(), self.mean_nearest[:c].copy())
