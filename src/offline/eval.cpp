// The evaluation: comparison methods, visibility and shading errors (METHOD.md §5-§7).
#include "zhskin/offline/eval.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/io.hpp"
#include "zhskin/offline/raycast.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/offline/lobe_fit.hpp"
#include "zhskin/offline/ridge.hpp"
#include "zhskin/offline/measures.hpp"
#include "zhskin/offline/holdout.hpp"
#include "zhskin/offline/fit.hpp"

namespace zhskin {
namespace {

constexpr double kPi = 3.14159265358979323846;
using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// Per-frame error Σ_p ||v̂ - v||² / Σ_p ||v||² of one frame's vertices × 16.
double frame_error(const float* pred, const float* ref, std::size_t nv) {
  double num = 0, den = 0;
  for (std::size_t i = 0; i < nv * kShCoeffs; ++i) {
    const double d = double(pred[i]) - ref[i];
    num += d * d, den += double(ref[i]) * ref[i];
  }
  return den > 0 ? num / den : 0.0;
}

ErrorStats stats(const std::vector<double>& x) {
  ErrorStats s;
  if (x.empty()) return s;
  for (double v : x) s.mean += v;
  s.mean /= double(x.size());
  for (double v : x) s.std += (v - s.mean) * (v - s.mean);
  s.std = x.size() > 1 ? std::sqrt(s.std / double(x.size() - 1)) : 0.0;
  return s;
}

// A linear model of the 16 plain (or cosine-weighted) SH coefficients per vertex, every
// feature for every vertex (the global model): ridge_cv on the training frames; returns
// its prediction for every bake frame (frames × vertices × 16).
std::vector<float> sh_linear_all(const Bake& bake, const std::vector<float>& target,
                                 const std::vector<std::uint32_t>& training, int folds) {
  const std::size_t nf = bake.frame_count(), nv = bake.vertex_count(), j = bake.feature_spec.size();
  const std::size_t cols = nv * kShCoeffs;
  Eigen::MatrixXd A(training.size(), j), B(training.size(), cols);
  for (std::size_t r = 0; r < training.size(); ++r) {
    for (std::size_t c = 0; c < j; ++c) A(r, c) = bake.frame_features(training[r])[c];
    for (std::size_t c = 0; c < cols; ++c) B(r, c) = target[std::size_t(training[r]) * cols + c];
  }
  // λ by cross-validation on every k-th target column (at most ~2048 of them: the CV over
  // all vertices × 16 columns is the slow part and the chosen λ barely moves), then one
  // ridge solve of every column with that λ.
  const std::size_t step = std::max<std::size_t>(1, cols / 2048);
  Eigen::MatrixXd Bsub(B.rows(), (cols + step - 1) / step);
  for (std::size_t c = 0, k = 0; c < cols; c += step, ++k) Bsub.col(k) = B.col(c);
  const double lambda = ridge_cv(A, Bsub, folds).lambda;
  struct {
    Eigen::MatrixXd X;
  } sol{ridge_solve(A, B, lambda)};
  Eigen::MatrixXd Aall(nf, j);
  for (std::size_t f = 0; f < nf; ++f)
    for (std::size_t c = 0; c < j; ++c) Aall(f, c) = bake.frame_features(f)[c];
  const Eigen::MatrixXd P = Aall * sol.X;
  std::vector<float> out(nf * cols);
  for (std::size_t f = 0; f < nf; ++f)
    for (std::size_t c = 0; c < cols; ++c) out[f * cols + c] = float(P(f, c));
  return out;
}

void check_compatible(const PoseModel& model, const Bake& bake) {
  const Character& a = model.character;
  const Character& b = bake.character;
  if (a.vertex_count() != b.vertex_count() || a.triangles != b.triangles || a.joints.size() != b.joints.size())
    throw Error("eval: the model was fitted to character '" + a.name + "' (" + std::to_string(a.vertex_count()) +
                " vertices), but the bake is of '" + b.name + "' (" + std::to_string(b.vertex_count()) +
                " vertices)");
  if (model.feature_spec.joints != bake.feature_spec.joints)
    throw Error("eval: the model's pose features (" + std::to_string(model.feature_spec.joints.size()) +
                " moving joints) differ from the bake's (" + std::to_string(bake.feature_spec.joints.size()) +
                "): not the same bake");
  if (bake.cos_frame_count() != bake.frame_count())
    throw Error("eval: the bake still holds synthetic poses: evaluate evaluation_view(bake, ...)");
}

// The model's split must be this bake's: the same held-out clip frames (or as many perturbed
// ones) and the same clip training frames.
void check_split(const PoseModel& model, const Holdout& split) {
  if (split.heldout.empty())
    throw Error("eval: the model's hold-out '" + model.holdout + "' has no held-out frames: nothing to evaluate");
  if (model.heldout_frames.empty()) return;  // a hand-made model: nothing recorded
  const bool perturb = split.spec.rule == HoldoutSpec::Rule::perturb;
  std::vector<std::uint32_t> clip_trained;
  for (std::uint32_t f : model.training_frames)
    if (std::binary_search(split.clip_training.begin(), split.clip_training.end(), f)) clip_trained.push_back(f);
  const bool same = perturb ? model.heldout_frames.size() == split.heldout.size() : model.heldout_frames == split.heldout;
  if (!same || clip_trained.size() != split.clip_training.size())
    throw Error("eval: the model's held-out frames do not match this bake's '" + model.holdout +
                "' split: it was fitted on another bake of '" + model.character.name + "'");
}

struct KernelOps {
  ShShadeOp op, op_rh;  // the paper's operator and the full-sphere [RH02] one
};

// One method's prediction at the held-out frames (held × vertices × 16) and what it is measured against.
struct Pred {
  std::string name;
  std::vector<float> sh;           // held-out frames × vertices × 16
  const std::vector<float>* ref;   // bake layout: the visibility it is measured against
  std::vector<float> lobe_ref;     // lobe models: per-frame lobe fit SH (all frames)
  bool cosine = false, fullsphere = false;
};

// The comparison methods (fitted here, on the clip training frames of the model's split) and the
// model itself: model, paper_linear, zh1, zh3, sh_linear, cos_sh_linear, mean, unshadowed,
// zh2_fullsphere, oracle_baked_sh, oracle_zh2_lobe_fit.
std::vector<Pred> predictions(const PoseModel& model, const Bake& bake, const Holdout& split, EvalReport& rep,
                              const std::function<void(const char*)>& log) {
  const std::size_t nv = bake.vertex_count(), nf = bake.frame_count(), nh = split.heldout.size();
  const auto& held = split.heldout;
  const auto& train = split.clip_training;
  std::vector<std::uint32_t> all(nf);
  for (std::size_t f = 0; f < nf; ++f) all[f] = std::uint32_t(f);
  std::vector<Pred> preds;
  preds.push_back({"model", model_sh(model, bake, held), &bake.visibility, {}});
  // The paper's global linear models of 1, 2 (paper_linear) and 3 lobes, axis-angle features.
  Bake paper = bake;
  encode_bake_features(paper, FeatureEncoding::axis_angle);
  FitSettings fs = paper_fit_settings();
  fs.holdout = model.holdout;
  std::vector<float> zh2_sh, zh2_lobes;
  for (int c = 1; c <= 3; ++c) {
    fs.lobes = c;
    FitReport fr;
    const auto tf = Clock::now();
    const PoseModel m = fit_model(paper, fs, &fr);
    rep.fit_seconds_of.push_back(since(tf));
    // (A static character's model is the constant one, fitted without lobes: fit them here.)
    if (fr.lobes.params.empty()) fr.lobes = fit_lobes(paper, c, fs.encoding, fs.lobe_ridge, false);
    Pred p{c == 2 ? "paper_linear" : "zh" + std::to_string(c), model_sh(m, paper, held), &bake.visibility,
           lobe_params_to_sh(fr.lobes.params, nv, c, fs.encoding, all)};
    if (c == 2) zh2_sh = p.sh, zh2_lobes = p.lobe_ref;
    if (model.target == ModelTarget::lobes && c == model.lobes && model.encoding == fs.encoding)
      preds[0].lobe_ref = p.lobe_ref;  // the model's per-frame lobe fits are these
    preds.push_back(std::move(p));
    log(("fitted " + std::string(c == 2 ? "paper_linear" : "zh" + std::to_string(c))).c_str());
  }
  if (model.target == ModelTarget::lobes && preds[0].lobe_ref.empty()) {
    const LobeFits lf = fit_lobes(bake, model.lobes, model.encoding, fs.lobe_ridge, false);
    preds[0].lobe_ref = lobe_params_to_sh(lf.params, nv, model.lobes, model.encoding, all);
  }
  const std::vector<float> plain_all = sh_linear_all(paper, bake.visibility, train, 5);
  const std::vector<float> cos_all = sh_linear_all(paper, bake.visibility_cos, train, 5);
  log("fitted sh_linear, cos_sh_linear");
  preds.push_back({"sh_linear", select_frames(plain_all, nv, held), &bake.visibility, {}});
  Pred pc{"cos_sh_linear", select_frames(cos_all, nv, held), &bake.visibility_cos, {}};
  pc.cosine = true;
  preds.push_back(std::move(pc));
  {
    std::vector<double> mean(nv * kShCoeffs, 0.0);
    for (std::uint32_t f : train)
      for (std::size_t i = 0; i < nv * kShCoeffs; ++i) mean[i] += bake.visibility[std::size_t(f) * nv * kShCoeffs + i];
    std::vector<float> m(nh * nv * kShCoeffs);
    for (std::size_t h = 0; h < nh; ++h)
      for (std::size_t i = 0; i < nv * kShCoeffs; ++i) m[h * nv * kShCoeffs + i] = float(mean[i] / double(train.size()));
    preds.push_back({"mean", std::move(m), &bake.visibility, {}});
  }
  {
    const ShVector hemi = unoccluded_hemisphere_sh();
    std::vector<float> u(nh * nv * kShCoeffs);
    for (std::size_t i = 0; i < nh * nv; ++i)
      for (int c = 0; c < kShCoeffs; ++c) u[i * kShCoeffs + c] = float(hemi(c));
    preds.push_back({"unshadowed", std::move(u), &bake.visibility, {}});
  }
  Pred pf{"zh2_fullsphere", zh2_sh, &bake.visibility, zh2_lobes};
  pf.fullsphere = true;
  preds.push_back(std::move(pf));
  // Oracles (not methods: they see the held-out frames): the baked SH itself, the floor of
  // every SH-visibility method, and zh2's per-frame lobe fits, the floor of 2-lobe models.
  preds.push_back({"oracle_baked_sh", select_frames(bake.visibility, nv, held), &bake.visibility, {}});
  preds.push_back({"oracle_zh2_lobe_fit", select_frames(zh2_lobes, nv, held), &bake.visibility, zh2_lobes});

  // Figure 3 over every frame: plain fit, cosine-weighted fit, π M_1 v̂ vs v^cos.
  const BrdfOperator M1 = phong_operator(1.0);
  std::vector<float> conv(nv * kShCoeffs);
  for (std::size_t f = 0; f < nf; ++f) {
    const std::size_t o = f * nv * kShCoeffs;
    rep.fig3_plain.push_back(frame_error(&plain_all[o], &bake.visibility[o], nv));
    rep.fig3_cos.push_back(frame_error(&cos_all[o], &bake.visibility_cos[o], nv));
    for (std::size_t p = 0; p < nv; ++p) {  // π M_1 v̂ (M_1 holds the 1/π)
      M1.apply(&plain_all[o + p * kShCoeffs], &conv[p * kShCoeffs]);
      for (int c = 0; c < kShCoeffs; ++c) conv[p * kShCoeffs + c] *= float(kPi);
    }
    rep.fig3_convolved.push_back(frame_error(conv.data(), &bake.visibility_cos[o], nv));
  }
  rep.frame_heldout.assign(nf, false);
  for (std::uint32_t h : held) rep.frame_heldout[h] = true;
  return preds;
}

// §7's visibility measures per method; the share's mean is over the clip training frames.
void visibility_measures(const std::vector<Pred>& preds, const Bake& bake, const Holdout& split, EvalReport& rep) {
  const std::size_t nv = bake.vertex_count();
  const auto& held = split.heldout;
  for (const Pred& p : preds) {
    MethodEval m;
    m.name = p.name;
    for (std::size_t h = 0; h < held.size(); ++h)
      m.frame_visibility_error.push_back(frame_error(&p.sh[h * nv * kShCoeffs],
                                                     &(*p.ref)[std::size_t(held[h]) * nv * kShCoeffs], nv));
    m.visibility = stats(m.frame_visibility_error);
    m.variance_share_total = variance_share(p.sh, *p.ref, nv, held, split.clip_training);
    m.variance_share =
        p.lobe_ref.empty() ? m.variance_share_total : variance_share(p.sh, p.lobe_ref, nv, held, split.clip_training);
    rep.methods.push_back(std::move(m));
  }
}

// The six kernels of kEvalKernelNames: the truth's and every method's operator.
void eval_kernels(double tau, std::vector<TruthKernel>& truth, std::vector<KernelOps>& ops) {
  ops.resize(6);
  const Kernel1D exp16 = normalize_kernel([](double z) { return std::exp(16.0 * (z - 1.0)); },
                                          KernelDomain::kHemisphere, 256);
  // phong_1 is the diffuse case (α = 1 about n, METHOD.md §5 step 4); the rest about r.
  const double alphas[4] = {1, 8, 32, 128};
  for (int k = 0; k < 4; ++k) {
    const BrdfAxis ax = k == 0 ? BrdfAxis::kNormal : BrdfAxis::kReflection;
    truth.push_back(phong_truth(alphas[k], ax));
    ops[k].op = {phong_operator(alphas[k]), ax};
    ops[k].op_rh = {phong_operator_rh(alphas[k]), ax};
  }
  truth.push_back(kernel_truth("exp_16", exp16));
  ops[4].op = {kernel_operator(exp16, KernelDomain::kHemisphere, 256), BrdfAxis::kReflection};
  ops[4].op_rh = {kernel_operator_rh(exp16, KernelDomain::kHemisphere, 256), BrdfAxis::kReflection};
  truth.push_back(translucency_truth(tau));
  ops[5].op = {phong_operator(1.0), BrdfAxis::kNormal, true, tau};
  ops[5].op_rh = {phong_operator_rh(1.0), BrdfAxis::kNormal, true, tau};
}

double relative_rms(const std::vector<Eigen::Vector3f>& s, const std::vector<Eigen::Vector3f>& g) {
  double num = 0, den = 0;
  for (std::size_t p = 0; p < g.size(); ++p)
    num += (s[p] - g[p]).cast<double>().squaredNorm(), den += g[p].cast<double>().squaredNorm();
  return den > 0 ? std::sqrt(num / den) : 0.0;
}

// Shading errors against ray-traced truth at up to settings.shading_frames held-out frames.
void shading_measures(const std::vector<Pred>& preds, const Bake& bake, const Holdout& split, const EnvironmentMap& env,
                      const EvalSettings& settings, EvalReport& rep, Clock::time_point t0) {
  const std::size_t nv = bake.vertex_count(), nh = split.heldout.size();
  const auto& held = split.heldout;
  std::vector<TruthKernel> truth;
  std::vector<KernelOps> ops;
  eval_kernels(settings.tau, truth, ops);
  const int nk = int(truth.size());
  const ShLighting L = project_environment(env);
  Skinner skinner(bake.character);
  SkinnedMesh mesh;
  skinner.skin_pose(bake.pose(0), mesh);
  rep.camera = character_camera(bounding_box(mesh.positions()), 0, 1.0);
  const Vec3 eye = rep.camera.eye;
  const float offset = float(bake.settings.offset_fraction * bounding_box(bake.character.rest_positions).diagonal());
  const int ns = std::max(1, std::min<int>(settings.shading_frames, int(nh)));
  for (int i = 0; i < ns; ++i) rep.shading_frames.push_back(held[std::size_t((i + 0.5) * double(nh) / ns)]);

  // errors[method][kernel][lighting] per frame
  std::vector<std::vector<std::array<std::vector<double>, 2>>> err(preds.size(), std::vector<std::array<std::vector<double>, 2>>(nk));
  std::vector<std::array<std::vector<double>, 2>> noise(nk);
  RayScene scene;
  const auto tt = Clock::now();
  for (int i = 0; i < ns; ++i) {
    const std::uint32_t f = rep.shading_frames[i];
    const std::size_t h = std::size_t(std::find(held.begin(), held.end(), f) - held.begin());
    skinner.skin_pose(bake.pose(f), mesh);
    scene.build(mesh.px.data(), mesh.py.data(), mesh.pz.data(), mesh.count, bake.character.triangles);
    TruthSettings ts;
    ts.rays = settings.rays, ts.offset = offset, ts.seed = settings.seed * 1000003ull + f;
    const TruthFrame gt = ground_truth(mesh, scene, eye, truth, &L, &env, ts);
    if (i == 0) {  // the truth's own noise: a second run with fresh rays (other seed)
      TruthSettings ts2 = ts;
      ts2.seed = ts.seed ^ 0x5DEECE66Dull;
      const TruthFrame gt2 = ground_truth(mesh, scene, eye, truth, &L, &env, ts2);
      for (int k = 0; k < nk; ++k)
        for (int l = 0; l < 2; ++l)  // E||a-b||² = 2 σ²: per-run noise = sqrt(Σ||a-b||²/2 / Σ||a||²)
          noise[k][l].push_back(relative_rms(l == 0 ? gt2.sh[k] : gt2.env[k], l == 0 ? gt.sh[k] : gt.env[k]) /
                                std::sqrt(2.0));
    }
    for (std::size_t m = 0; m < preds.size(); ++m) {
      const float* vis = &preds[m].sh[h * nv * kShCoeffs];
      for (int k = 0; k < nk; ++k) {
        if (preds[m].cosine && !(k == 0 || k == 5)) continue;  // diffuse only
        ShShadeOp op = preds[m].fullsphere ? ops[k].op_rh : ops[k].op;
        op.cosine_weighted = preds[m].cosine;
        const std::vector<Eigen::Vector3f> s = shade_sh_mesh(mesh, vis, L, eye, op);
        err[m][k][0].push_back(relative_rms(s, gt.sh[k]));
        err[m][k][1].push_back(relative_rms(s, gt.env[k]));
      }
    }
    if (settings.progress) std::fprintf(stderr, "eval: ground truth frame %d/%d (%.1f s)\n", i + 1, ns, since(t0));
  }
  rep.truth_seconds = since(tt);
  for (int k = 0; k < nk; ++k) {
    rep.truth_noise_sh.push_back(stats(noise[k][0]).mean);
    rep.truth_noise_env.push_back(stats(noise[k][1]).mean);
  }
  for (std::size_t m = 0; m < preds.size(); ++m) {
    rep.methods[m].shading_sh.resize(nk), rep.methods[m].shading_env.resize(nk);
    for (int k = 0; k < nk; ++k) {
      if (err[m][k][0].empty()) continue;
      rep.methods[m].shading_sh[k] = stats(err[m][k][0]);
      rep.methods[m].shading_env[k] = stats(err[m][k][1]);
    }
  }
}

}  // namespace

std::uint64_t fingerprint(const EvalSettings& s) {
  static_assert(sizeof(EvalSettings) == 32, "EvalSettings changed: fingerprint the new field");
  BinaryWriter w;
  w.put_string("EvalSettings 1");
  w.put(s.rays), w.put(s.shading_frames), w.put(s.tau), w.put(s.seed);  // not `progress`
  return fnv1a64(w.bytes().data(), w.bytes().size());
}

Bake evaluation_view(const Bake& bake, const std::string& holdout, bool progress) {
  return with_holdout_poses(without_synthetic_poses(bake), holdout, progress);
}

EvalReport evaluate(const PoseModel& model, double model_mb, const Bake& bake, const EnvironmentMap& env,
                    const EvalSettings& settings) {
  const auto t0 = Clock::now();
  check_compatible(model, bake);
  // A static character's visibility does not depend on the pose: its truth is the one pose it
  // has, so every frame is measured (and "trains" the comparison models' constant).
  const bool is_static = model.feature_spec.joints.empty();
  Holdout split;
  if (is_static) {
    split.spec = HoldoutSpec::parse("none");
    for (std::uint32_t f = 0; f < bake.frame_count(); ++f) split.training.push_back(f);
    split.clip_training = split.heldout = split.training;
  } else {
    split = make_holdout(bake, model.holdout);
    check_split(model, split);
  }
  if (settings.rays < 16) throw Error("eval: --rays must be >= 16");
  auto log = [&](const char* what) {
    if (settings.progress) std::fprintf(stderr, "eval: %s (%.1f s)\n", what, since(t0));
  };
  EvalReport rep;
  rep.character = bake.character.name;
  rep.holdout = model.holdout;
  rep.model_kind = std::string(model.kind_name()) + ", " + model_target_name(model.target);
  rep.model_mb = model_mb;
  rep.fit_seconds = model.fit_seconds;
  rep.vertices = bake.vertex_count();
  rep.training = split.clip_training;
  rep.heldout = split.heldout;
  rep.rays = settings.rays;
  const std::vector<Pred> preds = predictions(model, bake, split, rep, log);
  visibility_measures(preds, bake, split, rep);
  shading_measures(preds, bake, split, env, settings, rep, t0);
  rep.seconds = since(t0);
  return rep;
}

}  // namespace zhskin
