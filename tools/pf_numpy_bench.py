#!/usr/bin/env python3
"""A straightforward NumPy implementation of graspd's particle filter, timed per frame.

The same filter as `graspd::estimate::particle_filter` for x and y at N = 32768:
- `default`: marginalized variant (position sampled, velocity/acceleration means per particle
  with a shared covariance), Student-t likelihood with ν = 3, systematic resampling every frame;
- `paper`: paper B's bootstrap filter (s, v, a sampled), Gaussian likelihood, multinomial
  resampling by binary search (np.searchsorted) in the cumulative weights.
Vectorized NumPy, one array operation per step, no Python loop over particles.

    python3 tools/pf_numpy_bench.py [--frames 300]

Prints milliseconds per frame (update of both axes + 1 s prediction), wall clock and CPU time,
beside the Rust filter's figures from `cargo run --release --example pf_timing` (run here, the
same moment, so that machine load affects both alike), and the ratios.

Both sides run on one thread: the BLAS that NumPy calls for its dot products is held to one
thread (OPENBLAS_NUM_THREADS etc., unless set already), as the Rust filter uses one. Left to
itself, OpenBLAS starts a thread per core whose busy waiting, on a loaded machine, counted
ten times NumPy's own CPU time (49 ms instead of 4.6 ms per frame at load 6 on 2 cores).
"""

import argparse
import json
import os
import re
import subprocess
import time

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402  (after the thread settings, which it reads on import)

N = 32768
DT = 1.0 / 30.0
T = 0.033
Q = (4e-6, 2e-6, 1e-7)
R = 1e-4
SV, SA = 0.3, 0.5


class Axis:
    def __init__(self, rng, z, variant):
        self.rng = rng
        self.variant = variant
        self.s = z + np.sqrt(R) * rng.standard_normal(N)
        if variant == "default":
            self.v = np.zeros(N)
            self.a = np.zeros(N)
            self.P = np.array([[SV * SV, 0.0], [0.0, SA * SA]])
        else:
            self.v = SV * rng.standard_normal(N)
            self.a = SA * rng.standard_normal(N)
        self.est = (z, 0.0, 0.0)

    def update(self, dt, z):
        scale = dt / T
        q1, q2, q3 = (q * scale for q in Q)
        if self.variant == "default":
            an = np.array([dt, 0.5 * dt * dt])
            pa = self.P @ an
            S = an @ pa + q1
            K = pa / S
            P = self.P - np.outer(K, pa)
            Al = np.array([[1.0, dt], [0.0, 1.0]])
            self.P = Al @ P @ Al.T + np.diag([q2, q3])
            e = np.sqrt(S) * self.rng.standard_normal(N)
            self.s += an[0] * self.v + an[1] * self.a + e
            self.a += K[1] * e
            self.v += K[0] * e + dt * self.a
            d2 = (z - self.s) ** 2
            w = 1.0 / (1.0 + d2 / (3.0 * R)) ** 2
        else:
            n = self.rng.standard_normal((3, N))
            self.s += self.v * dt + 0.5 * dt * dt * self.a + np.sqrt(q1) * n[0]
            self.v += self.a * dt + np.sqrt(q2) * n[1]
            self.a += np.sqrt(q3) * n[2]
            lw = -((z - self.s) ** 2) / (2.0 * R)
            w = np.exp(lw - lw.max())
        w /= w.sum()
        self.est = (w @ self.s, w @ self.v, w @ self.a)
        c = np.cumsum(w)
        if self.variant == "default":
            u = (self.rng.random() + np.arange(N)) / N
        else:
            u = self.rng.random(N)
        idx = np.minimum(np.searchsorted(c, u, side="right"), N - 1)
        self.s, self.v, self.a = self.s[idx], self.v[idx], self.a[idx]

    def predict(self, tau):
        s, v, a = self.est
        return s + v * tau + 0.5 * a * tau * tau


def run(variant, frames):
    rng = np.random.default_rng(1)
    ax, ay = Axis(rng, 0.1, variant), Axis(rng, 0.4, variant)
    start = time.perf_counter()
    cpu = time.process_time()
    for k in range(1, frames + 1):
        t = k * DT
        ax.update(DT, 0.1 + 0.06 * t + 0.003 * rng.standard_normal())
        ay.update(DT, 0.4 + 0.003 * rng.standard_normal())
        ax.predict(1.0), ay.predict(1.0)
    wall = (time.perf_counter() - start) / frames
    cpu = (time.process_time() - cpu) / frames
    return wall, cpu, ax.est


def rust_times(frames):
    """{variant: (wall ms, CPU ms)} from the Rust example, or {} when it cannot run."""
    try:
        out = subprocess.run(["cargo", "run", "-q", "--release", "--example", "pf_timing",
                              str(frames)], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return {}
    found = {}
    for m in re.finditer(r"(\w+) rust: ([0-9.]+) ms/frame wall, ([0-9.]+) ms CPU", out):
        found[m.group(1)] = (float(m.group(2)), float(m.group(3)))
    return found


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=300)
    args = ap.parse_args()
    print(f"NumPy {np.__version__}, N = {N} particles per axis, x and y, {args.frames} frames")
    rust = rust_times(args.frames)
    for variant in ["default", "paper"]:
        wall, cpu, _ = run(variant, args.frames)
        line = f"{variant:8s} NumPy: {wall * 1e3:.3f} ms/frame wall, {cpu * 1e3:.3f} ms CPU"
        if variant in rust:
            rw, rc = rust[variant]
            line += (f" | Rust: {rw:.3f} ms wall, {rc:.3f} ms CPU"
                     f" | NumPy/Rust: {wall * 1e3 / rw:.1f}x wall, {cpu * 1e3 / rc:.1f}x CPU")
        print(line)


if __name__ == "__main__":
    main()
