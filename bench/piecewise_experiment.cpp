// Experiment for issue 9 (docs/generalisation.md, "Piecewise-linear over pose clusters"):
// does a piecewise-linear pose model, one linear model per cluster of training poses (as
// Kirk and Arikan 2007 do for ambient occlusion), predict held-out poses better than the
// one global model? Not part of the runtime: it measures, with the library's own fit and
// measures, what such a model would gain before anyone pays for it in the runtime.
//
//   zhskin_piecewise_experiment BAKE SPLIT K [FEATURES]
//
// Training frames are clustered by k-means (farthest-point start, deterministic) on their
// standardised pose features; each cluster gets its own model (zhskin fit's defaults, its
// ridge weight by CV inside the cluster; every piece regresses the same per-frame lobe fits,
// so their lobes agree in order and sign and can be blended). A held-out frame is predicted by (hard) the model
// of the nearest cluster centre, and (soft) the lobe parameters of every cluster's model
// blended with weights exp(-d²/2σ²), σ the median distance of training frames to their centre:
// the blend is what a runtime would evaluate (K syntheses per frame). Prints the share of
// pose-dependent variance left (METHOD.md §7) for the global model and both variants.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>
#include <string>
#include <vector>

#include "experiment_support.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/offline/holdout.hpp"
#include "zhskin/offline/lobe_fit.hpp"
#include "zhskin/offline/measures.hpp"
#include "zhskin/runtime/pose_features.hpp"

using namespace zhskin;

using experiment::Piece;
using experiment::fit_piece;
using experiment::predict;

int main(int argc, char** argv) try {
  if (argc < 4) {
    std::fprintf(stderr, "usage: %s BAKE SPLIT K [axis-angle|quaternion|matrix|geometric]\n", argv[0]);
    return 2;
  }
  Bake bake = load_bake(argv[1]);
  const std::string split = argv[2];
  const int K = std::stoi(argv[3]);
  if (argc > 4) encode_bake_features(bake, parse_feature_encoding(argv[4]));
  FitSettings s;
  s.holdout = split;
  const Holdout split_frames = make_holdout(bake, split);
  const auto& train = split_frames.training;
  const auto& held = split_frames.heldout;
  const LobeFits lobes = fit_lobes(bake, s.lobes, s.encoding, s.lobe_ridge, false);
  const std::size_t nv = bake.vertex_count(), fw = bake.feature_spec.size() - 1;  // without the constant
  const int d = lobes.d;
  std::vector<std::uint32_t> all(bake.frame_count());
  std::iota(all.begin(), all.end(), 0u);
  const std::vector<float> lobe_ref = lobe_params_to_sh(lobes.params, nv, s.lobes, s.encoding, all);
  std::vector<std::uint32_t> index(held.size());
  std::iota(index.begin(), index.end(), 0u);
  auto share_of = [&](const std::vector<float>& params) {
    return variance_share(lobe_params_to_sh(params, nv, s.lobes, s.encoding, index), lobe_ref, nv, held, train);
  };
  const Piece global = fit_piece(bake, lobes, train, s.cv_folds);
  std::vector<float> global_params(held.size() * nv * d);
  for (std::size_t i = 0; i < held.size(); ++i) {
    const Eigen::RowVectorXd y = predict(global, bake.frame_features(held[i]));
    for (std::size_t q = 0; q < nv * d; ++q) global_params[i * nv * d + q] = float(y(q));
  }
  const double share_global = share_of(global_params);

  // Standardised features of every frame (by the training frames' mean and deviation).
  std::vector<double> mean(fw, 0), sd(fw, 0);
  for (auto f : train)
    for (std::size_t j = 0; j < fw; ++j) mean[j] += bake.frame_features(f)[j] / train.size();
  for (auto f : train)
    for (std::size_t j = 0; j < fw; ++j) sd[j] += std::pow(bake.frame_features(f)[j] - mean[j], 2) / train.size();
  for (auto& x : sd) x = x > 1e-18 ? std::sqrt(x) : 1.0;
  auto z = [&](std::uint32_t f, std::size_t j) { return (bake.frame_features(f)[j] - mean[j]) / sd[j]; };
  std::vector<std::vector<double>> centre;
  auto dist2 = [&](std::uint32_t f, const std::vector<double>& c) {
    double e = 0;
    for (std::size_t j = 0; j < fw; ++j) e += std::pow(z(f, j) - c[j], 2);
    return e;
  };
  auto as_centre = [&](std::uint32_t f) {
    std::vector<double> c(fw);
    for (std::size_t j = 0; j < fw; ++j) c[j] = z(f, j);
    return c;
  };
  // Farthest-point start, then Lloyd iterations.
  centre.push_back(as_centre(train[0]));
  while (int(centre.size()) < K) {
    std::uint32_t far = train[0];
    double best = -1;
    for (auto f : train) {
      double m = std::numeric_limits<double>::max();
      for (const auto& c : centre) m = std::min(m, dist2(f, c));
      if (m > best) best = m, far = f;
    }
    centre.push_back(as_centre(far));
  }
  auto nearest = [&](std::uint32_t f) {
    int k = 0;
    for (int c = 1; c < K; ++c)
      if (dist2(f, centre[c]) < dist2(f, centre[k])) k = c;
    return k;
  };
  std::vector<std::vector<std::uint32_t>> members(K);
  for (int it = 0; it < 50; ++it) {
    for (auto& m : members) m.clear();
    for (auto f : train) members[nearest(f)].push_back(f);
    bool moved = false;
    for (int c = 0; c < K; ++c) {
      if (members[c].empty()) continue;
      std::vector<double> m(fw, 0);
      for (auto f : members[c])
        for (std::size_t j = 0; j < fw; ++j) m[j] += z(f, j) / members[c].size();
      if (m != centre[c]) moved = true;
      centre[c] = m;
    }
    if (!moved) break;
  }
  std::vector<double> d_train;
  for (auto f : train) d_train.push_back(std::sqrt(dist2(f, centre[nearest(f)])));
  std::nth_element(d_train.begin(), d_train.begin() + d_train.size() / 2, d_train.end());
  const double sigma = std::max(1e-6, d_train[d_train.size() / 2]);

  std::vector<Piece> pieces;
  std::printf("clusters of the %zu training frames:", train.size());
  for (int c = 0; c < K; ++c) {
    std::printf(" %zu", members[c].size());
    pieces.push_back(fit_piece(bake, lobes, members[c], s.cv_folds));
  }
  std::printf(" (sigma %.3g)\n", sigma);

  std::vector<float> hard(held.size() * nv * d), soft(held.size() * nv * d, 0.0f);
  for (std::size_t i = 0; i < held.size(); ++i) {
    const std::uint32_t f = held[i];
    std::vector<double> w(K);
    double wsum = 0;
    for (int c = 0; c < K; ++c) wsum += w[c] = std::exp(-dist2(f, centre[c]) / (2 * sigma * sigma));
    const int k = nearest(f);
    for (int c = 0; c < K; ++c) {
      const Eigen::RowVectorXd y = predict(pieces[c], bake.frame_features(f));
      const double wc = wsum > 0 ? w[c] / wsum : (c == k ? 1.0 : 0.0);
      for (std::size_t q = 0; q < nv * d; ++q) {
        soft[i * nv * d + q] += float(wc * y(q));
        if (c == k) hard[i * nv * d + q] = float(y(q));
      }
    }
  }
  const double share_hard = share_of(hard), share_soft = share_of(soft);
  std::printf("%s %s K=%d %s: share (lobes) global %.3f, piecewise nearest %.3f, piecewise blended %.3f\n", argv[1],
              split.c_str(), K, feature_encoding_name(bake.feature_spec.encoding), share_global, share_hard,
              share_soft);
  return 0;
} catch (const std::exception& e) {
  std::fprintf(stderr, "error: %s\n", e.what());
  return 1;
}
