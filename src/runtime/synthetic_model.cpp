// Synthetic pose models (synthetic_model.hpp).
#include "zhskin/runtime/synthetic_model.hpp"

#include <cmath>
#include <random>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/shade_reference.hpp"
#include "zhskin/runtime/pose_features.hpp"

namespace zhskin {
namespace {

// An MLP pose code (pose_code.hpp): inputs -> hidden (tanh) -> K, weights ~ N(0, 1/fan-in).
PoseCode random_code(int inputs, int hidden, int outputs, std::mt19937& rng) {
  PoseCode g;
  g.kind = PoseCode::Kind::mlp;
  g.inputs = inputs;
  g.outputs = outputs;
  g.shift.assign(inputs, 0.0f);
  g.scale.assign(inputs, 1.0f);
  g.out_scale.assign(outputs, 1.0f);
  std::normal_distribution<double> N(0, 1);
  for (auto [in, out] : {std::pair{inputs, hidden}, std::pair{hidden, outputs}}) {
    PoseCode::Layer L;
    L.in = in, L.out = out;
    for (int k = 0; k < in * out; ++k) L.weights.push_back(float(N(rng) / std::sqrt(double(in))));
    for (int k = 0; k < out; ++k) L.bias.push_back(float(0.1 * N(rng)));
    g.layers.push_back(std::move(L));
  }
  return g;
}

// A vertex's constant row: the unoccluded hemisphere, perturbed (SH), or as lobes (a main lobe
// near +z carrying the hemisphere's zonal coefficients, the others small).
void constant_row(const SyntheticModelOptions& o, std::mt19937& rng, float* row) {
  std::uniform_real_distribution<double> U(-1, 1);
  const ZhLobe h = unoccluded_hemisphere_lobe();
  if (o.target == ModelTarget::sh) {
    const ShVector v = unoccluded_hemisphere_sh();
    for (int i = 0; i < kShCoeffs; ++i) row[i] = float(v(i) * (0.7 + 0.2 * U(rng)) + 0.15 * U(rng));
    return;
  }
  std::vector<ZhLobe> lobes(o.lobes);
  for (int x = 0; x < o.lobes; ++x) {
    lobes[x].axis = Vec3(0.4 * U(rng), 0.4 * U(rng), 1.0).normalized();
    lobes[x].g = x == 0 ? Eigen::Vector4d(h.g * (0.8 + 0.1 * U(rng)))
                        : Eigen::Vector4d(0.0, 0.2 * U(rng), 0.1 * U(rng), 0.1 * U(rng));
  }
  std::vector<double> p(zh_param_count(o.lobes, o.encoding));
  zh_encode(lobes, p, o.encoding);
  for (std::size_t q = 0; q < p.size(); ++q) row[q] = float(p[q]);
}

}  // namespace

PoseModel synthetic_model(const Character& c, const SyntheticModelOptions& o) {
  if (o.target == ModelTarget::lobes && (o.lobes < 1 || o.lobes > kZhMaxLobes))
    fail("synthetic model: lobe count " + std::to_string(o.lobes) + " is not 1..3");
  if (o.code_outputs < 0) fail("synthetic model: negative pose code size");
  PoseModel m;
  m.character = c;
  m.feature_spec = {moving_joints(c), o.features};
  m.target = o.target;
  m.lobes = o.target == ModelTarget::sh ? 0 : o.lobes;
  m.encoding = o.encoding;
  m.params_per_vertex = o.target == ModelTarget::sh ? kShCoeffs : zh_param_count(o.lobes, o.encoding);
  m.joint_subsets = "global";
  std::mt19937 rng(o.seed);
  if (o.code_outputs > 0) m.code = random_code(int(m.feature_count()) - 1, o.code_hidden, o.code_outputs, rng);
  const std::size_t nv = m.vertex_count(), nu = m.input_count(), d = std::size_t(m.params_per_vertex);
  std::uniform_real_distribution<double> U(-1, 1);
  m.coefficients.resize(nv * nu * d);
  for (std::size_t p = 0; p < nv; ++p) {
    m.feature_offsets.push_back(std::uint32_t(p * nu));
    for (std::size_t j = 0; j < nu; ++j) {
      m.feature_index.push_back(std::uint16_t(j));
      float* row = &m.coefficients[(p * nu + j) * d];
      if (j + 1 == nu) constant_row(o, rng, row);  // the constant input is last (x and [g; 1] alike)
      else
        for (std::size_t q = 0; q < d; ++q) row[q] = float(o.slope * U(rng));
    }
  }
  m.feature_offsets.push_back(std::uint32_t(nv * nu));
  m.validate("synthetic model");
  return m;
}

}  // namespace zhskin
