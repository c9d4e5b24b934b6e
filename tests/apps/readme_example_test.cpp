// The README's library example (examples/shade_pose.cpp) cannot rot: the README holds the
// file verbatim, and the compiled example shades a freshly baked and fitted procedural
// character to the same numbers as the double-precision reference path (shade_reference).
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <sstream>

#include "test_support.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/offline/fit.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/runtime/lighting.hpp"
#include "zhskin/runtime/model.hpp"
#include "zhskin/runtime/shade_reference.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/procedural.hpp"

using namespace zhskin;

namespace {
std::string slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}
}  // namespace

TEST(ReadmeExample, TheReadmeShowsTheCompiledFileVerbatim) {
  const std::string example = slurp(test::source_dir() + "/examples/shade_pose.cpp");
  const std::string readme = slurp(test::source_dir() + "/README.md");
  ASSERT_GT(example.size(), 200u);
  EXPECT_NE(readme.find("```cpp\n" + example + "```"), std::string::npos)
      << "README.md must contain examples/shade_pose.cpp verbatim in a ```cpp block";
}

TEST(ReadmeExample, ShadesAFittedCharacterLikeTheReferencePath) {
  const std::string env = test::blender_world("forest.exr");
  if (!std::ifstream(env)) GTEST_SKIP() << "blender-data not installed";
  const std::string dir = test::temp_dir(), model_path = dir + "/tube.zhmodel";
  BakeSettings bs;
  bs.frames = 8;
  bs.rays = 128;
  const Bake bake = bake_visibility(make_bending_tube({.segments = 10, .rings = 8}).character, bs).bake;
  FitSettings fs;
  fs.holdout = "none";
  const PoseModel model = fit_model(bake, fs);
  save_model(model_path, model);

  const auto r = test::run_command(std::string(ZHSKIN_EXAMPLE_SHADE_POSE) + " " + model_path + " " + env);
  ASSERT_EQ(r.status, 0) << r.output;
  std::size_t n = 0;
  float x = 0, y = 0, z = 0;
  ASSERT_EQ(std::sscanf(r.output.c_str(), "%zu vertices shaded; vertex 0: %f %f %f", &n, &x, &y, &z), 4) << r.output;
  EXPECT_EQ(n, model.vertex_count());

  // The same pose, lighting, viewer and BRDF through the scalar reference (steps 0-5 in double).
  const Character& c = model.character;
  ShadeInput in;
  in.model = &model;
  in.pose = sample_clip(c, c.clips.at(0), 0.5 * c.clips.at(0).duration);
  in.lighting = project_environment(load_environment(env));
  in.camera.eye = Vec3(0, 0, 5);  // FastShadeFrame's default local viewer
  in.brdf = phong_brdf(32);
  const Eigen::Vector3f ref = shade_reference(in).at(0);
  for (int ch = 0; ch < 3; ++ch)
    EXPECT_NEAR((Eigen::Vector3f(x, y, z))(ch), ref(ch), 2e-4 * ref.norm() + 1e-4) << "channel " << ch;
  EXPECT_GT(ref.norm(), 0.0f);

  const auto bad = test::run_command(std::string(ZHSKIN_EXAMPLE_SHADE_POSE) + " " + dir + "/missing.zhmodel " + env);
  EXPECT_EQ(bad.status, 1) << bad.output;
  EXPECT_NE(bad.output.find("missing.zhmodel"), std::string::npos) << bad.output;
}
