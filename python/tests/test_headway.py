"""The Python package against the command line and gymnasium.

Run with ``python -m unittest discover -s python/tests`` after installing the
wheel (``cargo xtask test`` does both). ``HEADWAY_BIN`` names the ``headway``
binary (default: ``target/release/headway`` of this checkout).
"""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import tempfile
import unittest
from pathlib import Path

import numpy as np

import headway

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("HEADWAY_BIN", ROOT / "target" / "release" / "headway"))


def cli(*args):
    """Run the headway binary; its stdout."""
    r = subprocess.run([str(BIN), *map(str, args)], capture_output=True, text=True)
    if r.returncode != 0:
        raise AssertionError(f"headway {' '.join(map(str, args))} failed: {r.stderr}")
    return r.stdout


def read_trajectories(path):
    """trajectories.csv as (vehicles, steps) arrays of x, v and a."""
    with open(path) as f:
        rows = list(csv.DictReader(f))
    n = max(int(r["vehicle"]) for r in rows) + 1
    out = {k: [[] for _ in range(n)] for k in ("x_m", "v_mps", "a_mps2")}
    for r in rows:
        for k in out:
            out[k][int(r["vehicle"])].append(float(r[k]))
    return {k: np.array(v) for k, v in out.items()}


class SingleEnvironment(unittest.TestCase):
    def test_passes_gymnasium_check_env(self):
        from gymnasium.utils.env_checker import check_env

        check_env(headway.CarFollowingEnv(seed=1), skip_render_check=True)

    def test_reward_and_info_are_the_reward_terms_of_the_step(self):
        env = headway.CarFollowingEnv(leaders="ngsim", time_gap=1.5, seed=4)
        env.reset(seed=4)
        prev, rows = 0.0, []
        for k in range(50):
            before = env.raw_obs()
            a = 1.5 * math.sin(0.3 * k)
            obs, r, term, trunc, info = env.step([a])
            v, dv, s, t = env.raw_obs()
            rows.append((s, v, v + dv, t, info["accel_mps2"], prev, r, info))
            prev = info["accel_mps2"]
            self.assertEqual(t, 1.5)
            self.assertAlmostEqual(info["reward"], r)
            if term or trunc:
                break
        g, v, vl, t, a, ap, r, infos = zip(*rows)
        terms = headway.reward_terms(g, v, vl, t, a, ap)
        np.testing.assert_array_equal(terms["total"], np.array(r))
        for key in ("f_ttc", "f_eff", "f_jerk", "f_speed", "f_fuel", "f_cth", "f_gap"):
            np.testing.assert_array_equal(terms[key], [i[key] for i in infos], err_msg=key)

    def test_same_seed_same_episode_and_bad_input_is_named(self):
        a, b = (headway.CarFollowingEnv(leaders="ou", seed=9) for _ in range(2))
        oa, ia = a.reset(seed=9)
        ob, ib = b.reset(seed=9)
        np.testing.assert_array_equal(oa, ob)
        self.assertEqual(ia, ib)
        with self.assertRaisesRegex(ValueError, "time_gap"):
            headway.CarFollowingEnv(time_gap=-1.0)
        with self.assertRaisesRegex(ValueError, "no_such.csv"):
            headway.CarFollowingEnv(leaders="no_such.csv")
        with self.assertRaisesRegex(ValueError, "reset"):
            headway.CarFollowingEnv(leaders="ou").step([0.0])


    def test_random_policy_loop_as_in_the_sb3_example(self):
        """python/README.md's loop with a random policy in place of TD3."""
        env = headway.CarFollowingEnv(seed=11)
        env.action_space.seed(11)
        obs, _ = env.reset(seed=11)
        episodes, total = 0, 0.0
        for _ in range(2000):
            obs, r, term, trunc, _ = env.step(env.action_space.sample())
            total += r
            if term or trunc:
                episodes += 1
                obs, _ = env.reset()
        self.assertTrue(math.isfinite(total))
        self.assertTrue(env.observation_space.contains(obs))
        offset, scale = env.obs_normalisation
        np.testing.assert_array_equal(obs, (env.raw_obs().astype(np.float32) - offset) / scale)


    def test_registered_with_gymnasium(self):
        import gymnasium as gym

        env = gym.make("headway/CarFollowing-v0", leaders="ou", time_gap=2.0, seed=3)
        obs, info = env.reset(seed=3)
        self.assertEqual((obs.shape, info["time_gap_s"]), ((4,), 2.0))
        venv = gym.make_vec("headway/CarFollowing-v0", num_envs=3, vectorization_mode="vector_entry_point", leaders="ou")
        self.assertEqual(venv.reset(seed=1)[0].shape, (3, 4))


class VectorEnvironment(unittest.TestCase):
    def test_autoreset_keeps_the_final_obs_of_every_ended_episode(self):
        n = 4
        venv = headway.VecCarFollowingEnv(n, leaders="ou", time_gap=1.0, seed=5)
        obs, info = venv.reset(seed=5)
        self.assertEqual(obs.shape, (n, 4))
        self.assertEqual(obs.dtype, np.float32)
        np.testing.assert_array_equal(info["time_gap_s"], [1.0] * n)
        ended = 0
        for _ in range(3000):
            obs, r, term, trunc, info = venv.step(np.full(n, -0.5, np.float32))
            self.assertEqual(r.shape, (n,))
            if "final_obs" in info:
                done = term | trunc
                np.testing.assert_array_equal(info["_final_obs"], done)
                ended += int(done.sum())
        self.assertGreater(ended, 0, "no episode ended in 3000 steps")
        self.assertTrue(venv.observation_space.contains(obs))

class ScienceAgainstTheCommandLine(unittest.TestCase):
    def setUp(self):
        self.tmp = Path(tempfile.mkdtemp())

    def test_simulate_platoon_and_idm_accel_equal_headway_simulate(self):
        cli("simulate", "--seed", 3, "--followers", 6, "--time-gap", 1.5, "--out", self.tmp / "s")
        ref = read_trajectories(self.tmp / "s" / "trajectories.csv")
        sim = headway.simulate_platoon(headway.ou_leader(3), "idm", 1.5, seed=3, followers=6)
        for k in ("x_m", "v_mps", "a_mps2"):
            np.testing.assert_array_equal(sim[k], ref[k], err_msg=k)
        # IDM's command from each follower's state at step k is its
        # acceleration over the step to k + 1, where the speed stays positive.
        x, v, a, L = sim["x_m"], sim["v_mps"], sim["a_mps2"], sim["length_m"]
        gap = x[:-1, :-1] - x[1:, :-1] - L[:-1, None]
        cmd = headway.idm_accel(v[1:, :-1], v[:-1, :-1] - v[1:, :-1], gap, 1.5)
        moving = v[1:, 1:] > 0.0
        np.testing.assert_allclose(cmd[moving], a[1:, 1:][moving], rtol=0, atol=1e-12)

    def test_edie_fd_equals_headway_fd(self):
        cli("fd", "--seed", 2, "--followers", 60, "--time-gap", 1.5, "--out", self.tmp / "f")
        ref = json.loads((self.tmp / "f" / "fd.json").read_text())
        sim = headway.simulate_platoon(headway.ou_leader(2), "idm", 1.5, seed=2, followers=60)
        fd = headway.edie_fd(sim, seed=2)
        self.assertEqual(fd["capacity_veh_h"], ref["capacity_veh_h"])
        self.assertEqual(fd["optimal_density_veh_km"], ref["optimal_density_veh_km"])
        self.assertEqual(fd["points"], ref["points"])

    def test_fuel_rate_equals_headway_fuel_on_recorded_followers(self):
        events = self.tmp / "two.csv"
        src = ROOT / "data" / "ngsim-i80" / "zhu2020-test" / "events.csv.gz"
        import gzip

        with gzip.open(src, "rt") as f, open(events, "w") as out:
            rows = [r for r in csv.reader(f)]
            out.write(",".join(rows[0]) + "\n")
            for r in rows[1:]:
                if r[0] in ("0", "1"):
                    out.write(",".join(r) + "\n")
        cli("fuel", "--events", events, "--out", self.tmp / "u")
        ref = json.loads((self.tmp / "u" / "fuel.json").read_text())["ngsim_trips"]["fuel_l"]
        total = 0.0
        for ev in ("0", "1"):
            v = np.array([float(r[4]) for r in rows[1:] if r[0] == ev])
            a = np.diff(v) / 0.1
            total += math.fsum(headway.fuel_rate(v[1:], a) * 0.1)
        self.assertAlmostEqual(total, ref, delta=1e-12 * ref)


class OutsideActorToTheFirmware(unittest.TestCase):
    """An actor written as PyTorch writes one (Sub/Div normalisation, Gemm,
    Relu, ..., Gemm, Tanh, Mul/Add output map), built with onnx alone."""

    def build_actor(self, path):
        """The shipped policy's weights (actor.json: W stored n_in x n_out per
        layer, then b) as a torch-style graph: Linear weights n_out x n_in,
        Gemm with transB = 1. Returns the float actor in numpy."""
        import onnx
        from onnx import TensorProto, helper, numpy_helper

        p = json.loads((ROOT / "policies" / "td3-i80" / "actor.json").read_text())["policy"]
        sizes, params = p["net"]["sizes"], np.array(p["net"]["params"], np.float32)
        layers, at = [], 0
        for n_in, n_out in zip(sizes[:-1], sizes[1:]):
            w = params[at : at + n_in * n_out].reshape(n_in, n_out).T.copy()
            at += n_in * n_out
            b = params[at : at + n_out].copy()
            at += n_out
            layers.append((w, b))
        offset = np.array([p["obs_offset"]], np.float32)
        scale = np.array([p["obs_scale"]], np.float32)
        inits = [
            numpy_helper.from_array(offset, "offset"),
            numpy_helper.from_array(scale, "scale"),
            numpy_helper.from_array(np.array(p["action_half_range"], np.float32), "half"),
            numpy_helper.from_array(np.array(p["action_centre"], np.float32), "centre"),
        ]
        nodes = [
            helper.make_node("Sub", ["obs", "offset"], ["x0"]),
            helper.make_node("Div", ["x0", "scale"], ["h0"]),
        ]
        for i, (w, b) in enumerate(layers):
            inits += [numpy_helper.from_array(w, f"fc{i}.weight"), numpy_helper.from_array(b, f"fc{i}.bias")]
            nodes.append(helper.make_node("Gemm", [f"h{i}", f"fc{i}.weight", f"fc{i}.bias"], [f"z{i}"], transB=1))
            act = "Relu" if i < len(layers) - 1 else "Tanh"
            nodes.append(helper.make_node(act, [f"z{i}"], [f"h{i + 1}"]))
        nodes += [
            helper.make_node("Mul", [f"h{len(layers)}", "half"], ["m"]),
            helper.make_node("Add", ["m", "centre"], ["accel"]),
        ]
        graph = helper.make_graph(
            nodes,
            "actor",
            [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", 4])],
            [helper.make_tensor_value_info("accel", TensorProto.FLOAT, ["batch", 1])],
            inits,
        )
        model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
        onnx.checker.check_model(model)
        onnx.save(model, path)

        def float_actor(s):
            h = (np.asarray(s, np.float32) - offset[0]) / scale[0]
            for i, (w, b) in enumerate(layers):
                z = w @ h + b
                h = np.maximum(z, 0.0) if i < len(layers) - 1 else np.tanh(z)
            return float(p["action_centre"] + p["action_half_range"] * h[0])

        return float_actor

    def test_export_and_drive_the_native_firmware(self):
        tmp = Path(tempfile.mkdtemp())
        float_actor = self.build_actor(tmp / "actor.onnx")
        report = headway.export_onnx_actor(tmp / "actor.onnx", tmp / "out")
        self.assertTrue((tmp / "out" / "policy.hwp").is_file())
        self.assertTrue(report["open_loop"]["goal_met"], report["open_loop"])
        fw = headway.Firmware(tmp / "out" / "policy.hwp")
        self.assertEqual(fw.policy_id, headway.Firmware((tmp / "out" / "policy.hwp").read_bytes()).policy_id)
        # Closed loop behind a leader at 20 m/s, from 18 m/s and 40 m:
        # the firmware's command against the float actor's on each state.
        v, s, v_lead, t_gap, dt = 18.0, 40.0, 20.0, 1.5, 0.1
        worst = 0.0
        for k in range(300):
            a = fw.step(s, v_lead - v, v, t_gap)
            if k >= 5:
                worst = max(worst, abs(a - float_actor([v, v_lead - v, s, t_gap])))
            v_next = max(v + a * dt, 0.0)
            s += (v_lead - 0.5 * (v + v_next)) * dt
            v = v_next
            self.assertGreater(s, 0.0)
        self.assertLess(worst, 0.05)
        cycles, not_active, _, rx_errors = fw.stats
        self.assertEqual((cycles, not_active, rx_errors), (300, 0, 0))
        self.assertLess(abs(s - (2.0 + 20.0 * t_gap)), 2.0, "settled near S* = S0 + vT")
        with self.assertRaisesRegex(ValueError, "blob"):
            headway.Firmware(b"not a blob")


if __name__ == "__main__":
    unittest.main()
