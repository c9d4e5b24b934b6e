#!/usr/bin/env bash
# Seed corpora for the fuzz targets, made with the zhskin CLI from the Debian test models
# (docs/robustness.md). Usage: fuzz/make_corpus.sh ZHSKIN_CLI OUT_DIR
# OUT_DIR/<target>/ gets the seeds of each target; generated files, never committed.
set -euo pipefail
cli=$1
out=$2
models=/usr/share/assimp/models
worlds=/usr/share/blender/datafiles/studiolights/world
here=$(cd "$(dirname "$0")" && pwd)
tool="python3 $here/corpus_tool.py"
work=$out/.work
mkdir -p "$work"
for t in character bake bake_body model model_body checkpoint kernel_table environment import; do
  mkdir -p "$out/fuzz_$t"
done

# Meshes: small skinned and static ones (import seeds, and bakes of the small characters).
small_meshes=(SMD/triangle.smd glTF2/simple_skin/simple_skin.gltf MD5/SimpleCube.md5mesh X/test_cube_text.x
              X/test_cube_binary.x OBJ/box.obj Collada/cube_tristrips.dae glTF2/BoxTextured-glTF-Binary/BoxTextured.glb
              OBJ/regr_3429812.obj)
for m in "${small_meshes[@]}"; do
  cp "$models/$m" "$out/fuzz_import/$(echo "$m" | tr / _)"
done

# Bakes, models and characters of three small characters (seeds stay KBs), 8 frames.
bake_sources=("$models/SMD/triangle.smd" "$models/glTF2/simple_skin/simple_skin.gltf"
              "$models/MD5/SimpleCube.md5mesh")
i=0
for src in "${bake_sources[@]}"; do
  i=$((i + 1))
  "$cli" bake "$src" --frames 8 --rays 32 --augment none --threads 1 -o "$work/b$i.zhbake" > /dev/null
  cp "$work/b$i.zhbake" "$out/fuzz_bake/seed$i.zhbake"
  $tool body "$work/b$i.zhbake" "$out/fuzz_bake_body/seed$i"
  $tool character "$work/b$i.zhbake" "$out/fuzz_character/seed$i.zhchar"
  # (the triangle has one frame: too few to fit)
  if "$cli" fit "$work/b$i.zhbake" --holdout every:4 --threads 1 -o "$work/m$i.zhmodel" > /dev/null 2>&1; then
    cp "$work/m$i.zhmodel" "$out/fuzz_model/seed$i.zhmodel"
    $tool body "$work/m$i.zhmodel" "$out/fuzz_model_body/seed$i"
  fi
done
# More model variety from the skinned one: 1 and 3 lobes, other encodings, chain subsets.
"$cli" bake "$models/glTF2/simple_skin/simple_skin.gltf" --frames 8 --rays 32 --augment none --threads 1 -o "$work/v.zhbake" > /dev/null
"$cli" fit "$work/v.zhbake" --model linear --lobes 1 --encoding xyz --holdout every:4 --threads 1 -o "$work/v1.zhmodel" > /dev/null
"$cli" fit "$work/v.zhbake" --model linear --lobes 3 --encoding xy --joints chain --holdout half --threads 1 -o "$work/v3.zhmodel" > /dev/null
for v in v1 v3; do
  cp "$work/$v.zhmodel" "$out/fuzz_model/$v.zhmodel"
  $tool body "$work/$v.zhmodel" "$out/fuzz_model_body/$v"
done

# Checkpoint: first byte 1 = header and record checksums by the harness; 5 records of a
# 3-vertex, width-4 bake (4 + 32 + 384 + 8 bytes each), the last torn. Byte 0 = a raw file.
python3 - "$out/fuzz_checkpoint" <<'PY'
import struct, sys
d = sys.argv[1]
rec = lambda k: struct.pack("<I", k) + struct.pack("<4d", 0.1 * k, 0.2, 0.3, 1.0) + \
    struct.pack("<96f", *[0.01 * (i + k) for i in range(96)]) + b"\0" * 8
open(d + "/records", "wb").write(b"\1" + b"".join(rec(k) for k in (0, 2, 1, 4)) + rec(3)[:100])
hdr = b"ZHSKPART" + struct.pack("<I", 1) + struct.pack("<QQQQ", 0x5a48534b50415254, 5, 3, 4)
open(d + "/raw", "wb").write(b"\0" + hdr + rec(0))
PY

# Kernel tables (docs/brdf.md): one column, two columns, sphere domain, comments.
printf '# phong-ish\n1\n0.5\n0.25\n0.125\n0\n' > "$out/fuzz_kernel_table/one_column"
printf 'domain hemisphere\n0 0\n0.25 0.1\n0.5 0.3\n0.75 0.6\n1 1\n' > "$out/fuzz_kernel_table/two_columns"
printf 'domain sphere\n-1 0.2 # back\n0 0.5\n1 1\n' > "$out/fuzz_kernel_table/sphere"

# Environment maps: first byte 0 = .exr, 1 = .hdr, 2 = sniffed. Tiny EXRs from Blender's
# maps (ffmpeg: 16x8, zip1 and uncompressed) and a tiny Radiance file.
for w in studio forest; do
  for comp in zip1 none rle; do
    ffmpeg -hide_banner -loglevel error -i "$worlds/$w.exr" -vf scale=16:8 -c:v exr -compression $comp -y "$work/$w-$comp.exr"
    { printf '\0'; cat "$work/$w-$comp.exr"; } > "$out/fuzz_environment/$w-$comp"
  done
done
{ printf '\2'; cat "$work/studio-zip1.exr"; } > "$out/fuzz_environment/sniffed-exr"
python3 - "$out/fuzz_environment" <<'PY'
import sys
d = sys.argv[1]
hdr = b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 4 +X 8\n" + bytes([128, 64, 32, 129] * 32)
open(d + "/radiance", "wb").write(b"\1" + hdr)
open(d + "/radiance-sniffed", "wb").write(b"\2" + hdr)
PY
rm -rf "$work"
echo "seed corpora in $out: $(find "$out" -type f | wc -l) files"
