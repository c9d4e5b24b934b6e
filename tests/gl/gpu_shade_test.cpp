// The GPU shading path (zhskin/gl/gpu_shade.hpp) on whatever OpenGL 4.5 device EGL offers (Mesa
// llvmpipe in CI) against the CPU fast path ShadeEngine (shade_fast.hpp, itself tested against
// quadrature and the double reference) and, for a subset, against the scalar double reference
// shade_reference (the lit modes: gpu_shade_lit_test.cpp): every BRDF mode (Phong at several α,
// diffuse, translucency, a 1D kernel about r and about n, a kernel table loaded from a file,
// shadows off), several poses and views, 1-3 lobes in every lobe encoding, both synthesis
// placements (CPU upload, GPU). Plus the skinned buffers against the CPU Skinner, crowds against
// single characters, and bad input.
// No OpenGL 4.5 is a test FAILURE here, never a silent skip: CI has llvmpipe.
#include <epoxy/egl.h>
#include <epoxy/gl.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <random>

#include "gl_fixtures.hpp"
#include "shading_cases.hpp"
#include "test_support.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/gl/gl_context.hpp"
#include "zhskin/gl/gpu_shade.hpp"
#include "zhskin/runtime/shade_fast.hpp"
#include "zhskin/runtime/synthetic_model.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/runtime/procedural.hpp"

using namespace zhskin;
using zhskin::gl::GpuShadeEngine;
using zhskin::gl::Synthesis;

namespace {

class GpuShade : public test::SharedGlContext {};

// A tube with a small model in any encoding and lobe count: every vertex uses every feature;
// the constant row holds plausible lobes (a dominant g0), the joint rows small random slopes, so
// step 1 is a real pose-dependent mat-vec (as tests/runtime/shade_fast_test.cpp).
PoseModel make_tube_model(int lobes, ZhAxisEncoding enc, std::uint32_t seed = 7, int segments = 12) {
  const Tube tube = make_bending_tube({.segments = segments, .rings = 9});
  PoseModel m;
  m.character = tube.character;
  m.feature_spec = {moving_joints(m.character), FeatureEncoding::axis_angle};
  m.lobes = lobes;
  m.encoding = enc;
  m.params_per_vertex = zh_param_count(lobes, enc);
  const std::size_t nv = m.vertex_count(), F = m.feature_count(), d = m.params_per_vertex;
  const std::size_t g0 = enc == ZhAxisEncoding::kHemisphereXY ? 2 : 3;
  std::mt19937 rng(seed + 13 * lobes + 101 * int(enc));
  std::uniform_real_distribution<double> U(-1, 1);
  for (std::size_t p = 0; p < nv; ++p) {
    m.feature_offsets.push_back(static_cast<std::uint32_t>(p * F));
    for (std::size_t j = 0; j < F; ++j) {
      m.feature_index.push_back(static_cast<std::uint16_t>(j));
      const bool constant = j + 1 == F;
      for (std::size_t q = 0; q < d; ++q)
        m.coefficients.push_back(float(constant ? (q == g0 ? 1.5 + 0.3 * U(rng) : 0.7 * U(rng)) : 0.1 * U(rng)));
    }
  }
  m.feature_offsets.push_back(static_cast<std::uint32_t>(nv * F));
  m.validate("test model");
  return m;
}

using test::random_lighting;

using test::max_abs;
using test::relative_error;

using test::BrdfCase;

// Every mode of shading_modes(), plus a tabulated kernel written to a file and loaded through the
// CLI syntax, about r and about n.
std::vector<BrdfCase> brdf_cases() {
  KernelTable table;
  table.domain = KernelDomain::kHemisphere;
  for (int k = 0; k < 33; ++k) {
    const double z = k / 32.0;
    table.values.push_back(0.2 + 3 * z * z * z * z);
  }
  const std::string path = test::temp_dir() + "/gpu_kernel.txt";
  std::ofstream(path) << format_kernel_table(table);
  std::vector<BrdfCase> cases = test::shading_modes();
  cases.push_back({parse_brdf("kernel:" + path), true});
  cases.push_back({parse_brdf("kernel:" + path + ":normal"), true});
  return cases;
}

const std::vector<Vec3> kEyes = {Vec3(0.7, -2.5, 1.4), Vec3(-3, 0.5, 0.2), Vec3(0.1, 0.2, 4)};

PoseModel make_sh_model(int code_outputs) { return test::sh_tube_model(code_outputs, 17); }

// GPU against the CPU fast path for every mode of brdf_cases(), three poses, views and rotated
// lightings, step 1 on the GPU and on the CPU; returns the worst relative error, counts the frames.
double gpu_vs_cpu_every_mode(const PoseModel& model, const std::string& what, int& checked) {
  const Character& c = model.character;
  const std::vector<BrdfCase> cases = brdf_cases();
  ShadeEngine cpu(model);
  double worst = 0;
  for (Synthesis synthesis : {Synthesis::gpu, Synthesis::cpu}) {
    GpuShadeEngine gpu(model, {.synthesis = synthesis});
    EXPECT_EQ(gpu.vertex_count(), model.vertex_count());
    for (const BrdfCase& cs : cases) {
      for (int view = 0; view < 3; ++view) {
        const Pose pose = sample_clip(c, c.clip("bend"), 0.15 + 0.35 * view);
        const FastShadeFrame frame{.lighting = rotate_lighting(random_lighting(100 + view),
                                                               Eigen::AngleAxisd(0.7 * view + 0.3, Vec3(1, 2, 3).normalized())
                                                                   .toRotationMatrix()),
                                   .eye = kEyes[view],
                                   .brdf = &cs.brdf,
                                   .shadows = cs.shadows};
        std::vector<Eigen::Vector3f> want, got;
        cpu.shade(pose, {}, frame, want);
        gpu.shade(pose, {}, frame, got);
        const double e = relative_error(got, want);
        EXPECT_LT(e, 1e-4) << cs.brdf.spec << " shadows " << cs.shadows << " view " << view << " " << what
                           << " synthesis " << gl::synthesis_name(synthesis);
        worst = std::max(worst, e);
        ++checked;
      }
    }
  }
  return worst;
}

}  // namespace

// Every BRDF mode, three poses and views, 2 and 3 lobes, both synthesis placements: GPU = CPU.
TEST_F(GpuShade, MatchesCpuFastPathForEveryModePoseAndLobeCount) {
  double worst = 0;
  int checked = 0;
  for (int lobes : {2, 3})
    worst = std::max(worst, gpu_vs_cpu_every_mode(make_tube_model(lobes, ZhAxisEncoding::kHemisphereXY),
                                                  std::to_string(lobes) + " lobes", checked));
  EXPECT_EQ(checked, 2 * 2 * 13 * 3);
  std::printf("worst relative error GPU vs CPU fast path: %.3g over %d frames\n", worst, checked);
}

// Directly against the scalar double reference (independent of the CPU fast path's code).
TEST_F(GpuShade, MatchesDoubleReference) {
  const PoseModel model = make_tube_model(2, ZhAxisEncoding::kHemisphereXY, 21);
  const Character& c = model.character;
  GpuShadeEngine gpu(model);
  double worst = 0;
  for (const Brdf& brdf : {phong_brdf(16), diffuse_brdf(), translucency_brdf(0.5)}) {
    ShadeInput in;
    in.model = &model;
    in.pose = sample_clip(c, c.clip("bend"), 0.8);
    in.lighting = random_lighting(5);
    in.camera.eye = Vec3(1.2, -2.0, 0.9);
    in.brdf = brdf;
    const std::vector<Eigen::Vector3f> ref = shade_reference(in);
    std::vector<Eigen::Vector3f> got;
    gpu.shade(in.pose, {}, {.lighting = in.lighting, .eye = in.camera.eye, .brdf = &brdf}, got);
    const double e = relative_error(got, ref);
    EXPECT_LT(e, 1e-4) << brdf.spec;
    worst = std::max(worst, e);
  }
  std::printf("worst relative error GPU vs double reference: %.3g\n", worst);
}

// Every lobe encoding (the fit ships kBand1Vector) and 1-3 lobes.
TEST_F(GpuShade, EveryEncodingAndLobeCountMatchesCpu) {
  for (ZhAxisEncoding enc : {ZhAxisEncoding::kHemisphereXY, ZhAxisEncoding::kUnitXYZ, ZhAxisEncoding::kBand1Vector}) {
    for (int lobes : {1, 2, 3}) {
      const PoseModel model = make_tube_model(lobes, enc);
      const Character& c = model.character;
      ShadeEngine cpu(model);
      GpuShadeEngine gpu(model);
      for (const Brdf& brdf : {phong_brdf(8), translucency_brdf(0.5)}) {
        const Pose pose = sample_clip(c, c.clip("bend"), 0.55);
        const FastShadeFrame frame{.lighting = random_lighting(77), .eye = Vec3(-0.6, -2.4, 1.1), .brdf = &brdf};
        std::vector<Eigen::Vector3f> want, got;
        cpu.shade(pose, {}, frame, want);
        gpu.shade(pose, {}, frame, got);
        EXPECT_LT(relative_error(got, want), 1e-4) << "encoding " << int(enc) << " lobes " << lobes << " " << brdf.spec;
      }
    }
  }
}

// Per-vertex joint subsets (the fit's --joint-subsets): each vertex uses its own sorted subset of
// the features (the constant always), so the GPU's 32-vertex coefficient blocks hold unions with
// zero padding; the CPU path's 16-vertex blocks differ. Includes a vertex count that is not a
// multiple of 32 (partial last block) and a crowd.
TEST_F(GpuShade, PerVertexFeatureSubsetsMatchCpu) {
  PoseModel m = make_tube_model(2, ZhAxisEncoding::kBand1Vector, 31, 11);
  const std::size_t nv = m.vertex_count(), F = m.feature_count(), d = m.params_per_vertex;
  ASSERT_NE(nv % 32, 0u);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> U(-1, 1);
  PoseModel sub = m;
  sub.feature_offsets.assign(1, 0);
  sub.feature_index.clear();
  sub.coefficients.clear();
  for (std::size_t p = 0; p < nv; ++p) {
    for (std::size_t j = 0; j < F; ++j) {
      if (j + 1 != F && (p / 5 + j) % 3 == 0) continue;  // drop some joint features, in runs of vertices
      sub.feature_index.push_back(std::uint16_t(j));
      for (std::size_t q = 0; q < d; ++q) sub.coefficients.push_back(m.coefficients[(p * F + j) * d + q]);
    }
    sub.feature_offsets.push_back(std::uint32_t(sub.feature_index.size()));
  }
  sub.joint_subsets = "test";
  sub.validate("subset model");
  ASSERT_LT(sub.feature_index.size(), nv * F);
  const Character& c = sub.character;
  ShadeEngine cpu(sub);
  GpuShadeEngine gpu(sub);
  const Brdf brdf = phong_brdf(10);
  const FastShadeFrame frame{.lighting = random_lighting(8), .eye = Vec3(0.4, -2.6, 1.3), .brdf = &brdf};
  std::vector<Pose> poses;
  for (int k = 0; k < 3; ++k) poses.push_back(sample_clip(c, c.clip("bend"), 0.2 + 0.3 * k));
  gpu.shade_crowd(poses, {}, frame);
  for (std::size_t k = 0; k < poses.size(); ++k) {
    std::vector<Eigen::Vector3f> want, got;
    cpu.shade(poses[k], {}, frame, want);
    gpu.read_shades(got, k);
    EXPECT_LT(relative_error(got, want), 1e-4) << "pose " << k;
  }
}

// Explicit features drive step 1 while the pose drives skinning (as ShadeEngine::shade).
TEST_F(GpuShade, GivenFeaturesAreUsedAsIs) {
  const PoseModel model = make_tube_model(2, ZhAxisEncoding::kBand1Vector);
  const Character& c = model.character;
  ShadeEngine cpu(model);
  GpuShadeEngine gpu(model);
  const Brdf brdf = phong_brdf(4);
  const Pose pose = sample_clip(c, c.clip("bend"), 0.3);
  const std::vector<double> other = pose_features(c, model.feature_spec, sample_clip(c, c.clip("bend"), 0.9));
  const FastShadeFrame frame{.lighting = random_lighting(3), .eye = Vec3(0.5, -2, 1), .brdf = &brdf};
  std::vector<Eigen::Vector3f> want, got, plain;
  cpu.shade(pose, other, frame, want);
  gpu.shade(pose, other, frame, got);
  gpu.shade(pose, {}, frame, plain);
  EXPECT_LT(relative_error(got, want), 1e-4);
  EXPECT_GT(relative_error(plain, want), 1e-3);  // the features really matter (the test can fail)
}

// The renderer's buffers: skinned positions, normals and tangents as the CPU Skinner gives them.
TEST_F(GpuShade, SkinnedBuffersMatchCpuSkinner) {
  const PoseModel model = make_tube_model(2, ZhAxisEncoding::kHemisphereXY);
  const Character& c = model.character;
  GpuShadeEngine gpu(model);
  const Brdf brdf = diffuse_brdf();
  const Pose pose = sample_clip(c, c.clip("bend"), 0.9);
  gpu.shade(pose, {}, {.lighting = random_lighting(2), .brdf = &brdf});
  SkinnedMesh want, got;
  Skinner(c).skin_pose(pose, want, Threading::serial);
  gpu.read_skinned(got);
  ASSERT_EQ(got.count, want.count);
  double worst = 0;
  for (std::size_t v = 0; v < want.count; ++v) {
    worst = std::max(worst, double((got.position(v) - want.position(v)).cwiseAbs().maxCoeff()));
    worst = std::max(worst, double((got.normal(v) - want.normal(v)).cwiseAbs().maxCoeff()));
    worst = std::max(worst, double((got.tangent(v) - want.tangent(v)).cwiseAbs().maxCoeff()));
    worst = std::max(worst, double((got.bitangent(v) - want.bitangent(v)).cwiseAbs().maxCoeff()));
  }
  EXPECT_LT(worst, 1e-5);
  // The index buffer holds the character's triangles.
  std::vector<std::uint32_t> idx(c.triangles.size());
  glGetNamedBufferSubData(gpu.index_buffer(), 0, GLsizeiptr(idx.size() * 4), idx.data());
  EXPECT_EQ(idx, c.triangles);
  EXPECT_NE(gpu.positions_buffer(), 0u);
  EXPECT_NE(gpu.shades_buffer(), gpu.normals_buffer());
}

// A crowd in one dispatch: character k shades as a single character in pose k.
TEST_F(GpuShade, CrowdMatchesSingleCharacters) {
  const PoseModel model = make_tube_model(2, ZhAxisEncoding::kHemisphereXY);
  const Character& c = model.character;
  ShadeEngine cpu(model);
  for (Synthesis synthesis : {Synthesis::gpu, Synthesis::cpu}) {
    GpuShadeEngine gpu(model, {.synthesis = synthesis});
    const Brdf brdf = phong_brdf(6);
    const FastShadeFrame frame{.lighting = random_lighting(4), .eye = Vec3(0.3, -3, 0.8), .brdf = &brdf};
    std::vector<Pose> poses;
    for (int k = 0; k < 7; ++k) poses.push_back(sample_clip(c, c.clip("bend"), k / 6.0));
    gpu.shade_crowd(poses, {}, frame);
    ASSERT_EQ(gpu.characters(), poses.size());
    for (std::size_t k = 0; k < poses.size(); ++k) {
      std::vector<Eigen::Vector3f> want, got;
      cpu.shade(poses[k], {}, frame, want);
      gpu.read_shades(got, k);
      EXPECT_LT(relative_error(got, want), 1e-4) << "character " << k << " " << gl::synthesis_name(synthesis);
    }
    std::vector<Eigen::Vector3f> first, last;
    gpu.read_shades(first, 0);
    gpu.read_shades(last, poses.size() - 1);
    EXPECT_GT(relative_error(first, last), 1e-3);  // different poses shade differently
    // Back to one character after a crowd (smaller K reuses the storage).
    std::vector<Eigen::Vector3f> single, want;
    gpu.shade(poses[3], {}, frame, single);
    cpu.shade(poses[3], {}, frame, want);
    EXPECT_EQ(gpu.characters(), 1u);
    EXPECT_LT(relative_error(single, want), 1e-4);
  }
}

TEST_F(GpuShade, BadInputIsAClearError) {
  const PoseModel model = make_tube_model(2, ZhAxisEncoding::kHemisphereXY);
  // A model fitted to another character (a tube with 16 segments instead of 12).
  const PoseModel other = make_tube_model(2, ZhAxisEncoding::kHemisphereXY, 7, 16);
  EXPECT_NE(test::expect_error([&] { GpuShadeEngine e(other.character, model); }).find("does not match"),
            std::string::npos);
  PoseModel broken = model;
  broken.coefficients.pop_back();
  EXPECT_NE(test::expect_error([&] { GpuShadeEngine e(broken); }).find("model"), std::string::npos);

  GpuShadeEngine gpu(model);
  const Brdf brdf = diffuse_brdf();
  const FastShadeFrame frame{.lighting = random_lighting(1), .eye = Vec3(0, 0, 3), .brdf = &brdf};
  const Pose rest = rest_pose(model.character);
  std::vector<Eigen::Vector3f> rgb;
  EXPECT_NE(test::expect_error([&] { gpu.read_shades(rgb); }).find("shade first"), std::string::npos);
  std::vector<double> short_f(model.feature_count() - 1, 0.0);
  EXPECT_NE(test::expect_error([&] { gpu.shade(rest, short_f, frame, rgb); }).find("feature vector"), std::string::npos);
  std::vector<double> nan_f(model.feature_count(), 0.0);
  nan_f[0] = std::nan("");
  EXPECT_NE(test::expect_error([&] { gpu.shade(rest, nan_f, frame, rgb); }).find("not finite"), std::string::npos);
  EXPECT_NE(test::expect_error([&] { gpu.shade(Pose(1), {}, frame, rgb); }).find("joints"), std::string::npos);
  FastShadeFrame nobrdf = frame;
  nobrdf.brdf = nullptr;
  EXPECT_NE(test::expect_error([&] { gpu.shade(rest, {}, nobrdf, rgb); }).find("BRDF"), std::string::npos);
  FastShadeFrame badlight = frame;
  badlight.lighting(3, 1) = INFINITY;
  EXPECT_NE(test::expect_error([&] { gpu.shade(rest, {}, badlight, rgb); }).find("lighting"), std::string::npos);
  EXPECT_NE(test::expect_error([&] { gpu.shade_crowd({}, {}, frame); }).find("empty crowd"), std::string::npos);
  // The lit modes' errors: tests/gl/gpu_shade_lit_test.cpp.
  // The engine still works after the errors.
  gpu.shade(rest, {}, frame, rgb);
  EXPECT_EQ(rgb.size(), model.vertex_count());
  EXPECT_GT(max_abs(rgb), 0.0);
}

// Without a current OpenGL context the engine refuses with a clear error (it cannot compile).
TEST_F(GpuShade, NoCurrentContextIsAClearError) {
  const PoseModel model = make_tube_model(1, ZhAxisEncoding::kHemisphereXY);
  EGLDisplay display = eglGetCurrentDisplay();
  ASSERT_NE(display, EGL_NO_DISPLAY);
  ASSERT_TRUE(eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT));
  const std::string message = test::expect_error([&] { GpuShadeEngine e(model); });
  test::shared_gl_context()->make_current();
  EXPECT_NE(message.find("no current OpenGL 4.5 context"), std::string::npos) << message;
  GpuShadeEngine e(model);  // and with the context current again it works
  EXPECT_EQ(e.vertex_count(), model.vertex_count());
}

// SH-target models (with and without a pose code), every BRDF mode, three poses and views, step 1
// on the GPU and on the CPU: GPU = CPU fast path.
TEST_F(GpuShade, ShModelsMatchCpuFastPathForEveryMode) {
  double worst = 0;
  int checked = 0;
  for (int code : {0, 7})
    worst = std::max(worst, gpu_vs_cpu_every_mode(make_sh_model(code), "SH, pose code K = " + std::to_string(code), checked));
  EXPECT_EQ(checked, 2 * 2 * 13 * 3);
  std::printf("SH models: worst relative error GPU vs CPU fast path %.3g over %d frames\n", worst, checked);
}

// int8 models (the shipped storage, model.hpp): the CPU reads the file's int8 values, the GPU the
// model's floats (the SH of q·s); quantized in the CPU's own form, they are the same numbers.
TEST_F(GpuShade, Int8ModelsMatchCpuFastPathForEveryMode) {
  double worst = 0;
  int checked = 0;
  for (PoseModel m : {make_sh_model(7), make_tube_model(2, ZhAxisEncoding::kHemisphereXY)}) {
    m.storage = CoefficientStorage::i8;
    m.round_coefficients_to_storage();
    ASSERT_EQ(ShadeEngine(m).storage(), CoefficientStorage::i8);
    worst = std::max(worst, gpu_vs_cpu_every_mode(m, m.target == ModelTarget::sh ? "SH i8" : "lobes i8", checked));
  }
  EXPECT_EQ(checked, 2 * 2 * 13 * 3);
  std::printf("int8 models: worst relative error GPU vs CPU fast path %.3g over %d frames\n", worst, checked);
}

// An SH pose-code model directly against the double reference (sh.hpp's exact rotation).
TEST_F(GpuShade, ShPoseCodeModelMatchesDoubleReference) {
  const PoseModel model = make_sh_model(7);
  const Character& c = model.character;
  for (Synthesis synthesis : {Synthesis::gpu, Synthesis::cpu}) {
    GpuShadeEngine gpu(model, {.synthesis = synthesis});
    for (const Brdf& brdf : {phong_brdf(16), diffuse_brdf(), translucency_brdf(0.5)}) {
      const ShadeInput in =
          test::shade_input(model, sample_clip(c, c.clip("bend"), 0.8), random_lighting(5), Vec3(1.2, -2.0, 0.9), brdf);
      std::vector<Eigen::Vector3f> got;
      gpu.shade(in.pose, {}, {.lighting = in.lighting, .eye = in.camera.eye, .brdf = &brdf}, got);
      EXPECT_LT(relative_error(got, shade_reference(in)), 1e-4) << brdf.spec << " " << gl::synthesis_name(synthesis);
    }
  }
}

// A crowd of an SH pose-code model in one dispatch: character k = the CPU's single shade of pose k.
TEST_F(GpuShade, ShCrowdMatchesSingleCpuShades) {
  const PoseModel model = make_sh_model(7);
  const Character& c = model.character;
  ShadeEngine cpu(model);
  for (Synthesis synthesis : {Synthesis::gpu, Synthesis::cpu}) {
    GpuShadeEngine gpu(model, {.synthesis = synthesis});
    const Brdf brdf = phong_brdf(9);
    const FastShadeFrame frame{.lighting = random_lighting(14), .eye = Vec3(0.3, -3, 0.8), .brdf = &brdf};
    std::vector<Pose> poses;
    for (int k = 0; k < 7; ++k) poses.push_back(sample_clip(c, c.clip("bend"), k / 6.0));
    gpu.shade_crowd(poses, {}, frame);
    for (std::size_t k = 0; k < poses.size(); ++k) {
      std::vector<Eigen::Vector3f> want, got;
      cpu.shade(poses[k], {}, frame, want);
      gpu.read_shades(got, k);
      EXPECT_LT(relative_error(got, want), 1e-4) << "character " << k << " " << gl::synthesis_name(synthesis);
    }
  }
}
