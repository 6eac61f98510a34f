#!/usr/bin/env python3
"""The GPU run's command in its CPU smoke mode (run: python training/tests/test_gpu_run.py; also
works with pytest): training/gpu/run.py --smoke must train, validate, train the global head,
export an ONNX that onnxruntime runs, and leave at most 8 files of at most 16 MiB. And the packer
must write a folder the training sources read, within its size (one source, to stay quick)."""
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
TRAINING = os.path.dirname(HERE)
REPO = os.path.dirname(TRAINING)
sys.path.insert(0, TRAINING)


def test_the_gpu_command_runs_end_to_end_in_smoke_mode():
    with tempfile.TemporaryDirectory() as out:
        subprocess.run([sys.executable, os.path.join(TRAINING, "gpu", "run.py"), "--out", out, "--smoke"],
                       check=True, cwd=REPO)
        files = sorted(os.listdir(out))
        assert files == ["args.json", "candidate.onnx", "curves.png", "global.pt", "local.pt", "log.csv", "val.json"], files
        assert all(os.path.getsize(os.path.join(out, f)) <= 16 * 1024 * 1024 for f in files)
        args = json.load(open(os.path.join(out, "args.json")))
        assert args["steps"] == 2 and args["batch"] == 2 and args["device"] == "cpu", args
        val = json.load(open(os.path.join(out, "val.json")))
        assert set(val) >= {"before", "after"} and np.isfinite(val["after"]["all/loss"]), val
        import onnxruntime as ort
        s = ort.InferenceSession(os.path.join(out, "candidate.onnx"), providers=["CPUExecutionProvider"])
        inp = s.get_inputs()[0]
        x = np.zeros([1, 3, 224, 224], np.float32)
        outs = {o.name: v for o, v in zip(s.get_outputs(), s.run(None, {inp.name: x}))}
        assert "global" in outs and outs["global"].shape[-1] == 256, {k: v.shape for k, v in outs.items()}


def test_the_packer_writes_a_readable_folder():
    sys.path.insert(0, os.path.join(TRAINING, "gpu"))
    import pack
    from skyloc_train import data as D
    root = D.data_root(None)
    with tempfile.TemporaryDirectory() as out:
        size = pack.pack(root, out, 75, 3)
        assert 0 < size <= 30e6, size
        packed, raw = D.load_sources(out, pack.REGION_REFS), D.load_sources(root, pack.REGION_REFS)
        srif = "srif-optical-optical"
        assert {k: len(v) for k, v in packed.items() if k != srif} == {k: len(v) for k, v in raw.items() if k != srif}
        kept = sorted(int(p.name) for p in packed[srif])
        assert kept == [k for k in sorted(int(p.name) for p in raw[srif]) if k <= 40 or k % 3 == 0], kept[:50]
        split = D.make_split(packed)
        assert split["val"][srif] == D.make_split(raw)["val"][srif], "the held-out pairs are all packed"
        # The ground truth is the same (same pixel sizes).
        assert all((a.H_ab == b.H_ab).all() for a, b in zip(packed[srif], [p for p in raw[srif] if int(p.name) in kept]))
        # The same pixel sizes (every ground-truth transform still holds), near the same pixels.
        cache = D.ImageCache()
        for name in ("srif-optical-optical", "akagi-uav-satellite"):
            a, b = raw[name][0].a, packed[name][0].a
            ia, ib = cache.rgb(a), cache.rgb(b)
            assert ia.shape == ib.shape and np.abs(ia.astype(int) - ib.astype(int)).mean() < 4.0


if __name__ == "__main__":
    for name, fn in list(globals().items()):
        if name.startswith("test_"):
            fn()
            print("ok", name)
