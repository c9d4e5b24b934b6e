#!/usr/bin/env python3
"""Notebook-style tour of zhskin from Python (docs/python.md): bake, fit and shade the default
character, then plot the held-out error per frame with matplotlib.

Each "cell" below is what one would type into a notebook. Run it as a script, headless:

    PYTHONPATH=build/python /usr/bin/python3 examples/notebook_style.py --out out/notebook

It writes into OUT the bake and the model (the same files `zhskin bake` and `zhskin fit` write, so
the CLI can run on them: `zhskin eval OUT/BCN_Epileptic.zhmodel --bake OUT/BCN_Epileptic.zhbake`),
shade.npy (a held-out pose's RGB shades), numbers.json (what it measured) and heldout_error.png.
Small settings keep it under a minute; the shipped ones are zhskin.bake(c) and zhskin.fit(bake).
"""
import argparse
import json
import os
import sys

import matplotlib
import numpy as np

if "ipykernel" not in sys.modules:
    matplotlib.use("Agg")  # headless: the figure goes to a file
import matplotlib.pyplot as plt  # noqa: E402

import zhskin  # noqa: E402

CHARACTER = "/usr/share/assimp/models/X/BCN_Epileptic.X"
FOREST = "/usr/share/blender/datafiles/studiolights/world/forest.exr"

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--out", default="out/notebook", help="output folder")
parser.add_argument("--eval-rays", type=int, default=64, help="ground-truth rays per vertex and kernel")
parser.add_argument("--eval-frames", type=int, default=2, help="held-out frames with ground truth")
args = parser.parse_args()
os.makedirs(args.out, exist_ok=True)

# %% The character and the lighting
character = zhskin.load_character(CHARACTER)
lighting = zhskin.project_environment(FOREST)  # (16, 3) RGB SH, bands 0..3
print(character, "clips:", [clip.name for clip in character.clips])

# %% Bake: SH visibility per frame and vertex, ray-cast (small settings; the default is the shipped bake)
bake = zhskin.bake(character, frames=24, rays=128, augment="shuffle:100,box:100", augment_rays=64)
print(bake, "features", bake.features.shape, "visibility", bake.visibility.shape)
bake_path = os.path.join(args.out, character.name + ".zhbake")
bake.save(bake_path)

# %% Fit the shipped pose-code model of the SH visibility (fewer training steps than shipped)
model = zhskin.fit(bake, steps=300)
model_path = os.path.join(args.out, character.name + ".zhmodel")
model.save(model_path)
print(model, f"{model.model_mb:.2f} MB, hold-out {model.holdout}: frames {list(model.heldout_frames)} held out")

# %% Shade a held-out pose: every vertex's RGB under the map, Phong 16, from a framing viewpoint
heldout = [int(f) for f in model.heldout_frames]
engine = zhskin.ShadeEngine(model)
eye = zhskin.framing_eye(character)
rgb = engine.shade(bake.pose(heldout[0]), lighting, "phong:16", eye)  # (V, 3) float32
np.save(os.path.join(args.out, "shade.npy"), rgb)
print(f"shaded {rgb.shape[0]} vertices at frame {heldout[0]}: mean RGB {rgb.mean(axis=0)}")

# %% The held-out visibility error per frame, from the arrays: sum_p |v^ - v|^2 / sum_p |v|^2 (METHOD.md 7)
predicted = model.predict_sh(bake, heldout).astype(np.float64)  # (H, V, 16)
baked = bake.visibility[heldout].astype(np.float64)
per_frame = ((predicted - baked) ** 2).sum(axis=(1, 2)) / (baked**2).sum(axis=(1, 2))
print("held-out visibility error per frame:", np.round(per_frame, 4))

# %% Evaluate: every method against ray-traced ground truth (zhskin eval's JSON, as a dict)
report = zhskin.evaluate(model, bake, env=FOREST, rays=args.eval_rays, frames=args.eval_frames)
methods = report["methods"]
print("shading error (SH lighting), phong_8:",
      {name: round(m["shading_error"]["sh"]["phong_8"]["mean"], 4) for name, m in methods.items()
       if m["shading_error"]["sh"]["phong_8"]})

# %% Plot the held-out error per frame, beside the paper's linear model and the per-vertex mean
fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4))
frames = report["heldout_frames"]
for name, style in (("model", "o-"), ("paper_linear", "s--"), ("mean", "^:")):
    left.plot(frames, report["frame_visibility_error"][name], style, label=name)
left.set(xlabel="held-out bake frame", ylabel="visibility error", title=f"{character.name}: held-out frames")
left.set_xticks(frames)
left.legend()
kernels = list(methods["model"]["shading_error"]["sh"])
width = 0.27
for i, name in enumerate(("model", "paper_linear", "unshadowed")):
    errors = [methods[name]["shading_error"]["sh"][k]["mean"] for k in kernels]
    right.bar(np.arange(len(kernels)) + (i - 1) * width, errors, width, label=name)
right.set_xticks(np.arange(len(kernels)), kernels, rotation=30)
right.set(ylabel="relative RMS shading error", title="vs ray-traced truth (SH lighting)")
right.legend(loc="upper left")
fig.tight_layout()
figure_path = os.path.join(args.out, "heldout_error.png")
fig.savefig(figure_path, dpi=100)

# %% What was measured, for the CLI to check (tests/python/test_notebook.py)
numbers = {"bake": bake_path, "model": model_path, "eval_rays": args.eval_rays, "eval_frames": args.eval_frames,
           "heldout_frames": heldout, "heldout_visibility_error": per_frame.tolist(), "evaluate": report}
with open(os.path.join(args.out, "numbers.json"), "w") as f:
    json.dump(numbers, f, indent=1)
print("wrote", bake_path, model_path, figure_path, os.path.join(args.out, "numbers.json"))
