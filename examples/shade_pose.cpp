// Shade one pose of a fitted character with self-shadowing (README "Library use").
#include <cstdio>
#include <zhskin/runtime/error.hpp>
#include <zhskin/runtime/shade_fast.hpp>
#include <zhskin/runtime/animation.hpp>

int main(int argc, char** argv) try {
  if (argc != 3) return std::fprintf(stderr, "usage: shade_pose MODEL.zhmodel ENV.exr\n"), 2;
  const zhskin::PoseModel model = zhskin::load_model(argv[1]);  // from `zhskin fit`
  const zhskin::Character& c = model.character;
  const zhskin::Pose pose = zhskin::sample_clip(c, c.clips.at(0), 0.5 * c.clips.at(0).duration);
  const zhskin::Brdf phong = zhskin::phong_brdf(32);             // or diffuse, translucency, a 1D table
  zhskin::FastShadeFrame frame;
  frame.lighting = zhskin::project_environment(zhskin::load_environment(argv[2]));
  frame.brdf = &phong;
  zhskin::ShadeEngine engine(model);                             // build once, shade every frame
  std::vector<Eigen::Vector3f> rgb;                              // linear RGB per vertex
  engine.shade(pose, /*features: from the pose*/ {}, frame, rgb);
  std::printf("%zu vertices shaded; vertex 0: %.4f %.4f %.4f\n", rgb.size(), rgb[0].x(), rgb[0].y(), rgb[0].z());
} catch (const zhskin::Error& e) {
  return std::fprintf(stderr, "shade_pose: %s\n", e.what()), 1;
}
