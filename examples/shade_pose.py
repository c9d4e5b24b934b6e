# Bake, fit and shade the default character from Python (README "From Python").
import sys

import zhskin

try:
    character = zhskin.load_character("/usr/share/assimp/models/X/BCN_Epileptic.X")  # any assimp file or .zhchar
    # Small settings for a quick start; zhskin.bake(character) and zhskin.fit(bake) are the shipped ones.
    bake = zhskin.bake(character, frames=24, rays=128, augment="shuffle:100,box:100", augment_rays=64)
    model = zhskin.fit(bake, steps=300)  # the SH pose-code model; model.save("X.zhmodel") for the CLI
    lighting = zhskin.project_environment("/usr/share/blender/datafiles/studiolights/world/forest.exr")  # (16, 3)
    pose = character.sample_clip(0, 0.5 * character.clips[0].duration)
    engine = zhskin.ShadeEngine(model)  # build once, shade every frame
    rgb = engine.shade(pose, lighting, zhskin.phong_brdf(32), eye=zhskin.framing_eye(character))  # (V, 3) float32
    print(f"{len(rgb)} vertices shaded; vertex 0: {rgb[0, 0]:.4f} {rgb[0, 1]:.4f} {rgb[0, 2]:.4f}; "
          f"visibility {bake.visibility.shape}, model {model.model_mb:.2f} MB")
except zhskin.Error as e:  # zhskin's one-line message, naming the file
    sys.exit(f"shade_pose.py: {e}")
