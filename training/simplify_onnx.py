"""Folds an exported ONNX model's shape arithmetic for its one static input size.

PyTorch's exporter writes the Swin blocks' reshapes as chains of Shape / Gather / Unsqueeze /
Concat nodes; with the input fixed at [1, 3, 224, 224] they are constants. onnxscript's optimizer
folds them (2091 → ~800 nodes for the shipped model), which shortens tract's typing and
decluttering at every page start. Large tensors are left as they are, then `onnx_weights_to_fp16`
stores the float32 weights the folding produced as float16 + Cast again (they came from float16,
so exactly). The outputs must not change: onnxruntime runs both models on one seeded input and
the script fails unless they agree within MAX_ABS_DIFF.

    $PY training/simplify_onnx.py IN.onnx OUT.onnx

`export_onnx.py` runs it on every export (unless --no-simplify).
"""
import argparse
import collections
import json
import os
import shutil
import sys

import numpy as np

MAX_ABS_DIFF = 1e-6
SEED = 0


def node_count(m):
    return len(m.graph.node)


def run_ort(path, x):
    import onnxruntime as ort
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    sess = ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])
    names = [o.name for o in sess.get_outputs()]
    return names, sess.run(names, {sess.get_inputs()[0].name: x})


def simplify(src, dst):
    """Writes the folded model of `src` to `dst`; returns a summary (node counts, sizes, diffs)."""
    import onnx
    import onnxscript.optimizer
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from export_onnx import onnx_weights_to_fp16
    if os.path.abspath(src) == os.path.abspath(dst):
        kept = dst + ".unsimplified"
        shutil.copyfile(src, kept)
        try:
            return simplify(kept, dst)
        finally:
            os.remove(kept)
    m = onnx.load(src)
    before = node_count(m)
    onnx.save(onnxscript.optimizer.optimize(m), dst)
    onnx_weights_to_fp16(dst)
    out = onnx.load(dst)
    shape = [d.dim_value for d in out.graph.input[0].type.tensor_type.shape.dim]
    x = np.random.RandomState(SEED).randn(*shape).astype(np.float32)
    names, a = run_ort(src, x)
    _, b = run_ort(dst, x)
    diffs = {n: float(np.abs(p - q).max()) for n, p, q in zip(names, a, b)}
    summary = {
        "nodes": [before, node_count(out)],
        "bytes": [os.path.getsize(src), os.path.getsize(dst)],
        "ops_after": dict(collections.Counter(n.op_type for n in out.graph.node).most_common()),
        "max_abs_diff_ort": diffs,
    }
    if max(diffs.values()) > MAX_ABS_DIFF:
        raise SystemExit(f"the folded model's outputs differ: {diffs}")
    return summary


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("src")
    ap.add_argument("dst")
    a = ap.parse_args()
    print(json.dumps(simplify(a.src, a.dst), indent=1))


if __name__ == "__main__":
    main()
