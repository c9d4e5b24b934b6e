#!/usr/bin/env python3
"""Benchmark: shading from Python against the C++ ShadeEngine::shade call, side by side in one run.

    PYTHONPATH=build/python /usr/bin/python3 tests/python/bench_shade.py [--model X.zhmodel] [--json FILE]

Without --model it bakes and fits the default character once (small bake; the shipped model's
structure: pose code, K = 64, 256-256 MLP, float16), and caches the model in out/bench-python/.
Per round it times `calls` C++ shade calls in a row (ShadeEngine._time_shade: steady_clock around
engine.shade into one reused vector, as a C++ program shades) and `calls` Python calls of
engine.shade(pose, lighting, brdf, eye) (each returning a new (V, 3) array), alternating, and
reports the medians and their ratio. Not a test: the ratio depends on the machine and its load.
"""
import argparse
import json
import os
import statistics
import sys
import time

import zhskin

CHARACTER = "/usr/share/assimp/models/X/BCN_Epileptic.X"
FOREST = "/usr/share/blender/datafiles/studiolights/world/forest.exr"


def default_model(cache):
    path = os.path.join(cache, "BCN_Epileptic.zhmodel")
    if not os.path.exists(path):
        os.makedirs(cache, exist_ok=True)
        character = zhskin.load_character(CHARACTER)
        bake = zhskin.bake(character, frames=24, rays=128, augment="shuffle:100,box:100", augment_rays=64)
        zhskin.fit(bake, steps=300).save(path)
    return path


def main():
    parser = argparse.ArgumentParser(description="Python vs C++ shade call")
    parser.add_argument("--model", help="model file (default: the default character, fitted once)")
    parser.add_argument("--cache", default="out/bench-python")
    parser.add_argument("--calls", type=int, default=200, help="calls per round and side")
    parser.add_argument("--rounds", type=int, default=9)
    parser.add_argument("--brdf", default="phong:16")
    parser.add_argument("--json", help="write the results here")
    args = parser.parse_args()

    model = zhskin.load_model(args.model or default_model(args.cache))
    character = model.character
    engine = zhskin.ShadeEngine(model)
    lighting = zhskin.project_environment(FOREST)
    brdf = zhskin.parse_brdf(args.brdf)
    eye = zhskin.framing_eye(character)
    pose = character.sample_clip(0, 0.5 * character.clips[0].duration) if character.clips else character.rest_pose()

    cpp, python, python_text = [], [], []
    engine.shade(pose, lighting, brdf, eye)  # warm
    for _ in range(args.rounds):
        cpp.append(engine._time_shade(pose, lighting, brdf, eye, args.calls))
        t0 = time.perf_counter()
        for _ in range(args.calls):
            engine.shade(pose, lighting, brdf, eye)
        python.append((time.perf_counter() - t0) / args.calls)
        t0 = time.perf_counter()
        for _ in range(args.calls):
            engine.shade(pose, lighting, args.brdf, eye)  # the BRDF as text: parsed every call
        python_text.append((time.perf_counter() - t0) / args.calls)

    result = {
        "model": args.model or "default character",
        "vertices": engine.vertex_count,
        "model_mb": model.model_mb,
        "brdf": args.brdf,
        "calls": args.calls,
        "rounds": args.rounds,
        "cpp_us": statistics.median(cpp) * 1e6,
        "python_us": statistics.median(python) * 1e6,
        "python_text_brdf_us": statistics.median(python_text) * 1e6,
        "load_average": os.getloadavg()[0],
        "cores": os.cpu_count(),
    }
    result["ratio"] = result["python_us"] / result["cpp_us"]
    result["ratio_text_brdf"] = result["python_text_brdf_us"] / result["cpp_us"]
    print(f"{result['vertices']} vertices, {result['model_mb']:.2f} MB model, {args.brdf}, "
          f"{args.rounds} rounds x {args.calls} calls, load average {result['load_average']:.1f} on "
          f"{result['cores']} cores")
    print(f"  C++ ShadeEngine::shade     {result['cpp_us']:9.1f} us per call")
    print(f"  Python engine.shade(Brdf)  {result['python_us']:9.1f} us per call  ratio {result['ratio']:.3f}")
    print(f"  Python engine.shade(text)  {result['python_text_brdf_us']:9.1f} us per call  ratio "
          f"{result['ratio_text_brdf']:.3f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
