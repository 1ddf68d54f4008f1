"""An actor trained anywhere, to the firmware: ONNX in, ``policy.hwp`` out.

The ONNX graph is read as ``headway export`` reads it: input
``float[N, 4]`` ``(v, Δv, S, T)`` in SI units, output ``float[N, 1]`` in
m/s², nodes Gemm / MatMul (+ Add), Relu, Tanh and elementwise Add / Sub /
Mul / Div with constants (what ``torch.onnx.export`` writes for an MLP
actor with its normalisation and output map). :class:`headway.Firmware`
then runs the blob in the firmware controller.
"""

from __future__ import annotations

import json

from . import _headway


def export_onnx_actor(path, out_dir, events=None, data=None):
    """Quantise the ONNX actor at ``path`` into ``out_dir``.

    Writes ``policy.hwp``, ``quant_report.json`` / ``.md`` and
    ``closed_loop.csv`` (float against fixed point in closed loop over
    ``events``, default the 403 NGSIM test events) and returns the
    quantisation report as a dict. Nothing is written when a step fails.
    """
    text = _headway.export_onnx_actor(
        str(path), str(out_dir), None if events is None else str(events), None if data is None else str(data)
    )
    return json.loads(text)
