#!/usr/bin/env python3
"""Run a headway ONNX actor in onnxruntime; print the commands as JSON.

Usage: onnx_actor.py ACTOR_ONNX STATES_JSON

STATES_JSON is a list of [v, dv, S, T] lists. The script checks the graph's
interface (one float input [N, 4] named "obs", one float output [N, 1] named
"accel", batch dimension symbolic), runs all states as one batch and then
the first ten one at a time (dynamic batch), and prints
  {"batch": [a, ...], "single": [a, ...], "input": NAME, "output": NAME}
with a in m/s^2 (float64 of the float32 outputs).

Exit status 2 with a message on stderr when onnxruntime or numpy is missing,
1 on any other error (message on stderr).
"""
import json
import sys

try:
    import numpy as np
    import onnxruntime as ort
except ImportError as e:  # the Rust side turns this into skip-or-fail
    print(f"onnxruntime/numpy not importable: {e}", file=sys.stderr)
    sys.exit(2)


def main(model_path: str, states_path: str) -> int:
    with open(states_path, encoding="utf-8") as f:
        states = np.asarray(json.load(f), dtype=np.float32)
    if states.ndim != 2 or states.shape[1] != 4:
        print(f"{states_path}: expected a list of 4-vectors, got shape {states.shape}", file=sys.stderr)
        return 1
    sess = ort.InferenceSession(model_path, providers=["CPUExecutionProvider"])
    inputs, outputs = sess.get_inputs(), sess.get_outputs()
    if len(inputs) != 1 or len(outputs) != 1:
        print(f"{model_path}: {len(inputs)} inputs, {len(outputs)} outputs (expected 1 and 1)", file=sys.stderr)
        return 1
    inp, out = inputs[0], outputs[0]
    if inp.type != "tensor(float)" or len(inp.shape) != 2 or inp.shape[1] != 4 or isinstance(inp.shape[0], int):
        print(f"{model_path}: input {inp.name} is {inp.type} {inp.shape} (expected float [N, 4])", file=sys.stderr)
        return 1
    if out.type != "tensor(float)" or len(out.shape) != 2 or out.shape[1] != 1:
        print(f"{model_path}: output {out.name} is {out.type} {out.shape} (expected float [N, 1])", file=sys.stderr)
        return 1
    (batch,) = sess.run([out.name], {inp.name: states})
    single = [float(sess.run([out.name], {inp.name: states[i : i + 1]})[0][0, 0]) for i in range(min(10, len(states)))]
    json.dump(
        {"batch": [float(a) for a in batch[:, 0]], "single": single, "input": inp.name, "output": out.name},
        sys.stdout,
    )
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 3:
        print(__doc__, file=sys.stderr)
        sys.exit(1)
    try:
        sys.exit(main(sys.argv[1], sys.argv[2]))
    except Exception as e:  # name the file that failed
        print(f"{sys.argv[1]}: {e}", file=sys.stderr)
        sys.exit(1)
