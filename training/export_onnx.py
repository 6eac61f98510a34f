#!/usr/bin/env python3
"""Export Swin-Descriptors to ONNX (opset 17, dynamo=False, static shapes) and write golden files.

  python training/export_onnx.py --ckpt training/runs/ship_v1/best.pt --out models/swin_desc_intermediate.onnx
  python training/export_onnx.py --config paper --random-init --out /tmp/paper.onnx --no-golden

ONNX interface (local model):
  input  "image": float32 [1, 3, S, S], S = cfg.img_size (224), RGB, x = (rgb/255 - mean) / std with
                  mean = (0.559, 0.573, 0.555), std = (0.185, 0.172, 0.176) (spec §1.1; RGB, not BGR).
  output "dense": float32 [1, D, S/4, S/4], the RAW (un-ReLU'd) test-time map at stride 4
                  (second application of output_2 dropped, spec §1.3).  Consumers:
                    detection on relu(dense) (spec §2.2-2.3),
                    descriptors = bilinear sample of dense at the refined position, then L2 (the
                    training loss uses L2-normalized raw descriptors; see models/README / STATUS),
                    pixel of feature cell p (x = col, y = row): p_pix = 4 * p_fmap + 1.5 in
                    network-input pixels (spec §2.5).

Golden files (models/golden/<stem>.*), little-endian, for the Rust parity test:
  <stem>.json        header: shapes, dtypes, offsets, normalization, source image and crop,
                     tolerance, stats of the full output (sum, sum of squares, max, min)
  (no input file: the RGB crop is regenerated from source_image under $SKYLOC_DATA; never committed)
  <stem>_input.f32   (only if small enough) the normalized NCHW input
  <stem>_dense.f32   dense[0, :golden_channels] (float32, C-order)
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from skyloc_train.swin_unet import CONFIGS, SwinUNet, SwinUNetConfig, count_params  # noqa: E402
from skyloc_train import data as D  # noqa: E402

torch.set_num_threads(int(os.environ.get("SKYLOC_TRAIN_THREADS", "1")))


class LocalGlobalExport(torch.nn.Module):
    """One pass: outputs "dense" (raw stride-4 map) and "global" (NetVLAD + WPCA, L2-normalized)."""

    def __init__(self, net, head, level):
        super().__init__()
        self.net, self.head, self.level = net, head, level
        n = len(net.cfg.depths)
        self.r = net.r0 // 2 ** max(n - 2 - level, 0)  # resolution of decoder level `level`

    def forward(self, image):
        dense, z, mids = self.net(image, train_stride8=False, return_tokens=True)
        t = mids[self.level]
        C = t.shape[2]
        g = self.head(t.transpose(1, 2).reshape(1, C, self.r, self.r))
        return dense, g


class LocalCnnGlobalExport(torch.nn.Module):
    """Two networks, one interface: "dense" from Swin-Descriptors, "global" from the separate
    small CNN + NetVLAD (train_global.py --backbone cnn), so the runtime can use either."""

    def __init__(self, net, cnn):
        super().__init__()
        self.net, self.cnn = net, cnn

    def forward(self, image):
        return self.net(image, train_stride8=False), self.cnn(image)


class LocalExport(torch.nn.Module):
    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, image):
        return self.net(image, train_stride8=False)


def load_model(a):
    if a.ckpt:
        ck = torch.load(a.ckpt, map_location="cpu", weights_only=False)
        cfg = SwinUNetConfig(**ck["cfg"])
        if a.img_size:
            cfg.img_size = a.img_size
        net = SwinUNet(cfg)
        net.load_state_dict(ck["model"])
        meta = {"ckpt": os.path.relpath(a.ckpt), "step": ck.get("step")}
    else:
        cfg = CONFIGS[a.config]()
        if a.img_size:
            cfg.img_size = a.img_size
        torch.manual_seed(0)
        net = SwinUNet(cfg)
        meta = {"ckpt": None, "random_init": True}
    return net.eval(), cfg, meta


def onnx_weights_to_fp16(path, min_elems=1024):
    """Store large float32 initializers / Constant tensors as float16 with a Cast back to float32
    (halves the file; the graph still computes in f32).  The PyTorch reference must use the
    same f16-rounded weights (done before export with --fp16-weights)."""
    import onnx
    from onnx import helper, numpy_helper, TensorProto
    m = onnx.load(path)
    g = m.graph
    new_inits, casts = [], []
    for t in list(g.initializer):
        if (t.data_type == TensorProto.FLOAT and int(np.prod(t.dims)) >= min_elems
                and np.abs(numpy_helper.to_array(t)).max() < 6e4):
            arr = numpy_helper.to_array(t).astype(np.float16)
            h = numpy_helper.from_array(arr, t.name + "__f16")
            new_inits.append(h)
            casts.append(helper.make_node("Cast", [h.name], [t.name], to=TensorProto.FLOAT, name=t.name + "__cast"))
            g.initializer.remove(t)
    for n in list(g.node):
        if n.op_type == "Constant" and n.attribute and n.attribute[0].name == "value":
            t = n.attribute[0].t
            if t.data_type == TensorProto.FLOAT and int(np.prod(t.dims)) >= min_elems:
                arr = numpy_helper.to_array(t)
                a16 = arr.astype(np.float16)
                if np.array_equal(a16.astype(np.float32), arr):  # only exactly representable constants
                    h = numpy_helper.from_array(a16, n.output[0] + "__f16")
                    new_inits.append(h)
                    casts.append(helper.make_node("Cast", [h.name], [n.output[0]], to=TensorProto.FLOAT,
                                                  name=n.output[0] + "__cast"))
                    g.node.remove(n)
    g.initializer.extend(new_inits)
    nodes = casts + list(g.node)
    del g.node[:]
    g.node.extend(nodes)
    onnx.checker.check_model(m)
    onnx.save(m, path)


def golden_crop(root, S):
    """A real reference-image crop: aero-vloc-sample map tile 0 (satellite), centre region."""
    from PIL import Image
    path = os.path.join(root, "aero-vloc-sample", "map", "0.png")
    im = np.array(Image.open(path).convert("RGB"))
    y0, x0 = 500, 320
    crop = np.ascontiguousarray(im[y0:y0 + S, x0:x0 + S])
    return crop, {"file": "aero-vloc-sample/map/0.png", "crop_xywh": [x0, y0, S, S]}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", default=None)
    ap.add_argument("--config", default="shipped", choices=sorted(CONFIGS))
    ap.add_argument("--random-init", action="store_true")
    ap.add_argument("--global-ckpt", default=None, help="train_global.py checkpoint: adds output 'global'")
    ap.add_argument("--img-size", type=int, default=0)
    ap.add_argument("--out", required=True)
    ap.add_argument("--golden-dir", default=None, help="default: <repo>/models/golden")
    ap.add_argument("--golden-stem", default=None)
    ap.add_argument("--golden-channels", type=int, default=16)
    ap.add_argument("--no-golden", action="store_true")
    ap.add_argument("--fp16-weights", action="store_true", help="store weights as float16 (+Cast); halves the file")
    ap.add_argument("--no-simplify", action="store_true", help="keep the exporter's shape arithmetic (simplify_onnx.py)")
    ap.add_argument("--no-fold", action="store_true", help="disable constant folding (keeps the compact mask labels; smaller file)")
    ap.add_argument("--data", default=None)
    a = ap.parse_args()
    net, cfg, meta = load_model(a)
    S = cfg.img_size
    names = ["dense"]
    if a.global_ckpt:
        from skyloc_train.swin_unet import NetVLAD
        g = torch.load(a.global_ckpt, map_location="cpu", weights_only=False)
        head = NetVLAD(g["C"], g["K"], g["dim"])
        head.load_state_dict(g["head"])
        if g.get("backbone", "swin") == "cnn":
            from skyloc_train.cnn_global import load_cnn_global
            wrap = LocalCnnGlobalExport(net, load_cnn_global(g)).eval()
            meta["global"] = {"backbone": "cnn", "K": g["K"], "dim": g["dim"], "C": g["C"], "step": g.get("step")}
        else:
            wrap = LocalGlobalExport(net, head.eval(), g["level"]).eval()
            meta["global"] = {"level": g["level"], "K": g["K"], "dim": g["dim"], "C": g["C"], "step": g.get("step")}
        names = ["dense", "global"]
        meta["global_ckpt"] = os.path.relpath(a.global_ckpt)
    else:
        wrap = LocalExport(net).eval()
    if a.fp16_weights:
        with torch.no_grad():
            for prm in wrap.parameters():
                if prm.numel() >= 1024 and prm.abs().max() < 6e4:
                    prm.copy_(prm.half().float())
        meta["fp16_weights"] = True
    root = D.data_root(a.data)
    crop, src = golden_crop(root, S)
    x = torch.from_numpy(D.normalize(crop))[None]
    with torch.no_grad():
        outs = wrap(x)
        outs = outs if isinstance(outs, tuple) else (outs,)
        outs = [o.numpy() for o in outs]
    ref = outs[0]
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    t = time.time()
    torch.onnx.export(wrap, (x,), a.out, opset_version=17, dynamo=False, input_names=["image"],
                      output_names=names, do_constant_folding=not a.no_fold)
    if a.fp16_weights:
        onnx_weights_to_fp16(a.out)
    if not a.no_simplify:
        from simplify_onnx import simplify
        meta["simplified"] = simplify(a.out, a.out)["nodes"]
    size = os.path.getsize(a.out)
    import onnxruntime as ort
    so = ort.SessionOptions(); so.intra_op_num_threads = 1; so.inter_op_num_threads = 1
    sess = ort.InferenceSession(a.out, so, providers=["CPUExecutionProvider"])
    oo = sess.run(names, {"image": x.numpy()})
    diff = float(np.abs(oo[0] - ref).max())
    gdiff = float(np.abs(oo[1] - outs[1]).max()) if len(names) > 1 else None
    t1 = time.time(); sess.run(names, {"image": x.numpy()}); tort = time.time() - t1
    info = {"onnx": a.out, "bytes": size, "params": count_params(net), "cfg": cfg.to_dict(),
            "output_shape": list(ref.shape), "max_abs_diff_ort_vs_torch": diff, "global_max_abs_diff_ort_vs_torch": gdiff,
            "ort_1thread_s": round(tort, 4), "export_s": round(time.time() - t, 1), **meta}
    print(json.dumps(info, indent=1))
    if a.no_golden:
        return
    here = os.path.dirname(os.path.abspath(__file__))
    gdir = a.golden_dir or os.path.join(os.path.dirname(here), "models", "golden")
    os.makedirs(gdir, exist_ok=True)
    stem = a.golden_stem or os.path.splitext(os.path.basename(a.out))[0]
    gc = min(a.golden_channels, ref.shape[1])
    # The input crop is third-party imagery: never written into the repository. Tests
    # regenerate it from `source_image` (file + crop_xywh) under $SKYLOC_DATA.
    sub = np.ascontiguousarray(ref[0, :gc]).astype("<f4")
    sub.tofile(os.path.join(gdir, stem + "_dense.f32"))
    hdr = {
        "model": os.path.basename(a.out), "model_meta": meta, "cfg": cfg.to_dict(),
        "source_image": src,
        "license_note": "the input is a crop of a reference tile in ../shared/data, regenerated by path, never committed",
        "input_u8": {"file": None, "dtype": "uint8", "layout": "HWC RGB", "shape": [S, S, 3],
                     "how_to_make": "read $SKYLOC_DATA/<source_image.file>, take the RGB pixels at "
                                    "source_image.crop_xywh (x, y, w, h): that HWC uint8 array is the input"},
        "normalization": {"scale": 1 / 255.0, "mean": D.MEAN.tolist(), "std": D.STD.tolist(),
                           "formula": "x = (rgb/255 - mean) / std, NCHW"},
        "dense": {"file": stem + "_dense.f32", "dtype": "float32 little-endian", "layout": "C-order",
                   "shape": [gc, ref.shape[2], ref.shape[3]], "channels": [0, gc],
                   "full_shape": list(ref.shape), "what": "raw stride-4 map (output 'dense')"},
        "full_stats": {"sum": float(ref.astype(np.float64).sum()), "sumsq": float((ref.astype(np.float64) ** 2).sum()),
                        "max": float(ref.max()), "min": float(ref.min()),
                        "argmax_flat": int(ref.reshape(-1).argmax())},
        "pixel_convention": "p_pix = 4 * p_fmap + 1.5 (network-input pixels, x = col, y = row)",
        "tolerance_max_abs": 1e-4,
        "ort_vs_torch_max_abs": diff,
    }
    if len(names) > 1:
        outs[1].astype("<f4").tofile(os.path.join(gdir, stem + "_global.f32"))
        hdr["global"] = {"file": stem + "_global.f32", "dtype": "float32 little-endian", "shape": list(outs[1].shape),
                         "what": "NetVLAD + PCA-whitening, L2-normalized (output 'global')",
                         "ort_vs_torch_max_abs": gdiff}
    json.dump(hdr, open(os.path.join(gdir, stem + ".json"), "w"), indent=1)
    print("golden written to", gdir, stem)


if __name__ == "__main__":
    main()
