// Drawing one shaded frame of the default character (X/BCN_Epileptic.X, 2730 vertices) at
// 512 × 512: the OpenGL renderer (gl_render.hpp: bone matrices and colours uploaded, skinned
// in the vertex shader, 4× MSAA, resolved and read back) against the software rasteriser
// (software_render.hpp: CPU skinning, then rasterisation), both in this one run on whatever headless
// OpenGL the machine has (llvmpipe here). Time per frame. Skipped without OpenGL 4.5.
#include <benchmark/benchmark.h>

#include <memory>

#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/offline/import.hpp"
#include "zhskin/gl/gl_context.hpp"
#include "zhskin/gl/gl_render.hpp"
#include "zhskin/offline/raycast.hpp"
#include "zhskin/runtime/software_render.hpp"

namespace {

struct Scene {
  zhskin::Character c;
  zhskin::Pose pose;
  std::vector<zhskin::Mat4> skinning;
  std::vector<Eigen::Vector3f> colours;
  zhskin::Camera camera;
};

const Scene& scene() {
  static const Scene s = [] {
    Scene s;
    s.c = zhskin::import_character("/usr/share/assimp/models/X/BCN_Epileptic.X").character;
    const auto& clip = s.c.clips.front();
    s.pose = zhskin::sample_clip(s.c, clip, 0.4 * clip.duration);
    s.skinning = zhskin::pose_skinning_matrices(s.c, s.pose);
    zhskin::SkinnedMesh m;
    zhskin::Skinner(s.c).skin(s.skinning, m);
    s.camera = zhskin::character_camera(zhskin::bounding_box(m.positions()));
    s.colours.resize(m.count);
    for (std::size_t i = 0; i < m.count; ++i) s.colours[i] = 0.5f * (m.normal(i) + zhskin::Vec3f::Ones());
    return s;
  }();
  return s;
}

void BM_RenderFrameOpenGL(benchmark::State& state) {
  std::string why;
  if (!zhskin::gl::headless_gl_available(&why)) {
    state.SkipWithError(("no OpenGL 4.5: " + why).c_str());
    return;
  }
  const Scene& s = scene();
  auto context = zhskin::gl::HeadlessContext::create();
  zhskin::gl::CharacterDraw draw(s.c);
  zhskin::gl::OffscreenTarget target(512, 512, int(state.range(0)));
  for (auto _ : state) {
    draw.set_skinning(s.skinning);
    draw.set_colours(s.colours);
    const zhskin::ImageRGB8 img = zhskin::gl::render_image(draw, target, s.camera, {.exposure = 1.0f});
    benchmark::DoNotOptimize(img.rgb.data());
  }
  state.counters["msaa"] = target.samples();
  state.SetLabel(context->renderer());
}
BENCHMARK(BM_RenderFrameOpenGL)->Arg(1)->Arg(4)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_RenderFrameSoftware(benchmark::State& state) {
  const Scene& s = scene();
  const zhskin::Skinner skinner(s.c);
  zhskin::SkinnedMesh m;
  const std::vector<zhskin::Vec3f> colours(s.colours.begin(), s.colours.end());
  for (auto _ : state) {
    skinner.skin(s.skinning, m);
    const zhskin::ImageRGB8 img = zhskin::render_mesh(m.positions(), colours, s.c.triangles, s.camera, 512, 512);
    benchmark::DoNotOptimize(img.rgb.data());
  }
}
BENCHMARK(BM_RenderFrameSoftware)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
