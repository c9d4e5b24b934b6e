// Run-time ISA dispatch (zhskin/runtime/isa.hpp) and the tables/scratch split of the fast shading
// (shade_fast.hpp): every ISA compiled in and supported here against the double reference
// shade_reference (itself tested against quadrature), float16 against float32 on every ISA, the
// ISA an engine reports, ZHSKIN_ISA, and one ShadeTables shared by threads with their own scratch
// (bit for bit the results of one engine shading alone). tests/CMakeLists.txt also runs
// shade_fast_test, shade_alloc_test and skinning_test once per compiled ISA.
#include <gtest/gtest.h>

#include <cstdlib>
#include <random>
#include <string>
#include <thread>

#include "../../src/runtime/shade_kernels.hpp"
#include "shading_cases.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/isa.hpp"
#include "zhskin/runtime/shade_fast.hpp"
#include "zhskin/runtime/sh.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/procedural.hpp"

using namespace zhskin;

namespace {

using test::random_lighting;

using test::relative_error;

// The models of the fast path: the paper's linear lobes, SH, the SH pose code (the default shape).
std::vector<std::pair<std::string, PoseModel>> models() {
  SyntheticModelOptions lobes;
  lobes.target = ModelTarget::lobes;
  lobes.slope = 0.2;
  return {{"lobes", synthetic_model(make_bending_tube({.segments = 12, .rings = 9}).character, lobes)},
          {"sh", test::sh_tube_model(0)},
          {"sh pose code", test::sh_tube_model(7)}};
}

class ScopedEnv {
 public:
  ScopedEnv(const char* name, const char* value) : name_(name) {
    if (const char* old = std::getenv(name)) old_ = old, had_ = true;
    if (value) setenv(name, value, 1);
    else unsetenv(name);
  }
  ~ScopedEnv() {
    if (had_) setenv(name_, old_.c_str(), 1);
    else unsetenv(name_);
  }

 private:
  const char* name_;
  std::string old_;
  bool had_ = false;
};

}  // namespace

TEST(Isa, NamesTheAvailableKernels) {
  for (Isa isa : {Isa::scalar, Isa::avx2, Isa::avx512, Isa::amx}) EXPECT_EQ(parse_isa(isa_name(isa)), isa);
  EXPECT_FALSE(parse_isa("sse9"));
  const std::vector<Isa> isas = available_isas();
  ASSERT_FALSE(isas.empty());
  EXPECT_EQ(isas.front(), Isa::scalar);
  EXPECT_TRUE(isa_compiled(Isa::avx2));
  {
    const ScopedEnv env("ZHSKIN_ISA", nullptr);
    EXPECT_EQ(default_isa(), isas.back());  // the best this CPU runs
  }
  for (Isa isa : isas) {
    const ScopedEnv env("ZHSKIN_ISA", isa_name(isa));
    EXPECT_EQ(default_isa(), isa);
    const PoseModel model = test::sh_tube_model(3);
    EXPECT_EQ(ShadeEngine(model).isa(), isa);  // what the engine runs is what it reports
  }
  {
    const ScopedEnv env("ZHSKIN_ISA", "sse9");
    try {
      (void)default_isa();
      ADD_FAILURE() << "no error for an unknown ISA";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("unknown ISA"), std::string::npos) << e.what();
    }
  }
  if (!isa_supported(Isa::avx512)) {
    const PoseModel model = test::sh_tube_model(0);
    EXPECT_THROW(ShadeEngine(model, ShadeOptions{.storage = {}, .isa = Isa::avx512}), Error);
  }
}

// Every ISA against the double reference, every mode of shading_modes(), three poses and views,
// both storages (float16: within 1e-3 of the reference and of float32).
TEST(Isa, EveryIsaMatchesTheReference) {
  const std::vector<Vec3> eyes = {Vec3(0.7, -2.5, 1.4), Vec3(-3, 0.5, 0.2), Vec3(0.1, 0.2, 4)};
  for (const auto& [name, model] : models()) {
    const Character& c = model.character;
    for (Isa isa : available_isas()) {
      ShadeEngine e32(model, ShadeOptions{CoefficientStorage::f32, isa});
      ShadeEngine e16(model, ShadeOptions{CoefficientStorage::f16, isa});
      ASSERT_EQ(e32.isa(), isa);
      double worst32 = 0, worst16 = 0, worst16_32 = 0;
      for (const test::BrdfCase& cs : test::shading_modes()) {
        for (int view = 0; view < 3; ++view) {
          const ShadeInput in = test::shade_input(model, sample_clip(c, c.clip("bend"), 0.2 + 0.3 * view),
                                                  random_lighting(100 + view), eyes[view], cs.brdf, cs.shadows);
          const std::vector<Eigen::Vector3f> ref = shade_reference(in);
          const FastShadeFrame frame{.lighting = in.lighting, .eye = in.camera.eye, .brdf = &cs.brdf, .shadows = cs.shadows};
          std::vector<Eigen::Vector3f> a, b;
          e32.shade(in.pose, {}, frame, a);
          e16.shade(in.pose, {}, frame, b);
          worst32 = std::max(worst32, relative_error(a, ref));
          worst16 = std::max(worst16, relative_error(b, ref));
          worst16_32 = std::max(worst16_32, relative_error(b, a));
        }
      }
      const double bound = name == "lobes" ? 1e-4 : 1e-5;
      EXPECT_LT(worst32, bound) << name << " " << isa_name(isa);
      EXPECT_LT(worst16, 1e-3) << name << " " << isa_name(isa);
      EXPECT_LT(worst16_32, 1e-3) << name << " " << isa_name(isa);
      std::printf("%-13s %-7s float32 %.3g, float16 %.3g (vs float32 %.3g) relative to the reference\n", name.c_str(),
                  isa_name(isa), worst32, worst16, worst16_32);
    }
  }
}

// Steps 3's SH rotation in ZYZ form (src/runtime/kernels/shade_kernels.cpp rotate_zyz: z rotations
// and the fixed D(X(90°)) per band) on every ISA against the exact double D(R) of sh_rotation:
// random rotations Z(α) Y(β) Z(γ) and SH vectors, the poles β = 0, π among them, every band, to 1e-5
// of the vector's largest coefficient.
TEST(Isa, ZyzShRotationMatchesTheExactRotation) {
  constexpr int W = fast::W;
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> U(-1, 1), A(-M_PI, M_PI);
  for (Isa isa : available_isas()) {
    const fast::Kernels& k = fast::kernels(isa);
    ASSERT_NE(k.rotate_sh, nullptr);
    double worst = 0;
    for (int round = 0; round < 8; ++round) {
      alignas(64) float angles[6][W], in[kShCoeffs][W], out[kShCoeffs][W];
      Mat3 R[W];
      ShVector v[W];
      for (int i = 0; i < W; ++i) {
        const double a = A(rng), g = A(rng);
        const double b = round == 0 && i < 4 ? (i % 2 ? M_PI : 0.0) * (i < 2 ? 1 : -1) : A(rng);  // poles
        R[i] = (Eigen::AngleAxisd(a, Vec3::UnitZ()) * Eigen::AngleAxisd(b, Vec3::UnitY()) *
                Eigen::AngleAxisd(g, Vec3::UnitZ()))
                   .toRotationMatrix();
        const double cs[6] = {std::cos(g), std::sin(g), std::cos(b), std::sin(b), std::cos(a), std::sin(a)};
        for (int j = 0; j < 6; ++j) angles[j][i] = float(cs[j]);
        for (int q = 0; q < kShCoeffs; ++q) v[i][q] = float(U(rng)), in[q][i] = float(v[i][q]);
      }
      k.rotate_sh(&angles[0][0], &in[0][0], &out[0][0]);
      for (int i = 0; i < W; ++i) {
        const ShVector ref = sh_rotation(R[i]).apply(v[i]);
        double e = 0;
        for (int q = 0; q < kShCoeffs; ++q) e = std::max(e, std::abs(out[q][i] - ref[q]));
        worst = std::max(worst, e / ref.cwiseAbs().maxCoeff());
      }
    }
    EXPECT_LT(worst, 1e-5) << isa_name(isa);
    std::printf("%-7s ZYZ SH rotation: %.3g relative to sh_rotation\n", isa_name(isa), worst);
  }
}

// The ISAs agree with each other to float rounding, crowds included (of 9, and of 20 with int8
// rows: amx's tiles).
TEST(Isa, IsasAgreeOnCrowds) {
  const PoseModel model = test::sh_tube_model(7);
  const Character& c = model.character;
  const Brdf brdf = phong_brdf(9);
  const FastShadeFrame frame{.lighting = random_lighting(3), .eye = Vec3(0.4, -2.5, 1.0), .brdf = &brdf};
  for (const auto& [K, storage] : {std::pair{9, CoefficientStorage::f32}, std::pair{20, CoefficientStorage::i8}}) {
    std::vector<Pose> poses;
    for (int k = 0; k < K; ++k) poses.push_back(sample_clip(c, c.clip("bend"), k / double(K - 1)));
    std::vector<std::vector<Eigen::Vector3f>> first;
    for (Isa isa : available_isas()) {
      ShadeEngine engine(model, ShadeOptions{.storage = storage, .isa = isa});
      std::vector<std::vector<Eigen::Vector3f>> crowd;
      engine.shade_crowd(poses, {}, frame, crowd);
      if (first.empty()) first = crowd;
      for (std::size_t k = 0; k < poses.size(); ++k)
        EXPECT_LT(relative_error(crowd[k], first[k]), 1e-5) << isa_name(isa) << " " << K;
    }
  }
}

// One ShadeTables shared by two threads, each with its own engine (scratch): every frame equals, bit
// for bit, the same frame shaded by a lone engine.
TEST(ShadeTables, SharedByThreadsWithTheirOwnScratch) {
  const PoseModel model = test::sh_tube_model(7);
  const Character& c = model.character;
  const auto tables = std::make_shared<const ShadeTables>(model);
  const Brdf brdf = phong_brdf(5);
  const auto frame_of = [&](int f) {
    return FastShadeFrame{.lighting = random_lighting(f), .eye = Vec3(0.5, -2.5 + 0.1 * f, 1), .brdf = &brdf};
  };
  constexpr int kFrames = 12;
  std::vector<std::vector<Eigen::Vector3f>> expect(kFrames);
  {
    ShadeEngine alone(model);
    for (int f = 0; f < kFrames; ++f) alone.shade(sample_clip(c, c.clip("bend"), f / 11.0), {}, frame_of(f), expect[f]);
  }
  std::vector<std::vector<Eigen::Vector3f>> got[2];
  const auto worker = [&](int t) {
    ShadeEngine engine(tables);
    got[t].resize(kFrames);
    for (int i = 0; i < kFrames; ++i) {
      const int f = t == 0 ? i : kFrames - 1 - i;
      engine.shade(sample_clip(c, c.clip("bend"), f / 11.0), {}, frame_of(f), got[t][f], Threading::serial);
    }
  };
  std::thread a(worker, 0), b(worker, 1);
  a.join();
  b.join();
  for (int t = 0; t < 2; ++t)
    for (int f = 0; f < kFrames; ++f) {
      ASSERT_EQ(got[t][f].size(), expect[f].size());
      for (std::size_t i = 0; i < expect[f].size(); ++i) ASSERT_EQ(got[t][f][i], expect[f][i]) << t << " " << f << " " << i;
    }
}
