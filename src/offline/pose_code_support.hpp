// Pieces shared by the pose code trainers (pose_code_mlp.cpp, pose_code_kernel.cpp,
// pose_code_fit.cpp): a portable seeded random stream and the input standardisation.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "zhskin/runtime/pose_code.hpp"

namespace zhskin {

// splitmix64: the same stream on every platform, whatever the thread count.
class SplitMix {
 public:
  explicit SplitMix(std::uint64_t seed) : state_(seed * 0xD1B54A32D192ED03ull + 0x5851F42D4C957F2Dull) {}
  std::uint64_t next() {
    std::uint64_t z = (state_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  double uniform() { return double(next() >> 11) * (1.0 / 9007199254740992.0); }
  double normal() {  // Box-Muller
    const double u = std::max(uniform(), 1e-300), v = uniform();
    return std::sqrt(-2.0 * std::log(u)) * std::cos(6.283185307179586 * v);
  }
  template <class T>
  void shuffle(std::vector<T>& v) {  // Fisher-Yates
    for (std::size_t i = v.size(); i > 1; --i) std::swap(v[i - 1], v[next() % i]);
  }

 private:
  std::uint64_t state_;
};

// z = (x - shift) ∘ scale for every row of X.
inline Eigen::MatrixXf standardised(const PoseCode& code, const Eigen::MatrixXf& X) {
  Eigen::MatrixXf Z = X;
  for (Eigen::Index j = 0; j < Z.cols(); ++j) Z.col(j) = (Z.col(j).array() - code.shift[j]) * code.scale[j];
  return Z;
}

// The root mean square of a matrix's entries (1 for an all-zero matrix).
inline float rms(const Eigen::MatrixXf& C) {
  const double ms = double(C.squaredNorm()) / double(std::max<Eigen::Index>(1, C.size()));
  return ms > 0 ? float(std::sqrt(ms)) : 1.0f;
}

}  // namespace zhskin
