// zhskin ambient BAKE -o PNG: baked ambient visibility v_0/sqrt(π) at a few frames,
// drawn by casting camera rays with Embree (docs/img/bake_ambient.png).
#include <cmath>
#include <cstdio>
#include <memory>

#include "command.hpp"
#include "stages.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/output_file.hpp"
#include "zhskin/offline/raycast.hpp"
#include "zhskin/runtime/skinning.hpp"

namespace zhskin::cli {

void run_ambient(const std::string& bake_path, const std::string& png, std::vector<int> frames, int size, int front) {
  using namespace zhskin;
  check_output_file(png);
  const Bake bake = load_bake(bake_path);
  const int nf = int(bake.frame_count());
  if (frames.empty()) frames = nf >= 3 ? std::vector<int>{0, nf / 3, 2 * nf / 3} : std::vector<int>{0};
  for (int f : frames)
    if (f < 0 || f >= nf) fail(bake_path, "frame " + std::to_string(f) + " out of range (the bake has " + std::to_string(nf) + ")");
  Skinner skinner(bake.character);
  std::vector<SkinnedMesh> meshes(frames.size());
  for (std::size_t i = 0; i < frames.size(); ++i) skinner.skin_pose(bake.pose(frames[i]), meshes[i]);
  // The first frame's posed (world) box picks the view axes; each panel is framed on its own pose.
  const Camera rest_cam = character_camera(bounding_box(meshes[0].positions()), front, 0.6);
  const int w = int(size * 0.6), h = size;
  ImageRGB8 out(int(w * frames.size()), h, 255);
  const double norm = 1.0 / std::sqrt(3.14159265358979323846);
  for (std::size_t i = 0; i < frames.size(); ++i) {
    RayScene scene;
    const SkinnedMesh& m = meshes[i];
    Camera cam = camera_framing(bounding_box(m.positions()), (rest_cam.eye - rest_cam.target).normalized(), rest_cam.up,
                                30, 0.6);
    scene.build(m.px.data(), m.py.data(), m.pz.data(), m.count, bake.character.triangles);
    std::vector<Vec3f> colours(m.count);
    for (std::size_t p = 0; p < m.count; ++p) {
      const float a = float(std::clamp(bake.vis(frames[i], p)[0] * norm, 0.0, 1.0));
      const float g = std::pow(a, 2.2f * 2.5f);  // shown as the sRGB code a^2.5: stretched for contrast
      colours[p] = Vec3f(g, g, g);
    }
    out.paste(raycast_image(scene, bake.character.triangles, colours, cam, w, h, Vec3f(0.55f, 0.65f, 0.8f)), int(i) * w, 0);
  }
  write_png(png, out);
  std::printf("wrote %s: ambient visibility (v0/sqrt(pi))^2.5 at frames", png.c_str());
  for (int f : frames) std::printf(" %d (t = %.2f s)", f, bake.frames[f].time);
  std::printf("\n");
}

}  // namespace zhskin::cli

namespace {

ZHSKIN_COMMAND([](CLI::App& app) {
  auto* cmd = app.add_subcommand("ambient", "Picture a bake's ambient visibility at a few frames (ray-cast)");
  struct Args {
    std::string bake, png;
    std::vector<int> frames;
    int size = 480, front = 0;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("BAKE", a->bake, "Bake file")->required();
  cmd->add_option("-o,--output", a->png, "PNG to write")->required();
  cmd->add_option("--frames", a->frames, "Bake frame indices (default: three spread over the bake)")->delimiter(',');
  cmd->add_option("--size", a->size, "Image height in pixels")->check(CLI::Range(32, 4096));
  cmd->add_option("--front", a->front, "View axis: 0 auto, ±1 ±2 ±3 for ±x ±y ±z");
  cmd->callback([a] { zhskin::cli::run_ambient(a->bake, a->png, a->frames, a->size, a->front); });
});

}  // namespace
