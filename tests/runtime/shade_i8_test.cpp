// int8 coefficient storage (CoefficientStorage::i8, model.hpp): the quantization against its
// definition, the model file round trip, and the fast path's int8 tables against the double
// reference, on the SH pose-code model (zonal rows) and on a lobe model.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <string>
#include <unistd.h>

#include "shading_cases.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/model.hpp"
#include "zhskin/runtime/sh_axes.hpp"
#include "zhskin/runtime/shade_fast.hpp"
#include "zhskin/runtime/shade_reference.hpp"
#include "zhskin/runtime/synthetic_model.hpp"
#include "zhskin/runtime/procedural.hpp"
#include "zhskin/runtime/error.hpp"

using namespace zhskin;
using test::random_lighting;
using test::relative_error;

namespace {

PoseModel sh_model() { return test::sh_tube_model(9, 3); }
PoseModel lobe_model() {
  return synthetic_model(make_bending_tube({.segments = 12, .rings = 9}).character, {.target = ModelTarget::lobes});
}

PoseModel as_i8(PoseModel m) {
  m.storage = CoefficientStorage::i8;
  m.round_coefficients_to_storage();
  return m;
}

// Row r in the fast path's form, in double (zonal weights for SH targets).
std::vector<double> fast_row(const PoseModel& m, std::size_t r) {
  const int d = m.params_per_vertex;
  std::vector<double> v(d), z(d);
  for (int k = 0; k < d; ++k) v[k] = m.coefficients[r * d + k];
  if (m.target == ModelTarget::sh) sh_row_to_zonal(v.data(), z.data());
  else z = v;
  return z;
}

}  // namespace

// Every block row (16 consecutive vertices, one input): the scale is max|z|/127 over the
// original rows, each stored row is within half a step of its original and is q·s exactly
// (up to float rounding of the SH form).
TEST(ShadeI8, QuantizationFollowsItsDefinition) {
  for (const PoseModel& m : {sh_model(), lobe_model()}) {
    const PoseModel q = as_i8(m);
    const BlockRowLayout L = block_row_layout(m, kI8Block);
    ASSERT_EQ(q.coefficient_scales.size(), L.inputs.size());
    std::vector<double> mx(L.inputs.size(), 0.0);
    for (std::size_t r = 0; r < L.row_of.size(); ++r)
      for (double v : fast_row(m, r)) mx[L.row_of[r]] = std::max(mx[L.row_of[r]], std::abs(v));
    double worst_step = 0;
    for (std::size_t r = 0; r < L.row_of.size(); ++r) {
      const double s = q.coefficient_scales[L.row_of[r]], big = mx[L.row_of[r]];
      EXPECT_NEAR(s, big / 127, 1e-7 * big + 1e-30) << r;
      const std::vector<double> z0 = fast_row(m, r), z1 = fast_row(q, r);
      std::int8_t k[32];
      q.i8_row(r, float(s), k);
      for (std::size_t i = 0; i < z0.size(); ++i) {
        EXPECT_LE(std::abs(z1[i] - z0[i]), 0.5 * s * (1 + 1e-5) + 1e-12) << r << " " << i;
        EXPECT_NEAR(z1[i], double(k[i]) * s, 1e-6 * big + 1e-12) << r << " " << i;
        if (s > 0) worst_step = std::max(worst_step, std::abs(z1[i] - z0[i]) / s);
      }
    }
    EXPECT_GT(worst_step, 0.25);  // it really rounds
  }
}

TEST(ShadeI8, ModelFileRoundTripIsExactAndSmaller) {
  const std::string dir = (std::filesystem::temp_directory_path() / ("zhskin_i8_" + std::to_string(::getpid()))).string();
  std::filesystem::create_directories(dir);
  for (const PoseModel& m : {sh_model(), lobe_model()}) {
    PoseModel half = m;
    half.storage = CoefficientStorage::f16;
    half.round_coefficients_to_storage();
    const PoseModel q = as_i8(m);
    save_model(dir + "/q.zhmodel", q);
    save_model(dir + "/h.zhmodel", half);
    const PoseModel back = load_model(dir + "/q.zhmodel");
    EXPECT_EQ(back.storage, CoefficientStorage::i8);
    EXPECT_EQ(back.coefficients, q.coefficients);
    EXPECT_EQ(back.coefficient_scales, q.coefficient_scales);
    const double coef_bytes_i8 = double(q.coefficients.size()) + 4.0 * double(q.coefficient_scales.size());
    EXPECT_LT(model_file_bytes(dir + "/q.zhmodel"), model_file_bytes(dir + "/h.zhmodel"));
    EXPECT_NEAR(double(model_file_bytes(dir + "/h.zhmodel") - model_file_bytes(dir + "/q.zhmodel")),
                2.0 * double(q.coefficients.size()) - coef_bytes_i8, 64.0);
    save_model(dir + "/q2.zhmodel", back);  // a second save writes the same bytes
    EXPECT_EQ(read_file(dir + "/q.zhmodel"), read_file(dir + "/q2.zhmodel"));
  }
  std::filesystem::remove_all(dir);
}

// The int8 tables on every ISA: against the double reference of the same (i8) model, they
// differ only by float arithmetic; against the float32 model, by the quantization.
TEST(ShadeI8, Int8TablesMatchTheReferenceOnEveryIsa) {
  const std::vector<Vec3> eyes = {Vec3(0.7, -2.5, 1.4), Vec3(-3, 0.5, 0.2)};
  for (const PoseModel& m : {sh_model(), lobe_model()}) {
    const PoseModel q = as_i8(m);
    const Character& c = m.character;
    for (Isa isa : {Isa::scalar, Isa::avx2, Isa::avx512}) {
      if (!isa_supported(isa)) continue;
      ShadeEngine e8(q, ShadeOptions{.storage = {}, .isa = isa}), e8f32(m, ShadeOptions{CoefficientStorage::i8, isa});
      ASSERT_EQ(e8.storage(), CoefficientStorage::i8);
      ShadeEngine e16(m, ShadeOptions{CoefficientStorage::f16, isa});
      EXPECT_LT(e8.model_bytes_per_frame(), 0.7 * e16.model_bytes_per_frame());
      double own = 0, vs32 = 0;
      for (const test::BrdfCase& cs : test::shading_modes()) {
        for (int view = 0; view < 2; ++view) {
          const Pose pose = sample_clip(c, c.clip("bend"), 0.25 + 0.4 * view);
          const ShLighting L = random_lighting(40 + view);
          const FastShadeFrame frame{.lighting = L, .eye = eyes[view], .brdf = &cs.brdf, .shadows = cs.shadows};
          std::vector<Eigen::Vector3f> a, b;
          e8.shade(pose, {}, frame, a);
          e8f32.shade(pose, {}, frame, b);
          own = std::max(own, relative_error(a, shade_reference(test::shade_input(q, pose, L, eyes[view], cs.brdf, cs.shadows))));
          vs32 = std::max(vs32, relative_error(b, shade_reference(test::shade_input(m, pose, L, eyes[view], cs.brdf, cs.shadows))));
        }
      }
      EXPECT_LT(own, m.target == ModelTarget::sh ? 1e-5 : 1e-4) << isa_name(isa);
      // The quantization itself (at most half a step of 1/127 of each row's largest value): on
      // these synthetic models 0.8 % (SH) and 2.5 % (lobes, decoded nonlinearly) of the shade;
      // on the shipped model it moves eval's held-out errors by 1e-4 (docs/runtime.md).
      EXPECT_LT(vs32, m.target == ModelTarget::sh ? 1.5e-2 : 4e-2) << isa_name(isa);
      EXPECT_GT(vs32, 1e-6) << isa_name(isa);  // it really is a different storage
      std::printf("%s %-7s int8 tables: %.3g against the i8 model's reference, %.3g against the float32 model's\n",
                  m.target == ModelTarget::sh ? "sh   " : "lobes", isa_name(isa), own, vs32);
    }
  }
}

TEST(ShadeI8, BadScalesAreRefused) {
  PoseModel q = as_i8(sh_model());
  q.coefficient_scales[3] = -1.0f;  // a negative scale
  EXPECT_THROW(q.validate(), Error);
  q.coefficient_scales.pop_back();
  EXPECT_THROW(q.validate(), Error);
  PoseModel f = sh_model();
  f.coefficient_scales.assign(3, 1.0f);  // scales without i8 storage
  EXPECT_THROW(f.validate(), Error);
  EXPECT_EQ(parse_coefficient_storage("i8"), CoefficientStorage::i8);
  EXPECT_THROW(parse_coefficient_storage("int4"), Error);
}
