// Fit: per-frame ZH lobes over a bake, then the ridge-regularised linear pose model
// (METHOD.md §3, §4).
#include "zhskin/offline/fit.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/offline/holdout.hpp"
#include "zhskin/offline/lobe_fit.hpp"
#include "zhskin/offline/ridge.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <set>

#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/progress.hpp"
#include "zhskin/runtime/pose_features.hpp"

namespace zhskin {
namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

namespace {

// Feature columns of the joints in J, per the spec's encoding; the constant last.
std::vector<std::uint16_t> feature_columns(const PoseFeatureSpec& spec, const std::set<int>& joints) {
  std::vector<std::uint16_t> cols;
  const int w = feature_width(spec.encoding);
  for (std::size_t k = 0; k < spec.joints.size(); ++k)
    if (joints.count(spec.joints[k]))
      for (int c = 0; c < w; ++c) cols.push_back(static_cast<std::uint16_t>(k * w + c));
  cols.push_back(static_cast<std::uint16_t>(spec.size() - 1));
  return cols;
}

// J_p for the chain rule: the vertex's weighted joints and their ancestors, plus the
// children of those joints.
std::set<int> chain_joints(const Character& c, std::size_t p) {
  std::set<int> J;
  for (std::uint32_t k = c.weights.offsets[p]; k < c.weights.offsets[p + 1]; ++k)
    for (int j = c.bones[c.weights.bones[k]].joint; j >= 0; j = c.joints[j].parent) J.insert(j);
  std::set<int> with_children = J;
  for (std::size_t j = 0; j < c.joints.size(); ++j)
    if (c.joints[j].parent >= 0 && J.count(c.joints[j].parent)) with_children.insert(int(j));
  return with_children;
}


// Feature columns J_p of vertex p under a fixed rule (global or chain), the constant last.
std::vector<std::uint16_t> fixed_columns(const Bake& bake, JointSubsets rule, std::size_t p) {
  if (rule == JointSubsets::chain) return feature_columns(bake.feature_spec, chain_joints(bake.character, p));
  std::vector<std::uint16_t> cols(bake.feature_spec.size());
  std::iota(cols.begin(), cols.end(), std::uint16_t(0));
  return cols;
}

// The targets of every frame and vertex, frames × vertices × d floats: the per-frame lobe
// fits' parameters, or the baked SH (d = 16).
struct Targets {
  const float* data = nullptr;
  int d = 0;
  float at(std::size_t frame, std::size_t nv, std::size_t p, int k) const { return data[(frame * nv + p) * d + k]; }
};

// Training targets of vertex p at the training frames (rows × d).
Eigen::MatrixXd vertex_targets(const Targets& t, std::size_t nv, std::size_t p, const std::vector<std::uint32_t>& train) {
  Eigen::MatrixXd B(train.size(), t.d);
  for (std::size_t r = 0; r < train.size(); ++r)
    for (int k = 0; k < t.d; ++k) B(r, k) = t.at(train[r], nv, p, k);
  return B;
}

// One ridge weight per group of vertices sharing a feature set (the global model: one).
void fit_per_group(const Bake& bake, const FitSettings& s, const Targets& lobes, const std::vector<std::uint32_t>& train,
                   std::vector<std::vector<std::uint16_t>>& columns_of, std::vector<Eigen::MatrixXd>& X_of,
                   std::vector<double>& lambdas) {
  const std::size_t nv = bake.vertex_count();
  const int d = lobes.d;
  std::map<std::vector<std::uint16_t>, std::vector<std::uint32_t>> groups;
  for (std::size_t p = 0; p < nv; ++p) {
    columns_of[p] = fixed_columns(bake, s.subsets, p);
    groups[columns_of[p]].push_back(static_cast<std::uint32_t>(p));
  }
  std::vector<std::pair<const std::vector<std::uint16_t>*, const std::vector<std::uint32_t>*>> group_list;
  for (const auto& [cols, verts] : groups) group_list.push_back({&cols, &verts});
  lambdas.assign(group_list.size(), 0.0);
  tbb::parallel_for(std::size_t(0), group_list.size(), [&](std::size_t g) {
    const auto& cols = *group_list[g].first;
    const auto& verts = *group_list[g].second;
    Eigen::MatrixXd A(train.size(), cols.size()), B(train.size(), verts.size() * d);
    for (std::size_t r = 0; r < train.size(); ++r) {
      const double* f = bake.frame_features(train[r]);
      for (std::size_t c = 0; c < cols.size(); ++c) A(r, c) = f[cols[c]];
      for (std::size_t q = 0; q < verts.size(); ++q)
        for (int k = 0; k < d; ++k) B(r, q * d + k) = lobes.at(train[r], nv, verts[q], k);
    }
    const RidgeSolution sol = ridge_cv(A, B, s.cv_folds);
    lambdas[g] = sol.lambda_relative;
    for (std::size_t q = 0; q < verts.size(); ++q) X_of[verts[q]] = sol.X.middleCols(q * d, d);
  });
}

// Per vertex: the ridge weight by CV on that vertex's targets, and for select the feature
// set by forward selection over joint groups (fit_select.cpp).
void fit_per_vertex(const Bake& bake, const FitSettings& s, const Targets& lobes, const std::vector<std::uint32_t>& train,
                    std::vector<std::vector<std::uint16_t>>& columns_of, std::vector<Eigen::MatrixXd>& X_of,
                    std::vector<double>& lambdas) {
  const std::size_t nv = bake.vertex_count(), nfeat = bake.feature_spec.size();
  Eigen::MatrixXd A(train.size(), nfeat);
  for (std::size_t r = 0; r < train.size(); ++r)
    for (std::size_t c = 0; c < nfeat; ++c) A(r, c) = bake.frame_features(train[r])[c];
  const RidgeCv cv(A, s.cv_folds);
  const int w = feature_width(bake.feature_spec.encoding);
  std::vector<std::vector<int>> groups(bake.feature_spec.joints.size());
  for (std::size_t j = 0; j < groups.size(); ++j)
    for (int c = 0; c < w; ++c) groups[j].push_back(int(j) * w + c);
  lambdas.assign(nv, 0.0);
  std::vector<std::vector<int>> cols_of(nv);
  std::vector<std::vector<double>> cv_of(nv);  // CV error of the final set per grid weight
  Progress bar("fit model", nv, s.progress);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nv, 8), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t p = r.begin(); p != r.end(); ++p) {
      const RidgeCv::Target t = cv.target(vertex_targets(lobes, nv, p, train));
      std::vector<int> cols;
      if (s.subsets == JointSubsets::select) {
        cols = forward_select(cv, t, groups, s.max_joints, s.min_gain).columns;
      } else {
        const std::vector<std::uint16_t> fixed = fixed_columns(bake, s.subsets, p);
        cols.assign(fixed.begin(), fixed.end() - 1);  // without the constant
      }
      cv_of[p] = cv.cv_errors(t, cols);
      cols_of[p] = std::move(cols);
    }
    bar.advance(r.size());
  });
  bar.finish();
  // The weight: each vertex's own CV best, or one weight for all, by the pooled CV error.
  std::vector<double> pooled(cv.grid().size(), 0.0);
  for (const auto& e : cv_of)
    for (std::size_t g = 0; g < e.size(); ++g) pooled[g] += e[g];
  const double shared = cv.grid()[std::min_element(pooled.begin(), pooled.end()) - pooled.begin()];
  tbb::parallel_for(std::size_t(0), nv, [&](std::size_t p) {
    const auto& e = cv_of[p];
    const double lambda = s.ridge_per_vertex ? cv.grid()[std::min_element(e.begin(), e.end()) - e.begin()] : shared;
    X_of[p] = cv.solve(cv.target(vertex_targets(lobes, nv, p, train)), cols_of[p], lambda);
    lambdas[p] = lambda;
    columns_of[p].assign(cols_of[p].begin(), cols_of[p].end());
    columns_of[p].push_back(static_cast<std::uint16_t>(nfeat - 1));
  });
}

// SH-space refinement of every vertex (fit_refine.cpp), from its ridge solution. The SH
// ridge weight is lambda_relative (the median CV weight, relative to the vertex's centred
// feature trace) converted by the SH map's mean squared gain and scaled by
// sh_refine_lambda_scale.
void refine_model_sh(const Bake& bake, const FitSettings& s, const LobeFits& fits,
                     const std::vector<std::uint32_t>& train, const std::vector<std::vector<std::uint16_t>>& columns_of,
                     double lambda_relative, std::vector<Eigen::MatrixXd>& X_of) {
  const std::size_t nv = bake.vertex_count();
  const double gain = sh_map_gain(fits, nv, train);
  Progress bar("refine in SH space", nv, s.progress);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nv, 4), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t p = r.begin(); p != r.end(); ++p) {
      const auto& cols = columns_of[p];
      Eigen::MatrixXd A(train.size(), cols.size()), V(train.size(), kShCoeffs);
      for (std::size_t f = 0; f < train.size(); ++f) {
        for (std::size_t c = 0; c < cols.size(); ++c) A(f, c) = bake.frame_features(train[f])[cols[c]];
        for (int i = 0; i < kShCoeffs; ++i) V(f, i) = bake.vis(train[f], p)[i];
      }
      const Eigen::Index m = A.cols() - 1;  // without the constant
      double trace = 0;
      if (m > 0) trace = (A.leftCols(m).rowwise() - A.leftCols(m).colwise().mean()).squaredNorm() / double(m);
      const double lambda = s.sh_refine_lambda_scale * lambda_relative * trace * gain;
      refine_sh(A, V, fits.lobes, fits.encoding, lambda, s.sh_refine_iterations, X_of[p]);
      bar.advance();
    }
  });
  bar.finish();
}

}  // namespace

namespace {

// The paper's linear model over the bake's own features: ridge in parameter space per group
// of vertices sharing a feature set, or per vertex (select), then the SH-space refinement.
PoseModel fit_linear_model(const Bake& bake, const FitSettings& s, FitReport& rep) {
  const auto t1 = std::chrono::steady_clock::now();
  const std::size_t nv = bake.vertex_count();
  const auto& train = rep.trained;
  PoseModel model;
  model.character = bake.character;
  model.feature_spec = bake.feature_spec;
  model.target = s.target;
  Targets targets;
  if (s.target == ModelTarget::sh) {
    model.lobes = 0;
    targets = {bake.visibility.data(), kShCoeffs};
  } else {
    rep.lobes = fit_lobes(bake, s.lobes, s.encoding, s.lobe_ridge, s.progress);
    rep.lobe_seconds = rep.lobes.seconds;
    model.lobes = s.lobes;
    model.encoding = s.encoding;
    targets = {rep.lobes.params.data(), rep.lobes.d};
  }
  const int d = targets.d;
  model.params_per_vertex = d;
  model.joint_subsets = joint_subsets_name(s.subsets);

  std::vector<std::vector<std::uint16_t>> columns_of(nv);  // J_p, the constant last
  std::vector<Eigen::MatrixXd> X_of(nv);                    // |J_p| × d
  std::vector<double> lambdas;
  if (s.subsets == JointSubsets::select || s.ridge_per_vertex) {  // (select: always per vertex sets)
    fit_per_vertex(bake, s, targets, train, columns_of, X_of, lambdas);
  } else {
    fit_per_group(bake, s, targets, train, columns_of, X_of, lambdas);
  }
  std::vector<double> sorted = lambdas;
  std::sort(sorted.begin(), sorted.end());
  rep.ridge_relative = sorted[sorted.size() / 2];
  model.ridge = rep.ridge_relative;
  if (s.sh_refine_iterations > 0 && s.target == ModelTarget::lobes)
    refine_model_sh(bake, s, rep.lobes, train, columns_of, rep.ridge_relative, X_of);
  model.feature_offsets.assign(nv + 1, 0);
  for (std::size_t p = 0; p < nv; ++p) model.feature_offsets[p + 1] = model.feature_offsets[p] + columns_of[p].size();
  model.feature_index.resize(model.feature_offsets[nv]);
  model.coefficients.resize(std::size_t(model.feature_offsets[nv]) * d);
  for (std::size_t p = 0; p < nv; ++p) {
    const std::uint32_t base = model.feature_offsets[p];
    for (std::size_t c = 0; c < columns_of[p].size(); ++c) {
      model.feature_index[base + c] = columns_of[p][c];
      for (int k = 0; k < d; ++k) model.coefficients[(std::size_t(base) + c) * d + k] = float(X_of[p](c, k));
    }
  }
  if (s.clamp_features) {  // the training poses' feature range (the constant: [1, 1])
    model.feature_lo.assign(bake.feature_spec.size(), std::numeric_limits<float>::max());
    model.feature_hi.assign(bake.feature_spec.size(), std::numeric_limits<float>::lowest());
    for (std::uint32_t f : train)
      for (std::size_t j = 0; j < bake.feature_spec.size(); ++j) {
        const float v = float(bake.frame_features(f)[j]);
        model.feature_lo[j] = std::min(model.feature_lo[j], v);
        model.feature_hi[j] = std::max(model.feature_hi[j], v);
      }
  }
  rep.mean_features_per_vertex = double(model.feature_offsets[nv]) / double(nv);
  rep.model_seconds = seconds_since(t1);
  return model;
}

// A character without moving joints: its visibility is the same in every pose, so the model
// is the baked SH itself (the mean over the frames: one frame per clip), a constant.
PoseModel constant_model(const Bake& bake, FitReport& rep) {
  const std::size_t nv = bake.vertex_count(), nf = bake.frame_count();
  PoseModel model;
  model.character = bake.character;
  model.feature_spec = bake.feature_spec;  // the constant alone
  model.target = ModelTarget::sh;
  model.lobes = 0;
  model.params_per_vertex = kShCoeffs;
  model.feature_offsets.resize(nv + 1);
  for (std::size_t p = 0; p <= nv; ++p) model.feature_offsets[p] = std::uint32_t(p);
  model.feature_index.assign(nv, 0);
  model.coefficients.assign(nv * kShCoeffs, 0.0f);
  for (std::size_t f = 0; f < nf; ++f)
    for (std::size_t i = 0; i < nv * kShCoeffs; ++i) model.coefficients[i] += bake.visibility[f * nv * kShCoeffs + i] / float(nf);
  model.joint_subsets = "constant";
  rep.holdout = Holdout{HoldoutSpec::parse("none"), {}, {}, {}};
  for (std::uint32_t f = 0; f < nf; ++f) rep.holdout.training.push_back(f), rep.holdout.clip_training.push_back(f);
  rep.trained = rep.holdout.training;
  rep.mean_features_per_vertex = 1;
  rep.warning = "static character (no moving joints): the model is its baked visibility, the same in every pose; "
                "no frames are held out";
  return model;
}

}  // namespace

PoseModel fit_model(const Bake& bake, const FitSettings& s, FitReport* report) {
  if (s.model == ModelKind::linear && s.features && *s.features != bake.feature_spec.encoding) {
    Bake encoded = bake;
    encode_bake_features(encoded, *s.features);
    return fit_model(encoded, s, report);
  }
  const auto t0 = std::chrono::steady_clock::now();
  FitReport local;
  FitReport& rep = report ? *report : local;
  PoseModel model;
  if (bake.feature_spec.joints.empty()) {
    model = constant_model(bake, rep);
  } else {
    rep.holdout = make_holdout(bake, s.holdout);
    rep.trained = s.synthetic_poses ? rep.holdout.training : rep.holdout.clip_training;
    if (rep.trained.size() < 2) throw Error("fit: fewer than 2 training frames");
    model = s.model == ModelKind::pose_code ? fit_pose_code_model(bake, s, rep) : fit_linear_model(bake, s, rep);
  }
  model.storage = s.storage;
  model.round_coefficients_to_storage();
  model.holdout = rep.holdout.spec.str();
  model.heldout_frames = rep.holdout.heldout;
  model.training_frames = rep.trained;
  model.fit_seconds = seconds_since(t0);
  model.validate("fit");
  return model;
}

}  // namespace zhskin
