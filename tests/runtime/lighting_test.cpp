// Environment lighting: projection with true texel solid angles, rotation, analytic lights,
// and loading (good and bad files).
#include "zhskin/runtime/lighting.hpp"

#include <gtest/gtest.h>
#include <stb/stb_image_write.h>
#include <tinyexr.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <fstream>
#include <random>

#include "quadrature.hpp"
#include "test_support.hpp"
#include "zhskin/runtime/error.hpp"

using namespace zhskin;

namespace {

constexpr double kPi = 3.14159265358979323846;

EnvironmentMap map_from_function(int w, int h, const std::function<Eigen::Vector3d(const Vec3&)>& f) {
  EnvironmentMap env;
  env.width = w;
  env.height = h;
  env.rgb.resize(std::size_t(w) * h * 3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const Eigen::Vector3d c = f(equirect_direction((x + 0.5) / w, (y + 0.5) / h));
      for (int k = 0; k < 3; ++k) env.rgb[(std::size_t(y) * w + x) * 3 + k] = float(c[k]);
    }
  return env;
}

ShLighting random_positive_lighting(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 0.15);
  ShLighting L;
  for (int i = 0; i < kShCoeffs; ++i)
    for (int c = 0; c < 3; ++c) L(i, c) = n(rng);
  L.row(0).setConstant(3.0);  // keeps the function positive like real radiance
  return L;
}

std::string write_bytes(const std::string& name, const std::string& bytes) {
  const std::string p = zhskin::test::temp_dir() + "/" + name;
  std::ofstream(p, std::ios::binary) << bytes;
  return p;
}

void expect_error_naming(const std::string& path, const std::string& needle = "") {
  try {
    load_environment(path);
    FAIL() << "no error for " << path;
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
    if (!needle.empty()) {
      EXPECT_NE(msg.find(needle), std::string::npos) << msg;
    }
  }
}

}  // namespace

TEST(Lighting, EquirectConvention) {
  EXPECT_LT((equirect_direction(0.5, 0.5) - Vec3(0, 0, -1)).norm(), 1e-12);  // centre looks along -Z
  EXPECT_LT((equirect_direction(0.3, 0.0) - Vec3(0, 1, 0)).norm(), 1e-12);   // top row is +Y
  EXPECT_LT((equirect_direction(0.75, 0.5) - Vec3(1, 0, 0)).norm(), 1e-12);
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(0.01, 0.99);
  for (int t = 0; t < 100; ++t) {
    const double a = u(rng), b = u(rng);
    const Eigen::Vector2d uv = equirect_uv(equirect_direction(a, b));
    EXPECT_NEAR(uv.x(), a, 1e-12);
    EXPECT_NEAR(uv.y(), b, 1e-12);
  }
}

TEST(Lighting, ConstantMapProjectsToL00) {
  const double c = 1.7;
  const EnvironmentMap env = map_from_function(256, 128, [&](const Vec3&) { return Eigen::Vector3d(c, 2 * c, 0); });
  const ShLighting L = project_environment(env);
  EXPECT_NEAR(L(0, 0), c * std::sqrt(4 * kPi), 1e-5);  // Σ texel solid angles = 4π exactly
  EXPECT_NEAR(L(0, 1), 2 * c * std::sqrt(4 * kPi), 1e-5);
  EXPECT_NEAR(L(0, 2), 0, 1e-12);
  for (int i = 1; i < kShCoeffs; ++i) EXPECT_NEAR(L(i, 0), 0, 5e-4) << i;  // midpoint rule in θ
}

TEST(Lighting, ProjectionRecoversBandLimitedMap) {
  std::mt19937 rng(2);
  const ShLighting truth = random_positive_lighting(rng);
  const EnvironmentMap env = map_from_function(512, 256, [&](const Vec3& s) { return eval_lighting(truth, s); });
  const ShLighting L = project_environment(env);
  EXPECT_LT((L - truth).cwiseAbs().maxCoeff(), 1e-3);
}

TEST(Lighting, ProjectingRotatedMapEqualsRotatingProjection) {
  std::mt19937 rng(3);
  const ShLighting truth = random_positive_lighting(rng);
  std::normal_distribution<double> n;
  const Mat3 R = Eigen::Quaterniond(n(rng), n(rng), n(rng), n(rng)).normalized().toRotationMatrix();
  // Map of L(Rᵀ s), i.e. the environment turned by R, sampled independently.
  auto f = [&](const Vec3& s) { return Eigen::Vector3d(eval_lighting(truth, R.transpose() * s)); };
  const ShLighting rotated_then_projected = project_environment(map_from_function(512, 256, f));
  const ShLighting projected_then_rotated =
      rotate_lighting(project_environment(map_from_function(512, 256, [&](const Vec3& s) {
                        return eval_lighting(truth, s);
                      })),
                      R);
  EXPECT_LT((rotated_then_projected - projected_then_rotated).cwiseAbs().maxCoeff(), 2e-3);
  // And a wrong direction of rotation is far off.
  EXPECT_GT((rotated_then_projected - rotate_lighting(truth, R.transpose())).cwiseAbs().maxCoeff(), 1e-2);
}

TEST(Lighting, DiscLightMatchesQuadrature) {
  const Vec3 d = Vec3(0.3, -0.5, 0.8).normalized();
  const double radius = 0.4;
  const ShLighting L = disc_light(d, radius, Eigen::Vector3d(1, 2, 3));
  for (int i = 0; i < kShCoeffs; ++i) {
    // Quadrature in the cap's own frame (z = d): exact integration of the indicator.
    const Mat3 F = frame_from_z(d);
    const double q = zhskin::test::integrate_sphere(
        [&](const Vec3& s) {
          double y[kShCoeffs];
          const Vec3 w = F * s;
          sh_eval_unit(w.x(), w.y(), w.z(), y);
          return y[i];
        },
        24, 64, std::cos(radius), 1.0);
    EXPECT_NEAR(L(i, 0), q, 1e-10) << i;
    EXPECT_NEAR(L(i, 2), 3 * q, 3e-10) << i;
  }
  EXPECT_THROW(disc_light(d, -1, Eigen::Vector3d::Ones()), Error);
}

TEST(Lighting, DirectionalAndConstant) {
  const Vec3 d(0, 1, 0);
  const ShLighting L = directional_light(d, Eigen::Vector3d(2, 2, 2));
  EXPECT_NEAR(L(2, 0), 0, 1e-15);
  EXPECT_NEAR(L(1, 0), -2 * 0.4886025119, 1e-9);  // y1 = -c y
  const ShLighting C = constant_lighting(Eigen::Vector3d(1, 1, 1));
  EXPECT_NEAR(eval_lighting(C, Vec3(0.2, 0.3, -0.9)).x(), 1.0, 1e-12);
}

TEST(Lighting, LoadsBlenderForest) {
  const std::string path = zhskin::test::blender_world("forest.exr");
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "blender-data not installed";
  const EnvironmentMap env = load_environment(path);
  EXPECT_GT(env.width, 0);
  EXPECT_EQ(env.width, 2 * env.height);
  const ShLighting L = project_environment(env);
  EXPECT_GT(L(0, 0), 0);
  EXPECT_TRUE(L.allFinite());
}

TEST(Lighting, HdrRoundTrip) {
  const int w = 32, h = 16;
  std::vector<float> data(w * h * 3);
  for (int i = 0; i < w * h * 3; ++i) data[i] = 0.25f + float(i % 7);
  const std::string path = zhskin::test::temp_dir() + "/map.hdr";
  ASSERT_TRUE(stbi_write_hdr(path.c_str(), w, h, 3, data.data()));
  const EnvironmentMap env = load_environment(path);
  ASSERT_EQ(env.width, w);
  ASSERT_EQ(env.height, h);
  for (int i = 0; i < w * h * 3; ++i) EXPECT_NEAR(env.rgb[i], data[i], data[i] * 0.01);  // RGBE precision
}

TEST(Lighting, BadFilesGiveOneLineErrors) {
  expect_error_naming(zhskin::test::temp_dir() + "/does_not_exist.exr", "does not exist");
  expect_error_naming(zhskin::test::temp_dir(), "directory");
  expect_error_naming(write_bytes("empty.exr", ""));
  expect_error_naming(write_bytes("garbage.exr", std::string(4096, 'x')));
  expect_error_naming(write_bytes("garbage.hdr", std::string(4096, 'x')));
  // An 8-bit PNG is not an HDR environment map.
  {
    const std::string png = zhskin::test::temp_dir() + "/ldr.hdr";
    std::vector<unsigned char> px(8 * 4 * 3, 128);
    ASSERT_TRUE(stbi_write_png(png.c_str(), 8, 4, 3, px.data(), 8 * 3));
    expect_error_naming(png, "floating-point");
  }
  // A real EXR cut short.
  const std::string forest = zhskin::test::blender_world("forest.exr");
  if (std::filesystem::exists(forest)) {
    std::ifstream in(forest, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), {});
    expect_error_naming(write_bytes("truncated.exr", bytes.substr(0, bytes.size() / 3)));
  }
  // An EXR with a NaN texel.
  {
    const std::string path = zhskin::test::temp_dir() + "/nan.exr";
    const char* err = nullptr;
    std::vector<float> rgb(16 * 8 * 3, 1.0f);
    rgb[5] = std::nanf("");
    ASSERT_EQ(SaveEXR(rgb.data(), 16, 8, 3, 0, path.c_str(), &err), 0);
    expect_error_naming(path, "non-finite");
  }
}
