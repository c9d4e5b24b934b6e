// The fast float shading (shade_fast.hpp) against (a) direct quadrature of METHOD.md §5's
// integral  ∫ ρ(s·axis) h(Fᵀ s) L(s) ds  with the same synthesized lobes (independent of any
// operator or rotation code), and (b) the scalar double reference shade_reference, itself tested
// against quadrature, over several α, views, kernels, translucency and rotated lightings.
// Plus: serial == parallel bit for bit, a crowd of identical poses == single characters, the
// crowd's mat-mat synthesis == PoseModel::synthesize, and bad input.
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include "quadrature.hpp"
#include "random_directions.hpp"
#include "shading_cases.hpp"

#include <Eigen/Geometry>
#include <cmath>
#include <cstring>
#include <functional>
#include <random>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/pose_code.hpp"
#include "zhskin/runtime/shade_fast.hpp"
#include "zhskin/runtime/synthetic_model.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/runtime/procedural.hpp"

using namespace zhskin;

namespace {

using zhskin::test::random_direction;
using zhskin::test::random_rotation;

constexpr double kPi = 3.14159265358979323846;

// Two lobes per vertex (kHemisphereXY, d = 11); every vertex uses every feature: the constant
// row holds plausible lobes, the joint-feature rows small random slopes, so step 1 is a real
// mat-vec whose result depends on the pose.
PoseModel make_tube_model(std::uint32_t seed = 7) {
  PoseModel m = test::random_tube_lobe_model(
      12, 9, 2, ZhAxisEncoding::kHemisphereXY, seed,
      [](bool constant, std::mt19937& rng, std::uniform_real_distribution<double>& U, std::vector<float>& out) {
        for (int x = 0; x < 2; ++x) {
          Vec3 a = random_direction(rng);
          if (a.z() < 0.05) a = Vec3(a.x(), a.y(), 0.05 + std::abs(a.z())).normalized();
          out.push_back(constant ? float(0.7 * a.x()) : float(0.1 * U(rng)));
          out.push_back(constant ? float(0.7 * a.y()) : float(0.1 * U(rng)));
          for (int l = (x == 0 ? 0 : 1); l < 4; ++l)
            out.push_back(float(constant ? (l == 0 ? 1.5 + 0.5 * U(rng) : U(rng)) : 0.2 * U(rng)));
        }
      });
  m.validate("test model");
  return m;
}

using test::random_lighting;

using test::max_abs;
using test::relative_error;

void gauss_legendre(int n, double a, double b, std::vector<double>& x, std::vector<double>& w) {
  const zhskin::test::GaussLegendre g = zhskin::test::gauss_legendre(n, a, b);  // tests/support/quadrature.hpp
  x = g.x;
  w = g.w;
}

// ∫ ρ(s·w) f(s) ds with ρ(z) = (α+1)/(2π) z^α on z > 0 (z = u² so z^α dz is polynomial in u
// for integer α) × 24 uniform φ nodes (exact for f's trigonometric degree 6).
Eigen::Vector3d integrate_phong(const Vec3& w, double alpha, const std::function<Eigen::Vector3d(const Vec3&)>& f) {
  std::vector<double> u, wu;
  gauss_legendre(80, 0, 1, u, wu);
  const Vec3 helper = std::abs(w.x()) < 0.6 ? Vec3::UnitX() : Vec3::UnitY();
  const Vec3 e1 = (helper - helper.dot(w) * w).normalized(), e2 = w.cross(e1);
  Eigen::Vector3d acc = Eigen::Vector3d::Zero();
  const int nphi = 24;
  for (std::size_t k = 0; k < u.size(); ++k) {
    const double z = u[k] * u[k], sz = std::sqrt(std::max(0.0, 1 - z * z));
    const double weight = wu[k] * 2 * u[k] * (alpha + 1) / (2 * kPi) * std::pow(z, alpha) * 2 * kPi / nphi;
    for (int j = 0; j < nphi; ++j) {
      const double phi = 2 * kPi * (j + 0.5) / nphi;
      acc += weight * f(z * w + sz * (std::cos(phi) * e1 + std::sin(phi) * e2));
    }
  }
  return acc;
}

using test::BrdfCase;
using test::shade_input;
using test::shading_modes;

PoseModel make_sh_model(int code_outputs) { return test::sh_tube_model(code_outputs); }

Eigen::Vector3d eval_sh_lighting(const ShLighting& L, const Vec3& s) {
  double y[16];
  sh_eval_unit(s.x(), s.y(), s.z(), y);
  Eigen::Vector3d out = Eigen::Vector3d::Zero();
  for (int i = 0; i < 16; ++i) out += y[i] * L.row(i).transpose();
  return out;
}

// The engine against the double reference for every mode of shading_modes(), three poses, views
// and randomly rotated lightings: returns the worst relative error, counts the frames.
double fast_vs_reference_every_mode(const PoseModel& model, double bound, const std::string& what, int& checked) {
  const Character& c = model.character;
  ShadeEngine engine(model);
  std::mt19937 rng(11);
  const std::vector<Vec3> eyes = {Vec3(0.7, -2.5, 1.4), Vec3(-3, 0.5, 0.2), Vec3(0.1, 0.2, 4)};
  double worst = 0;
  for (const BrdfCase& cs : shading_modes()) {
    for (int view = 0; view < 3; ++view) {
      const ShadeInput in = shade_input(model, sample_clip(c, c.clip("bend"), 0.2 + 0.3 * view),
                                        rotate_lighting(random_lighting(100 + view), random_rotation(rng)), eyes[view],
                                        cs.brdf, cs.shadows);
      const std::vector<Eigen::Vector3f> ref = shade_reference(in);
      std::vector<Eigen::Vector3f> fast;
      engine.shade(in.pose, {}, {.lighting = in.lighting, .eye = in.camera.eye, .brdf = &cs.brdf, .shadows = cs.shadows},
                   fast);
      const double e = relative_error(fast, ref);
      EXPECT_LT(e, bound) << cs.brdf.spec << " shadows " << cs.shadows << " view " << view << " " << what;
      worst = std::max(worst, e);
      ++checked;
    }
  }
  return worst;
}

}  // namespace

TEST(ShadeFast, PhongMatchesDirectQuadrature) {
  const PoseModel model = make_tube_model();
  const Character& c = model.character;
  const Pose pose = sample_clip(c, c.clip("bend"), 0.7);
  const std::vector<double> features = pose_features(c, model.feature_spec, pose);
  std::vector<ZhLobeF> lobes;
  model.synthesize_lobes(features, lobes);
  SkinnedMesh mesh;
  Skinner(c).skin_pose(pose, mesh, Threading::serial);

  const ShLighting L = random_lighting(3);
  const Vec3 eye(0.9, -2.2, 1.6);
  for (double alpha : {2.0, 9.0}) {
    const Brdf brdf = phong_brdf(alpha);
    ShadeEngine engine(model);
    std::vector<Eigen::Vector3f> rgb;
    engine.shade(pose, {}, {.lighting = L, .eye = eye, .brdf = &brdf}, rgb);
    double worst = 0;
    for (std::size_t p = 0; p < mesh.count; p += 7) {
      const Vec3 pos = mesh.position(p).cast<double>(), n = mesh.normal(p).cast<double>().normalized();
      const Mat3 F = mesh.frame(p).cast<double>();
      const Vec3 wo = (eye - pos).normalized();
      const Vec3 r = (2 * n.dot(wo) * n - wo).normalized();
      ZhLobe lb[2];
      for (int x = 0; x < 2; ++x) {
        const ZhLobeF& f = lobes[p * 2 + x];
        lb[x].axis = Vec3(f.axis[0], f.axis[1], f.axis[2]);
        lb[x].g = Eigen::Vector4d(f.g[0], f.g[1], f.g[2], f.g[3]);
      }
      const Eigen::Vector3d expect = integrate_phong(r, alpha, [&](const Vec3& s) {
        return (zh_eval(std::span<const ZhLobe>(lb, 2), F.transpose() * s) * eval_sh_lighting(L, s)).eval();
      });
      const double scale = std::max(1.0, expect.cwiseAbs().maxCoeff());
      worst = std::max(worst, (rgb[p].cast<double>() - expect).cwiseAbs().maxCoeff() / scale);
    }
    EXPECT_LT(worst, 2e-4) << "alpha " << alpha;
  }
}

TEST(ShadeFast, MatchesReferenceAcrossModesViewsAndLightings) {
  int checked = 0;
  const double worst = fast_vs_reference_every_mode(make_tube_model(), 1e-4, "2 lobes", checked);
  EXPECT_EQ(checked, 33);
  std::printf("worst relative error fast vs reference: %.3g\n", worst);
}

TEST(ShadeFast, SerialEqualsParallelBitForBit) {
  const PoseModel model = make_tube_model();
  const Character& c = model.character;
  ShadeEngine engine(model);
  const Brdf brdf = phong_brdf(17);
  const Pose pose = sample_clip(c, c.clip("bend"), 0.45);
  const FastShadeFrame frame{.lighting = random_lighting(9), .eye = Vec3(1, -2, 1), .brdf = &brdf};
  std::vector<Eigen::Vector3f> a, b;
  engine.shade(pose, {}, frame, a, Threading::serial);
  engine.shade(pose, {}, frame, b, Threading::parallel);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i], b[i]) << i;
}

TEST(ShadeFast, Float16StorageStaysCloseToFloat32) {
  // Independent answer: the float32 engine, itself tested against shade_reference. Half
  // precision rounds each coefficient by at most 2^-11 relative.
  const PoseModel model = make_tube_model();
  const Character& c = model.character;
  ShadeEngine e32(model), e16(model, CoefficientStorage::f16);
  EXPECT_LT(e16.bytes_per_frame(), e32.bytes_per_frame());
  const Brdf brdf = phong_brdf(8);
  const Pose pose = sample_clip(c, c.clip("bend"), 0.6);
  const FastShadeFrame frame{.lighting = random_lighting(11), .eye = Vec3(1, -2, 1), .brdf = &brdf};
  std::vector<Eigen::Vector3f> a, b;
  e32.shade(pose, {}, frame, a);
  e16.shade(pose, {}, frame, b);
  double num = 0, den = 0, diff = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    num += (a[i] - b[i]).squaredNorm();
    den += a[i].squaredNorm();
    diff = std::max(diff, double((a[i] - b[i]).norm()));
  }
  EXPECT_LT(std::sqrt(num / den), 2e-3);
  EXPECT_GT(diff, 0.0);  // it really is a different storage
}

TEST(ShadeFast, CrowdSynthesisEqualsPerCharacterSynthesis) {
  const PoseModel model = make_tube_model();
  const Character& c = model.character;
  ShadeEngine engine(model);
  const std::size_t K = 21, F = model.feature_count(), d = model.params_per_vertex, n = model.vertex_count();
  std::vector<float> feats(K * F);
  std::vector<std::vector<double>> fd(K);
  for (std::size_t k = 0; k < K; ++k) {
    fd[k] = pose_features(c, model.feature_spec, sample_clip(c, c.clip("bend"), double(k) / K));
    for (std::size_t j = 0; j < F; ++j) feats[k * F + j] = float(fd[k][j]);
  }
  std::vector<float> params;
  engine.synthesize_crowd(feats, K, params);
  ASSERT_EQ(params.size(), K * n * d);
  double worst = 0;
  for (std::size_t k = 0; k < K; ++k) {
    // Hand-written sum in double over the CSR rows (independent of both synthesizers).
    for (std::size_t p = 0; p < n; ++p)
      for (std::size_t q = 0; q < d; ++q) {
        double s = 0;
        for (std::uint32_t r = model.feature_offsets[p]; r < model.feature_offsets[p + 1]; ++r)
          s += fd[k][model.feature_index[r]] * double(model.coefficients[r * d + q]);
        worst = std::max(worst, std::abs(s - double(params[(k * n + p) * d + q])));
      }
  }
  EXPECT_LT(worst, 1e-5);
}

TEST(ShadeFast, CrowdOfIdenticalPosesShadesLikeSingles) {
  const PoseModel model = make_tube_model();
  const Character& c = model.character;
  ShadeEngine engine(model);
  const Brdf brdf = phong_brdf(6);
  const FastShadeFrame frame{.lighting = random_lighting(4), .eye = Vec3(0.3, -3, 0.8), .brdf = &brdf};
  const std::vector<Pose> poses(5, sample_clip(c, c.clip("bend"), 0.8));
  std::vector<std::vector<Eigen::Vector3f>> crowd;
  engine.shade_crowd(poses, {}, frame, crowd);
  std::vector<Eigen::Vector3f> single;
  engine.shade(poses[0], {}, frame, single);
  ASSERT_EQ(crowd.size(), 5u);
  for (const auto& one : crowd) EXPECT_LT(relative_error(one, single), 1e-6);
  // Different poses really shade differently (the test can fail).
  const std::vector<Pose> mixed = {sample_clip(c, c.clip("bend"), 0.0), sample_clip(c, c.clip("bend"), 1.0)};
  engine.shade_crowd(mixed, {}, frame, crowd);
  EXPECT_GT(relative_error(crowd[0], crowd[1]), 1e-3);
}

TEST(ShadeFast, BadInputIsAClearError) {
  const PoseModel model = make_tube_model();
  ShadeEngine engine(model);
  const Brdf brdf = diffuse_brdf();
  std::vector<Eigen::Vector3f> rgb;
  const FastShadeFrame frame{.lighting = random_lighting(1), .eye = Vec3(0, 0, 3), .brdf = &brdf};
  const Pose rest = rest_pose(model.character);
  const auto expect_error = [&](const std::function<void()>& f, const std::string& needle) {
    try {
      f();
      ADD_FAILURE() << "no error for " << needle;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  std::vector<double> short_f(model.feature_count() - 1, 0.0);
  expect_error([&] { engine.shade(rest, short_f, frame, rgb); }, "feature vector");
  std::vector<double> nan_f(model.feature_count(), 0.0);
  nan_f[0] = std::nan("");
  expect_error([&] { engine.shade(rest, nan_f, frame, rgb); }, "not finite");
  expect_error([&] { engine.shade(Pose(1), {}, frame, rgb); }, "joints");
  FastShadeFrame nobrdf = frame;
  nobrdf.brdf = nullptr;
  expect_error([&] { engine.shade(rest, {}, nobrdf, rgb); }, "BRDF");
  FastShadeFrame badlight = frame;
  badlight.lighting(3, 1) = INFINITY;
  expect_error([&] { engine.shade(rest, {}, badlight, rgb); }, "lighting");
  PoseModel broken = model;
  broken.coefficients.pop_back();
  expect_error([&] { ShadeEngine e(broken); }, "model");
  // A crowd's characters are prepared on several threads: the first bad one is still the one named.
  std::vector<Pose> crowd(12, rest);
  crowd[9] = Pose(1);
  crowd[4] = Pose(3);
  std::vector<std::vector<Eigen::Vector3f>> shades;
  for (const Threading th : {Threading::serial, Threading::parallel}) {
    tbb::global_control two(tbb::global_control::max_allowed_parallelism, 2);
    expect_error([&] { engine.shade_crowd(crowd, {}, frame, shades, th); }, "crowd pose 4");
  }
}

// Every lobe encoding (the fit ships kBand1Vector) decodes in the SIMD path exactly as
// zh_decode does for the reference: random parameters in each encoding, against the reference.
TEST(ShadeFast, EveryEncodingMatchesReference) {
  for (ZhAxisEncoding enc : {ZhAxisEncoding::kHemisphereXY, ZhAxisEncoding::kUnitXYZ, ZhAxisEncoding::kBand1Vector}) {
    for (int lobes : {1, 2, 3}) {
      PoseModel m = make_tube_model();
      m.lobes = lobes;
      m.encoding = enc;
      m.params_per_vertex = zh_param_count(lobes, enc);
      const std::size_t F = m.feature_count(), d = m.params_per_vertex;
      const int g0 = enc == ZhAxisEncoding::kHemisphereXY ? 2 : 3;
      std::mt19937 rng(lobes * 10 + int(enc));
      std::uniform_real_distribution<double> U(-1, 1);
      m.coefficients.clear();
      for (std::size_t r = 0; r < m.feature_index.size(); ++r) {
        const bool constant = std::size_t(m.feature_index[r]) + 1 == F;
        for (std::size_t q = 0; q < d; ++q)
          m.coefficients.push_back(float(constant ? (int(q) == g0 ? 1.5 : 0.8 * U(rng)) : 0.1 * U(rng)));
      }
      m.validate("test model");
      ShadeEngine engine(m);
      const Character& c = m.character;
      for (const Brdf& brdf : {phong_brdf(8), translucency_brdf(0.5)}) {
        ShadeInput in;
        in.model = &m;
        in.pose = sample_clip(c, c.clip("bend"), 0.55);
        in.lighting = random_lighting(77);
        in.camera.eye = Vec3(-0.6, -2.4, 1.1);
        in.brdf = brdf;
        const std::vector<Eigen::Vector3f> ref = shade_reference(in);
        std::vector<Eigen::Vector3f> fast;
        engine.shade(in.pose, {}, {.lighting = in.lighting, .eye = in.camera.eye, .brdf = &brdf}, fast);
        EXPECT_LT(relative_error(fast, ref), 1e-4) << "encoding " << int(enc) << " lobes " << lobes << " " << brdf.spec;
      }
    }
  }
}

// ---- SH-target models (METHOD.md §4 last bullet: v* = D(R) v by fixed zonal axes) ------------

// The fast path against the double reference (whose D(R) is sh.hpp's exact rotation) for an SH
// model and a pose-code SH model: every mode, shadows on and off, three poses and views, rotated
// lightings.
TEST(ShadeFast, ShModelsMatchReferenceAcrossModesViewsAndLightings) {
  for (int code : {0, 7}) {
    const PoseModel model = make_sh_model(code);
    ASSERT_EQ(model.input_count(), code == 0 ? model.feature_count() : std::size_t(code) + 1);
    int checked = 0;
    const double worst = fast_vs_reference_every_mode(model, 1e-5, "SH, pose code K = " + std::to_string(code), checked);
    EXPECT_EQ(checked, 33);
    std::printf("SH model (pose code K = %d): worst relative error fast vs reference %.3g\n", code, worst);
  }
}

// Geometric features (the shipped encoding): the engine computes them from the frame's global
// matrices with the bind part kept once (GeometricBind), the reference with pose_features.
TEST(ShadeFast, GeometricFeaturesMatchReference) {
  const PoseModel model = test::sh_tube_model(7, 5, FeatureEncoding::geometric);
  ASSERT_EQ(model.feature_spec.encoding, FeatureEncoding::geometric);
  int checked = 0;
  const double worst = fast_vs_reference_every_mode(model, 1e-5, "SH, geometric features", checked);
  EXPECT_EQ(checked, 33);
  std::printf("SH model, geometric features: worst relative error fast vs reference %.3g\n", worst);
  // The features really move the shading: two poses differ.
  const Character& c = model.character;
  ShadeEngine engine(model);
  const Brdf brdf = phong_brdf(5);
  const FastShadeFrame frame{.lighting = random_lighting(3), .eye = Vec3(0.5, -2, 1), .brdf = &brdf};
  std::vector<Eigen::Vector3f> a, b;
  engine.shade(sample_clip(c, c.clip("bend"), 0.1), {}, frame, a);
  engine.shade(sample_clip(c, c.clip("bend"), 0.9), {}, frame, b);
  EXPECT_GT(relative_error(a, b), 1e-3);
}

// The pose code's float MLP (vectorised tanh, pose_code.cpp) against the same MLP in double with
// std::tanh, pre-activations from -12 to 12 (both tanh branches and the saturation), and a batch
// of characters equal to one at a time bit for bit (what a crowd relies on).
TEST(ShadeFast, PoseCodeMlpMatchesDoubleAndItsBatchEqualsSingles) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> U(-1, 1);
  PoseCode g;
  g.inputs = 13, g.outputs = 7;
  for (int i = 0; i < g.inputs; ++i) g.shift.push_back(0.1f * U(rng)), g.scale.push_back(1 + 0.5f * U(rng));
  for (int o = 0; o < g.outputs; ++o) g.out_scale.push_back(1 + 0.5f * U(rng));
  int width = g.inputs;
  for (int out : {37, 29, g.outputs}) {
    PoseCode::Layer L;
    L.in = width, L.out = out;
    for (int k = 0; k < L.in * L.out; ++k) L.weights.push_back(3.0f * U(rng) / std::sqrt(float(L.in)));
    for (int o = 0; o < out; ++o) L.bias.push_back(0.5f * U(rng));
    g.layers.push_back(L);
    width = out;
  }
  g.validate("test code");
  constexpr int kN = 37;  // AVX-512 batches of 32 and a rest; AVX2 ones of 16
  std::vector<std::vector<float>> x(kN, std::vector<float>(g.inputs)), one(kN, std::vector<float>(g.outputs)),
      many = one;
  std::vector<float> scratch;
  double worst = 0, scale = 0;
  for (int c = 0; c < kN; ++c) {
    for (float& v : x[c]) v = 4 * U(rng);
    g.evaluate(x[c].data(), one[c].data(), scratch);
    std::vector<double> h(g.inputs);
    for (int i = 0; i < g.inputs; ++i) h[i] = (double(x[c][i]) - g.shift[i]) * g.scale[i];
    for (std::size_t l = 0; l < g.layers.size(); ++l) {
      const PoseCode::Layer& L = g.layers[l];
      std::vector<double> y(L.out);
      for (int o = 0; o < L.out; ++o) {
        double s = L.bias[o];
        for (int i = 0; i < L.in; ++i) s += double(L.weights[i * L.out + o]) * h[i];  // in-major
        y[o] = l + 1 < g.layers.size() ? std::tanh(s) : s;
      }
      h = y;
    }
    for (int o = 0; o < g.outputs; ++o) {
      const double ref = h[o] * g.out_scale[o];
      worst = std::max(worst, std::abs(one[c][o] - ref)), scale = std::max(scale, std::abs(ref));
    }
  }
  EXPECT_LT(worst / scale, 1e-5);
  const float* xs[kN];
  float* ys[kN];
  for (int c = 0; c < kN; ++c) xs[c] = x[c].data(), ys[c] = many[c].data();
  for (Isa isa : available_isas()) {  // the batch kernels of each ISA
    for (std::size_t n : {std::size_t(2), std::size_t(kN)}) {
      std::vector<float> scratch2;
      for (auto& m : many) std::fill(m.begin(), m.end(), 0.0f);
      g.evaluate_batch(xs, ys, n, scratch2, isa);
      for (std::size_t c = 0; c < n; ++c)
        for (int o = 0; o < g.outputs; ++o) ASSERT_EQ(many[c][o], one[c][o]) << isa_name(isa) << " " << c << " " << o;
    }
  }
  std::printf("pose code MLP: float against double %.3g relative\n", worst / scale);

  // The file keeps W row-major (out × in) whatever the memory layout: the first layer's weights
  // follow outputs, kind, shift, scale, out_scale, the layer count, in and out and their count.
  BinaryWriter w;
  write_pose_code(w, g);
  const std::vector<std::uint8_t>& bytes = w.bytes();
  const std::size_t at = 4 + 4 + 2 * (8 + 4 * std::size_t(g.inputs)) + (8 + 4 * std::size_t(g.outputs)) + 4 + 4 + 4 + 8;
  const PoseCode::Layer& L0 = g.layers[0];
  for (int o = 0; o < L0.out; o += 5)
    for (int i = 0; i < L0.in; i += 3) {
      float v;
      std::memcpy(&v, bytes.data() + at + 4 * (std::size_t(o) * L0.in + i), 4);
      ASSERT_EQ(v, L0.weights[std::size_t(i) * L0.out + o]) << o << " " << i;
    }
  BinaryReader r(bytes, "memory");
  const PoseCode back = read_pose_code(r, g.inputs);
  for (std::size_t l = 0; l < g.layers.size(); ++l) EXPECT_EQ(back.layers[l].weights, g.layers[l].weights);
}

// Given features drive step 1 through the pose code (u = [g(x); 1]) while the pose skins.
TEST(ShadeFast, ShPoseCodeUsesTheGivenFeatures) {
  const PoseModel model = make_sh_model(6);
  const Character& c = model.character;
  ShadeEngine engine(model);
  const Brdf brdf = phong_brdf(5);
  ShadeInput in = shade_input(model, sample_clip(c, c.clip("bend"), 0.3), random_lighting(21), Vec3(0.5, -2, 1), brdf);
  in.features = pose_features(c, model.feature_spec, sample_clip(c, c.clip("bend"), 0.9));
  const FastShadeFrame frame{.lighting = in.lighting, .eye = in.camera.eye, .brdf = &brdf};
  std::vector<Eigen::Vector3f> given, plain;
  engine.shade(in.pose, in.features, frame, given);
  engine.shade(in.pose, {}, frame, plain);
  EXPECT_LT(relative_error(given, shade_reference(in)), 1e-5);
  EXPECT_GT(relative_error(given, plain), 1e-3);  // the code's inputs really matter
}

TEST(ShadeFast, ShSerialEqualsParallelBitForBit) {
  const PoseModel model = make_sh_model(7);
  const Character& c = model.character;
  ShadeEngine engine(model);
  for (const Brdf& brdf : {phong_brdf(17), diffuse_brdf()}) {
    const FastShadeFrame frame{.lighting = random_lighting(9), .eye = Vec3(1, -2, 1), .brdf = &brdf};
    std::vector<Eigen::Vector3f> a, b;
    engine.shade(sample_clip(c, c.clip("bend"), 0.45), {}, frame, a, Threading::serial);
    engine.shade(sample_clip(c, c.clip("bend"), 0.45), {}, frame, b, Threading::parallel);
    ASSERT_EQ(a.size(), b.size());
    for (std::size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i], b[i]) << brdf.spec << " " << i;
  }
}

// float16 rows of an SH model (stored as zonal weights) against the double reference.
TEST(ShadeFast, ShFloat16StaysWithinAThousandth) {
  const PoseModel model = make_sh_model(7);
  const Character& c = model.character;
  ShadeEngine e16(model, CoefficientStorage::f16), e32(model);
  EXPECT_LT(e16.bytes_per_frame(), e32.bytes_per_frame());
  for (const Brdf& brdf : {phong_brdf(8), diffuse_brdf(), translucency_brdf(0.5)}) {
    const ShadeInput in = shade_input(model, sample_clip(c, c.clip("bend"), 0.6), random_lighting(11), Vec3(1, -2, 1), brdf);
    const FastShadeFrame frame{.lighting = in.lighting, .eye = in.camera.eye, .brdf = &brdf};
    std::vector<Eigen::Vector3f> a, b;
    e16.shade(in.pose, {}, frame, a);
    e32.shade(in.pose, {}, frame, b);
    const double e = relative_error(a, shade_reference(in));
    EXPECT_LT(e, 1e-3) << brdf.spec;
    EXPECT_GT(relative_error(a, b), 0.0) << brdf.spec;  // it really is a different storage
    std::printf("float16 %s: relative error %.3g\n", brdf.spec.c_str(), e);
  }
}

// A crowd of K different poses equals K single shades bit for bit (the crowd's step 1 shares each
// coefficient load among several characters, in the same order of sums), for every target and
// for crowds that are not a multiple of the engine's character chunk. On AMX tiles (Isa::amx,
// int8 rows, crowd_tiles.hpp) step 1's weights are two bf16 halves: the same to 1e-5.
TEST(ShadeFast, CrowdEqualsSingleShadesForEveryTarget) {
  const std::vector<PoseModel> models = {make_tube_model(), make_sh_model(0), make_sh_model(7),
                                         test::sh_tube_model(7, 5, FeatureEncoding::geometric)};
  for (const PoseModel& model : models) {
    const Character& c = model.character;
    for (CoefficientStorage storage : {CoefficientStorage::f32, CoefficientStorage::f16, CoefficientStorage::i8}) {
      ShadeEngine engine(model, storage);
      const bool tiles = engine.isa() == Isa::amx && storage == CoefficientStorage::i8;
      for (const Brdf& brdf : {phong_brdf(6), diffuse_brdf()}) {
        const FastShadeFrame frame{.lighting = random_lighting(4), .eye = Vec3(0.3, -3, 0.8), .brdf = &brdf};
        std::vector<Pose> poses;
        for (int k = 0; k < 40; ++k) poses.push_back(sample_clip(c, c.clip("bend"), k / 39.0));  // whole chunks and a rest
        std::vector<std::vector<Eigen::Vector3f>> crowd;
        engine.shade_crowd(poses, {}, frame, crowd);
        ASSERT_EQ(crowd.size(), poses.size());
        for (std::size_t k = 0; k < poses.size(); ++k) {
          std::vector<Eigen::Vector3f> single;
          engine.shade(poses[k], {}, frame, single);
          ASSERT_EQ(single.size(), crowd[k].size());
          if (tiles) {
            EXPECT_LT(relative_error(crowd[k], single), 1e-5) << model_target_name(model.target) << " " << brdf.spec;
            continue;
          }
          for (std::size_t i = 0; i < single.size(); ++i)
            ASSERT_EQ(crowd[k][i], single[i]) << model_target_name(model.target) << " " << brdf.spec << " character "
                                             << k << " vertex " << i;
        }
        EXPECT_GT(relative_error(crowd[0], crowd[7]), 1e-3);  // different poses shade differently
      }
    }
  }
}

// The crowd's mat-mat for an SH pose-code model against a double sum over the CSR rows of the
// step-1 inputs u = [g(x); 1].
TEST(ShadeFast, ShCrowdSynthesisEqualsDoubleSum) {
  const PoseModel model = make_sh_model(7);
  const Character& c = model.character;
  ShadeEngine engine(model);
  const std::size_t K = 5, U = model.input_count(), d = model.params_per_vertex, n = model.vertex_count();
  std::vector<float> inputs;
  InputScratch scratch;
  for (std::size_t k = 0; k < K; ++k) {
    const std::vector<float>& u =
        checked_inputs(model, pose_features(c, model.feature_spec, sample_clip(c, c.clip("bend"), double(k) / K)), scratch);
    inputs.insert(inputs.end(), u.begin(), u.end());
  }
  std::vector<float> params;
  engine.synthesize_crowd(inputs, K, params);
  ASSERT_EQ(params.size(), K * n * d);
  double worst = 0;
  for (std::size_t k = 0; k < K; ++k)
    for (std::size_t p = 0; p < n; ++p)
      for (std::size_t q = 0; q < d; ++q) {
        double s = 0;
        for (std::uint32_t r = model.feature_offsets[p]; r < model.feature_offsets[p + 1]; ++r)
          s += double(inputs[k * U + model.feature_index[r]]) * double(model.coefficients[r * d + q]);
        worst = std::max(worst, std::abs(s - double(params[(k * n + p) * d + q])));
      }
  EXPECT_LT(worst, 1e-5);
}

// The flop model counts the SH path's own step 3 and the pose code.
TEST(ShadeFast, FlopModelCountsTheShPath) {
  const PoseModel sh = make_sh_model(7), lobes = make_tube_model();
  const Brdf phong = phong_brdf(8), diffuse = diffuse_brdf();
  EXPECT_NE(shading_flops_per_vertex(sh, phong), shading_flops_per_vertex(lobes, phong));
  EXPECT_GT(shading_flops_per_vertex(sh, phong), shading_flops_per_vertex(sh, diffuse));  // the rotation D(R)
  EXPECT_EQ(shading_flops_per_vertex(sh, phong, false), shading_flops_per_vertex(lobes, phong, false));
  EXPECT_DOUBLE_EQ(synthesis_flops(sh), 2.0 * sh.feature_index.size() * 16 + 2.0 * sh.code.multiply_adds());
}
