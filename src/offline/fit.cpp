// Fit: per-frame ZH lobes over a bake, then the ridge-regularised linear pose model
// (METHOD.md §3, §4).
#include "zhskin/offline/fit.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/offline/holdout.hpp"
#include "zhskin/offline/lobe_fit.hpp"
#include "zhskin/offline/measures.hpp"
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

JointSubsets parse_joint_subsets(const std::string& name) {
  if (name == "global") return JointSubsets::global;
  if (name == "chain") return JointSubsets::chain;
  if (name == "select") return JointSubsets::select;
  throw Error("unknown joint subset rule '" + name + "' (expected global, chain or select)");
}

const char* joint_subsets_name(JointSubsets s) {
  switch (s) {
    case JointSubsets::global: return "global";
    case JointSubsets::chain: return "chain";
    case JointSubsets::select: return "select";
  }
  return "?";
}

LobeFits fit_lobes(const Bake& bake, int lobes, ZhAxisEncoding encoding, double lobe_ridge, bool progress) {
  const auto t0 = std::chrono::steady_clock::now();
  LobeFits out;
  out.lobes = lobes;
  out.encoding = encoding;
  out.d = zh_param_count(lobes, encoding);
  const std::size_t nf = bake.frame_count(), nv = bake.vertex_count();
  out.params.assign(nf * nv * out.d, 0.0f);
  out.residual.assign(nf * nv, 0.0f);
  ZhFitOptions options;
  options.ridge = lobe_ridge;
  options.sign = encoding == ZhAxisEncoding::kUnitXYZ ? ZhSignRule::kKeepWarm : ZhSignRule::kCanonical;
  Progress bar("fit lobes", nv, progress);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nv, 16), [&](const tbb::blocked_range<std::size_t>& r) {
    std::vector<double> enc(out.d);
    for (std::size_t p = r.begin(); p != r.end(); ++p) {
      ZhLobes prev;
      std::uint32_t prev_animation = UINT32_MAX;
      for (std::size_t f = 0; f < nf; ++f) {  // clip frames grouped by animation, in index order
        const float* vf = bake.vis(f, p);
        ShVector v;
        for (int i = 0; i < kShCoeffs; ++i) v(i) = vf[i];
        const BakeFrame& fr = bake.frames[f];
        if (!fr.is_clip()) {  // an augmented or hold-out pose: warm from its first source's fit
          const std::uint32_t src = fr.source[0] < f ? fr.source[0] : 0;
          for (int k = 0; k < out.d; ++k) enc[k] = out.params[(std::size_t(src) * nv + p) * out.d + k];
          const ZhLobes start = zh_decode(std::span<const double>(enc.data(), out.d), lobes, encoding);
          const ZhFit fit = zh_fit_warm(v, start.span(), options);
          zh_encode(fit.lobes.span(), enc, encoding);
          for (int k = 0; k < out.d; ++k) out.params[(f * nv + p) * out.d + k] = float(enc[k]);
          out.residual[f * nv + p] = float(fit.residual);
          prev_animation = UINT32_MAX;
          continue;
        }
        const bool cold = fr.animation != prev_animation;
        const ZhFit fit = cold ? zh_fit(v, lobes, options) : zh_fit_warm(v, prev.span(), options);
        prev = fit.lobes;
        prev_animation = bake.frames[f].animation;
        zh_encode(fit.lobes.span(), enc, encoding);
        for (int k = 0; k < out.d; ++k) out.params[(f * nv + p) * out.d + k] = float(enc[k]);
        out.residual[f * nv + p] = float(fit.residual);
      }
    }
    bar.advance(r.size());
  });
  bar.finish();
  out.seconds = seconds_since(t0);
  return out;
}

namespace {

const std::vector<double>& ridge_grid() {
  static const std::vector<double> g = {1e-6, 1e-5, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3, 1, 3, 10, 30};
  return g;
}

// Centres rows `rows` of A (all columns but the last, the constant) and B.
struct Centred {
  Eigen::MatrixXd A, B;
  Eigen::RowVectorXd mean_a, mean_b;
};
Centred centre(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const std::vector<int>& rows) {
  const int m = int(A.cols()) - 1;
  Centred c;
  c.A.resize(rows.size(), m);
  c.B.resize(rows.size(), B.cols());
  for (std::size_t r = 0; r < rows.size(); ++r) {
    c.A.row(r) = A.row(rows[r]).head(m);
    c.B.row(r) = B.row(rows[r]);
  }
  c.mean_a = c.A.colwise().mean();
  c.mean_b = c.B.colwise().mean();
  c.A.rowwise() -= c.mean_a;
  c.B.rowwise() -= c.mean_b;
  return c;
}

// X (m+1 rows) for ridge weight λ on centred data; the last row is the intercept.
Eigen::MatrixXd solve_centred(const Centred& c, const Eigen::MatrixXd& G, const Eigen::MatrixXd& R, double lambda) {
  const int m = int(G.rows());
  Eigen::MatrixXd X(m + 1, R.cols());
  if (m > 0) {
    const Eigen::MatrixXd H = G + lambda * Eigen::MatrixXd::Identity(m, m);
    X.topRows(m) = H.ldlt().solve(R);
    X.row(m) = c.mean_b - c.mean_a * X.topRows(m);
  } else {
    X.row(0) = c.mean_b;
  }
  return X;
}

}  // namespace

Eigen::MatrixXd ridge_solve(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, double lambda) {
  std::vector<int> rows(A.rows());
  for (int r = 0; r < int(A.rows()); ++r) rows[r] = r;
  const Centred c = centre(A, B, rows);
  const Eigen::MatrixXd G = c.A.transpose() * c.A, R = c.A.transpose() * c.B;
  return solve_centred(c, G, R, lambda);
}

RidgeSolution ridge_cv(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, int folds) {
  if (A.rows() != B.rows() || A.cols() < 1) throw Error("ridge: inconsistent matrices");
  const int n = int(A.rows()), m = int(A.cols()) - 1;
  folds = std::clamp(folds, 2, std::max(2, n));
  RidgeSolution sol;
  sol.grid_relative = ridge_grid();
  sol.cv_error.assign(sol.grid_relative.size(), 0.0);
  if (n >= 2 * folds && m > 0) {
    for (int k = 0; k < folds; ++k) {
      std::vector<int> train, val;
      for (int r = 0; r < n; ++r) (r * folds / n == k ? val : train).push_back(r);
      const Centred c = centre(A, B, train);
      const Eigen::MatrixXd G = c.A.transpose() * c.A, R = c.A.transpose() * c.B;
      const double scale = std::max(G.trace() / m, 1e-300);
      Eigen::MatrixXd Av(val.size(), m + 1), Bv(val.size(), B.cols());
      for (std::size_t r = 0; r < val.size(); ++r) Av.row(r) = A.row(val[r]), Bv.row(r) = B.row(val[r]);
      for (std::size_t g = 0; g < sol.grid_relative.size(); ++g) {
        const Eigen::MatrixXd X = solve_centred(c, G, R, sol.grid_relative[g] * scale);
        sol.cv_error[g] += (Av * X - Bv).squaredNorm();
      }
    }
  }
  const std::size_t best = std::min_element(sol.cv_error.begin(), sol.cv_error.end()) - sol.cv_error.begin();
  sol.lambda_relative = sol.grid_relative[best];
  std::vector<int> rows(n);
  for (int r = 0; r < n; ++r) rows[r] = r;
  const Centred c = centre(A, B, rows);
  const Eigen::MatrixXd G = c.A.transpose() * c.A, R = c.A.transpose() * c.B;
  sol.lambda = m > 0 ? sol.lambda_relative * std::max(G.trace() / m, 1e-300) : 0.0;
  sol.X = solve_centred(c, G, R, sol.lambda);
  return sol;
}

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

FitSettings shipped_fit_settings() {
  FitSettings s;
  s.model = ModelKind::pose_code;
  s.target = ModelTarget::sh;
  s.features = FeatureEncoding::geometric;
  s.storage = CoefficientStorage::f16;
  // Measured on the default character's shipped bake, blocks:20 (docs/generalisation.md):
  // 6000 steps of 512 rows leave 0.118 of the held-out variance and 0.048 diffuse error,
  // against 0.129 and 0.051 at the library's 3000 x 256, for about twice the fit time.
  s.mlp.steps = 6000;
  s.mlp.batch = 512;
  return s;
}

FitSettings paper_fit_settings() {
  FitSettings s;
  s.synthetic_poses = false;
  s.features = FeatureEncoding::axis_angle;
  return s;
}

ModelKind parse_model_kind(const std::string& name) {
  if (name == "linear") return ModelKind::linear;
  if (name == "pose-code") return ModelKind::pose_code;
  throw Error("unknown model '" + name + "' (expected pose-code or linear)");
}

const char* model_kind_name(ModelKind k) { return k == ModelKind::pose_code ? "pose-code" : "linear"; }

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

std::vector<float> lobe_params_to_sh(const std::vector<float>& params, std::size_t nv, int lobes,
                                     ZhAxisEncoding encoding, const std::vector<std::uint32_t>& frames) {
  const int d = zh_param_count(lobes, encoding);
  std::vector<float> out(frames.size() * nv * kShCoeffs);
  tbb::parallel_for(std::size_t(0), frames.size(), [&](std::size_t i) {
    ZhLobeF l[kZhMaxLobes];
    for (std::size_t p = 0; p < nv; ++p) {
      zh_decode(&params[(std::size_t(frames[i]) * nv + p) * d], lobes, encoding, l);
      zh_to_sh(l, lobes, &out[(i * nv + p) * kShCoeffs]);
    }
  });
  return out;
}

std::vector<float> model_sh(const PoseModel& model, const Bake& bake, const std::vector<std::uint32_t>& frames) {
  if (model.vertex_count() != bake.vertex_count())
    throw Error("model and bake are of different characters (" + std::to_string(model.vertex_count()) + " vs " +
                std::to_string(bake.vertex_count()) + " vertices)");
  if (model.feature_spec.joints != bake.feature_spec.joints)
    throw Error("model and bake have different pose features (" + std::to_string(model.feature_spec.joints.size()) +
                " vs " + std::to_string(bake.feature_spec.joints.size()) + " moving joints): not the same bake");
  // The bake's own features when the encodings agree, else the model's from the stored poses.
  const bool own = model.feature_spec.encoding == bake.feature_spec.encoding;
  const std::size_t nv = bake.vertex_count();
  std::vector<float> out(frames.size() * nv * kShCoeffs);
  tbb::parallel_for(std::size_t(0), frames.size(), [&](std::size_t i) {
    std::vector<double> x;
    if (own) x.assign(bake.frame_features(frames[i]), bake.frame_features(frames[i]) + bake.feature_spec.size());
    else x = pose_features(model.character, model.feature_spec, bake.pose(frames[i]));
    std::vector<float> sh;
    model.synthesize_sh(x, sh);
    std::copy(sh.begin(), sh.end(), out.begin() + i * nv * kShCoeffs);
  });
  return out;
}

std::vector<float> select_frames(const std::vector<float>& per_frame, std::size_t nv,
                                 const std::vector<std::uint32_t>& frames) {
  std::vector<float> out(frames.size() * nv * kShCoeffs);
  for (std::size_t i = 0; i < frames.size(); ++i)
    std::copy_n(&per_frame[std::size_t(frames[i]) * nv * kShCoeffs], nv * kShCoeffs, &out[i * nv * kShCoeffs]);
  return out;
}

ErrorStats visibility_error(const std::vector<float>& predicted, const std::vector<float>& reference,
                            std::size_t nv, const std::vector<std::uint32_t>& frames) {
  std::vector<double> e(frames.size());
  for (std::size_t i = 0; i < frames.size(); ++i) {
    double num = 0, den = 0;
    for (std::size_t k = 0; k < nv * kShCoeffs; ++k) {
      const double r = reference[std::size_t(frames[i]) * nv * kShCoeffs + k];
      const double dlt = predicted[i * nv * kShCoeffs + k] - r;
      num += dlt * dlt;
      den += r * r;
    }
    e[i] = den > 0 ? num / den : 0;
  }
  ErrorStats s;
  if (e.empty()) return s;
  for (double x : e) s.mean += x / e.size();
  for (double x : e) s.std += (x - s.mean) * (x - s.mean) / e.size();
  s.std = std::sqrt(s.std);
  return s;
}

double variance_share(const std::vector<float>& predicted, const std::vector<float>& reference, std::size_t nv,
                      const std::vector<std::uint32_t>& heldout, const std::vector<std::uint32_t>& training) {
  const std::size_t n = nv * kShCoeffs;
  std::vector<double> mean(n, 0.0);
  for (std::uint32_t f : training)
    for (std::size_t k = 0; k < n; ++k) mean[k] += reference[std::size_t(f) * n + k] / training.size();
  double num = 0, den = 0;
  for (std::size_t i = 0; i < heldout.size(); ++i)
    for (std::size_t k = 0; k < n; ++k) {
      const double r = reference[std::size_t(heldout[i]) * n + k];
      const double a = predicted[i * n + k] - r, b = mean[k] - r;
      num += a * a;
      den += b * b;
    }
  return den > 0 ? num / den : 0;
}

}  // namespace zhskin
