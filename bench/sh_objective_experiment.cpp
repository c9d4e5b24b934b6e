// Experiment for issue 9 (docs/generalisation.md): the SH-space refinement of zhskin fit
// --refine-sh (fit.hpp: refine_sh, sh_map_gain), for several ridge scales in one run on one
// set of lobe fits, so the scales can be compared without refitting everything.
//
//   zhskin_sh_objective_experiment BAKE SPLIT [FEATURES] [ITERATIONS] [LAMBDA_SCALE...]
//
// Prints the held-out share of pose-dependent variance (METHOD.md §7) against the per-frame
// lobe fits and against the baked SH, for the parameter-space ridge and after refinement
// for each λ scale (λ_sh = scale × λ_ridge × mean ||Jp||² / d).
#include <tbb/parallel_for.h>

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
#include "zhskin/offline/fit.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/offline/holdout.hpp"
#include "zhskin/offline/lobe_fit.hpp"
#include "zhskin/offline/measures.hpp"
#include "zhskin/runtime/pose_features.hpp"

using namespace zhskin;

int main(int argc, char** argv) try {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s BAKE SPLIT [FEATURES] [ITERATIONS] [LAMBDA_SCALE...]\n", argv[0]);
    return 2;
  }
  Bake bake = load_bake(argv[1]);
  const std::string split = argv[2];
  if (argc > 3 && std::string(argv[3]) != "-") encode_bake_features(bake, parse_feature_encoding(argv[3]));
  const int iterations = argc > 4 ? std::stoi(argv[4]) : 5;
  std::vector<double> scales;
  for (int i = 5; i < argc; ++i) scales.push_back(std::stod(argv[i]));
  if (scales.empty()) scales = {1.0};

  FitSettings s;
  const Holdout h = make_holdout(bake, split);
  const LobeFits lobes = fit_lobes(bake, s.lobes, s.encoding, s.lobe_ridge, false);
  const std::size_t nv = bake.vertex_count();
  const int d = lobes.d;
  const experiment::Piece ridge = experiment::fit_piece(bake, lobes, h.training, s.cv_folds);

  std::vector<std::uint32_t> all(bake.frame_count()), index(h.heldout.size());
  std::iota(all.begin(), all.end(), 0u);
  std::iota(index.begin(), index.end(), 0u);
  const std::vector<float> lobe_ref = lobe_params_to_sh(lobes.params, nv, s.lobes, s.encoding, all);
  auto report = [&](const char* what, const Eigen::MatrixXd& X) {
    experiment::Piece piece = ridge;
    piece.X = X;
    std::vector<float> params(h.heldout.size() * nv * d);
    for (std::size_t i = 0; i < h.heldout.size(); ++i) {
      const Eigen::RowVectorXd y = experiment::predict(piece, bake.frame_features(h.heldout[i]));
      for (std::size_t k = 0; k < nv * std::size_t(d); ++k) params[i * nv * d + k] = float(y(k));
    }
    const std::vector<float> sh = lobe_params_to_sh(params, nv, s.lobes, s.encoding, index);
    std::printf("%s %s %s: share (lobes) %.3f, share (total) %.3f\n", argv[1], split.c_str(), what,
                variance_share(sh, lobe_ref, nv, h.heldout, h.training),
                variance_share(sh, bake.visibility, nv, h.heldout, h.training));
    std::fflush(stdout);
  };
  report("parameter-space ridge", ridge.X);

  const double gain = sh_map_gain(lobes, nv, h.training);  // λ_sh as zhskin fit --refine-sh
  for (double scale : scales) {
    const double lambda = scale * ridge.lambda * gain;
    Eigen::MatrixXd X = ridge.X;
    tbb::parallel_for(std::size_t(0), nv, [&](std::size_t p) {
      Eigen::MatrixXd V(h.training.size(), kShCoeffs);
      for (std::size_t r = 0; r < h.training.size(); ++r)
        for (int i = 0; i < kShCoeffs; ++i) V(r, i) = bake.vis(h.training[r], p)[i];
      Eigen::MatrixXd Xp = X.middleCols(p * d, d);
      refine_sh(ridge.A, V, s.lobes, s.encoding, lambda, iterations, Xp);
      X.middleCols(p * d, d) = Xp;
    });
    char what[96];
    std::snprintf(what, sizeof what, "SH-space refinement, %d iterations, lambda scale %g", iterations, scale);
    report(what, X);
  }
  return 0;
} catch (const std::exception& e) {
  std::fprintf(stderr, "error: %s\n", e.what());
  return 1;
}
