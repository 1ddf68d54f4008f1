"""Steps per second of headway.VecCarFollowingEnv, beside a pure-Python step.

    python python/benches/vec_env.py        # after `pip install ./python`

Each figure is the median of 5 runs of at least 2 s of stepping with a
constant action (leaders "train", T drawn, seed 1); the vector environment
runs on one thread. The pure-Python reference steps one car-following
environment in a plain loop with the same work per step: the §1 kinematics
(speed clipped at 0, gap from the leader's next speed), TTC, the log-normal
time-gap efficiency, the jerk, speed and VT-CPFM-1 fuel terms of §2, and the
collision and end-of-event checks. Its numbers are not the environment's
bits; it stands for what a gymnasium environment written in Python costs.
"""

from __future__ import annotations

import math
import statistics
import sys
import time

import numpy as np

import headway


def rate(step, steps_per_call, seconds=2.0):
    """Median steps/s over 5 runs, by wall clock and by this thread's CPU time
    (on a shared machine the second is the single-core speed)."""
    wall, cpu = [], []
    for _ in range(5):
        n, t0, c0 = 0, time.perf_counter(), time.thread_time()
        while time.perf_counter() - t0 < seconds:
            for _ in range(50):
                step()
            n += 50 * steps_per_call
        wall.append(n / (time.perf_counter() - t0))
        cpu.append(n / (time.thread_time() - c0))
    return statistics.median(wall), statistics.median(cpu)


class PythonEnv:
    """One environment in pure Python over the leader speeds of an event."""

    def __init__(self, leader, v0, s0, t_gap=1.5, dt=0.1):
        self.leader, self.v0, self.s0, self.t, self.dt = leader, v0, s0, t_gap, dt
        self.reset()

    def reset(self):
        self.i, self.v, self.s, self.a_prev = 0, self.v0, self.s0, 0.0

    def step(self, a):
        dt = self.dt
        a = min(max(a, -4.0), 2.0)
        v1 = max(self.v + a * dt, 0.0)
        a_real = (v1 - self.v) / dt
        vl1 = self.leader[self.i + 1]
        s1 = self.s + (vl1 - v1) * dt
        if s1 <= 0.0:
            self.reset()
            return -50.0, True
        ttc = s1 / (v1 - vl1) if v1 > vl1 else math.inf
        f_ttc = math.log(ttc / 4.0) if 0.0 < ttc <= 4.0 else 0.0
        h = max((s1 - 2.0) / max(v1, 0.1), 1e-3)
        f_eff = math.exp(-((math.log(h) - math.log(self.t)) ** 2) / (2 * 0.5**2)) / (h * 0.5 * math.sqrt(2 * math.pi))
        jerk = (a_real - self.a_prev) / dt
        f_jerk = -(jerk * jerk) / 3600.0
        f_speed = -1.0 if v1 > 25.0 else 0.0
        power = (1200.0 * 9.81 * (0.0015 + 0.0003 * v1) + 0.5 * 1.2 * 0.3 * 2.2 * v1 * v1 + 1200.0 * a_real) * v1 / 1000.0
        fuel = 0.000341 + 0.0000583 * power + 0.000001 * power * power if power > 0 else 0.000341
        f_fuel = -fuel / max(v1, 0.1)
        self.v, self.s, self.a_prev = v1, s1, a_real
        self.i += 1
        done = self.i + 1 >= len(self.leader)
        if done:
            self.reset()
        return f_ttc + f_eff + f_jerk + f_speed + f_fuel, done


def main():
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}, headway {headway.__version__}")
    rows = []
    for n in (1, 64, 1024):
        venv = headway.VecCarFollowingEnv(n, seed=1)
        venv.reset(seed=1)
        actions = np.zeros(n, np.float32)
        rows.append((f"VecCarFollowingEnv, n = {n}", rate(lambda: venv.step(actions), n)))
    env = headway.CarFollowingEnv(seed=1)
    env.reset(seed=1)

    def single():
        _, _, term, trunc, _ = env.step(0.0)
        if term or trunc:
            env.reset()

    rows.append(("CarFollowingEnv (gymnasium, one step per call)", rate(single, 1)))
    leader, _ = headway.ou_leader(1)
    py = PythonEnv(list(leader), float(leader[0]), 30.0)
    rows.append(("pure-Python step of the same dynamics", rate(lambda: py.step(0.0), 1)))
    base = rows[-1][1][1]
    print("| environment | steps/s, wall (median of 5) | steps/s, thread CPU time | against pure Python (CPU time) |")
    print("|---|---|---|---|")
    for name, (wall, cpu) in rows:
        print(f"| {name} | {wall / 1e6:.3f} M | {cpu / 1e6:.3f} M | {cpu / base:.0f}x |")


if __name__ == "__main__":
    main()
