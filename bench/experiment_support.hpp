// Shared by issue 9's experiments (piecewise_experiment.cpp, sh_objective_experiment.cpp):
// one ridge model of the per-frame lobe parameters on a set of frames, as zhskin fit's
// global model is (weight by CV, features clamped into those frames' range).
#pragma once

#include <algorithm>
#include <cstdint>
#include <limits>
#include <vector>

#include "zhskin/offline/bake.hpp"
#include "zhskin/offline/lobe_fit.hpp"
#include "zhskin/offline/ridge.hpp"

namespace zhskin::experiment {

struct Piece {
  Eigen::MatrixXd A;           // its frames × features (the constant last)
  Eigen::MatrixXd X;           // features × (vertices · d)
  double lambda = 0;           // the CV ridge weight (absolute)
  std::vector<double> lo, hi;  // feature range of its frames
};

inline Piece fit_piece(const Bake& bake, const LobeFits& lobes, const std::vector<std::uint32_t>& frames, int folds) {
  const std::size_t fw = bake.feature_spec.size(), q = bake.vertex_count() * std::size_t(lobes.d);
  Piece p;
  p.A.resize(frames.size(), fw);
  Eigen::MatrixXd B(frames.size(), q);
  p.lo.assign(fw, std::numeric_limits<double>::max());
  p.hi.assign(fw, std::numeric_limits<double>::lowest());
  for (std::size_t r = 0; r < frames.size(); ++r) {
    for (std::size_t j = 0; j < fw; ++j) {
      p.A(r, j) = bake.frame_features(frames[r])[j];
      p.lo[j] = std::min(p.lo[j], p.A(r, j));
      p.hi[j] = std::max(p.hi[j], p.A(r, j));
    }
    for (std::size_t k = 0; k < q; ++k) B(r, k) = lobes.params[std::size_t(frames[r]) * q + k];
  }
  const RidgeSolution sol = ridge_cv(p.A, B, std::min<int>(folds, int(frames.size()) / 2));
  p.X = sol.X;
  p.lambda = sol.lambda;
  return p;
}

// Lobe parameters of every vertex (vertices · d) for one frame's features, clamped.
inline Eigen::RowVectorXd predict(const Piece& p, const double* features) {
  Eigen::RowVectorXd f(p.X.rows());
  for (Eigen::Index j = 0; j < f.size(); ++j) f(j) = std::clamp(features[j], p.lo[j], p.hi[j]);
  return f * p.X;
}

}  // namespace zhskin::experiment
