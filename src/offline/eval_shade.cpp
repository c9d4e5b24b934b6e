// Shading of an SH visibility vector (METHOD.md §5 steps 2-5, §6) for the evaluation's methods
// whose prediction is 16 coefficients rather than lobes (sh_linear, mean, unshadowed, ...): the
// runtime's one implementation (shade_sh_mesh_reference, shade_reference.hpp) with the method's operator.
#include <array>
#include <cmath>

#include "zhskin/offline/eval.hpp"
#include "zhskin/runtime/shade_reference.hpp"
#include "zhskin/runtime/skinning.hpp"

namespace zhskin {
namespace {

constexpr double kPi = 3.14159265358979323846;

// I/π: the cosine-weighted visibility already holds max(0, s·n), so its front shade is
// (1/π) v^cos · D(Fᵀ) L (about n, no further kernel).
BrdfOperator cosine_weighted_operator() {
  std::array<double, BrdfOperator::kUniqueEntries> u{};
  for (int k = 0; k < BrdfOperator::kUniqueEntries; ++k) {
    const BrdfOperator::Key key = BrdfOperator::unique_key(k);
    u[k] = key.l1 == key.l2 ? 1.0 / kPi : 0.0;
  }
  return BrdfOperator::from_unique(u);
}

// The runtime shading mode of a method's operator: the front operator about its axis, plus
// translucency's unshadowed back term (tabulated by translucency_brdf).
Brdf brdf_of(const ShShadeOp& op) {
  Brdf b = op.translucency ? translucency_brdf(op.tau)
                           : kernel_brdf(op.op, op.cosine_weighted ? BrdfAxis::kNormal : op.axis, "eval");
  b.op = op.cosine_weighted ? cosine_weighted_operator() : op.op;
  return b;
}

}  // namespace

std::vector<Eigen::Vector3f> shade_sh_mesh(const SkinnedMesh& mesh, const float* vis, const ShLighting& lighting,
                                           const Vec3& eye, const ShShadeOp& op) {
  return shade_sh_mesh_reference(mesh, std::span<const float>(vis, mesh.count * kShCoeffs), lighting, eye,
                                 brdf_of(op));
}

}  // namespace zhskin
