// Experiment for the pose code (docs/generalisation.md): held-out variance share of the pose
// code model as its settings and the number of synthetic training poses change, with the
// library's own fit and measures. An offline measurement, not a benchmark.
//
//   zhskin_pose_code_experiment BAKE SPLIT [key=value ...]
//     synthetic=N     keep the first N synthetic poses of each kind (default: all)
//     kinds=a,b       keep only these synthetic kinds (shuffle, perturb, box, blend, mix)
//     model=pose-code|linear  targets=sh|lobes  code=mlp|kernel  basis=K  steps=S  batch=B
//     hidden=256,256  features=geometric|axis-angle|...  seed=S  refine=0|1  rate=R  centres=M
//     floor=1         also print the floor: the held-out truth projected on the PCA basis
// Prints one line: the settings, the training poses, the share of pose-dependent variance left
// on the held-out frames (METHOD.md §7, mean over the clip training frames) and the fit time.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/brdf.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/fit.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/offline/holdout.hpp"
#include "zhskin/offline/measures.hpp"
#include "zhskin/offline/pca.hpp"
#include "zhskin/runtime/pose_features.hpp"

using namespace zhskin;

namespace {

// The bake with its clip frames and, of each kept synthetic kind, its first n poses.
Bake subset(const Bake& bake, int n, const std::string& kinds) {
  Bake out = bake;
  out.frames.clear(), out.poses.clear(), out.features.clear(), out.visibility.clear();
  std::map<BakePoseKind, int> kept;
  const std::size_t nv = bake.vertex_count(), fw = bake.feature_spec.size(), row = nv * kShCoeffs;
  for (std::size_t f = 0; f < bake.frame_count(); ++f) {
    const BakeFrame& fr = bake.frames[f];
    if (fr.is_synthetic()) {
      if (!kinds.empty() && kinds.find(bake_pose_kind_name(fr.kind)) == std::string::npos) continue;
      if (n >= 0 && kept[fr.kind] >= n) continue;
      ++kept[fr.kind];
    }
    out.frames.push_back(fr);
    out.poses.push_back(bake.pose(f));
    out.features.insert(out.features.end(), bake.features.begin() + f * fw, bake.features.begin() + (f + 1) * fw);
    out.visibility.insert(out.visibility.end(), bake.visibility.begin() + f * row, bake.visibility.begin() + (f + 1) * row);
  }
  return out;
}

// Share left when the held-out truth is projected on the training targets' K-column PCA basis.
double projection_floor(const Bake& bake, const Holdout& h, int K) {
  TargetRows train, held;
  train.width = held.width = bake.vertex_count() * kShCoeffs;
  for (auto f : h.training) train.rows.push_back(bake.vis(f, 0));
  for (auto f : h.heldout) held.rows.push_back(bake.vis(f, 0));
  const PcaBasis pca = pca_basis(train, K, 1);
  const Eigen::MatrixXf C = centred_times(held, pca.mean, pca.basis);  // held × K
  std::vector<float> pred(h.heldout.size() * train.width);
  const Eigen::MatrixXf R = C * pca.basis.transpose();
  for (std::size_t i = 0; i < h.heldout.size(); ++i)
    for (std::size_t c = 0; c < train.width; ++c) pred[i * train.width + c] = pca.mean[c] + R(Eigen::Index(i), Eigen::Index(c));
  return variance_share(pred, bake.visibility, bake.vertex_count(), h.heldout, h.clip_training);
}

}  // namespace

int main(int argc, char** argv) try {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s BAKE SPLIT [key=value ...] (see the file's header)\n", argv[0]);
    return 2;
  }
  std::map<std::string, std::string> opt;
  for (int i = 3; i < argc; ++i) {
    const std::string a = argv[i];
    const auto eq = a.find('=');
    if (eq == std::string::npos) throw Error("expected key=value, got '" + a + "'");
    opt[a.substr(0, eq)] = a.substr(eq + 1);
  }
  auto get = [&](const std::string& k, const std::string& d) { return opt.count(k) ? opt[k] : d; };
  const Bake full = with_holdout_poses(load_bake(argv[1]), argv[2]);
  const Bake bake = subset(full, std::stoi(get("synthetic", "-1")), get("kinds", ""));
  FitSettings s;
  s.holdout = argv[2];
  s.model = parse_model_kind(get("model", "pose-code"));
  s.target = get("targets", "sh") == "sh" ? ModelTarget::sh : ModelTarget::lobes;
  s.code = get("code", "mlp") == "kernel" ? PoseCode::Kind::kernel : PoseCode::Kind::mlp;
  s.basis = std::stoi(get("basis", "64"));
  s.mlp.steps = std::stoi(get("steps", "3000"));
  s.mlp.batch = std::stoi(get("batch", "256"));
  s.mlp.learning_rate = std::stod(get("rate", "2e-3"));
  s.mlp.seed = s.kernel.seed = std::stoull(get("seed", "1"));
  s.kernel.centres = std::stoi(get("centres", "1500"));
  s.refine_basis = get("refine", "1") == "1";
  if (opt.count("features")) s.features = parse_feature_encoding(opt["features"]);
  if (opt.count("hidden")) {
    s.mlp.hidden.clear();
    for (std::size_t p = 0; p <= opt["hidden"].size();) {
      const std::size_t c = std::min(opt["hidden"].find(',', p), opt["hidden"].size());
      s.mlp.hidden.push_back(std::stoi(opt["hidden"].substr(p, c - p)));
      p = c + 1;
    }
  }
  const auto t0 = std::chrono::steady_clock::now();
  FitReport rep;
  const PoseModel model = fit_model(bake, s, &rep);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const auto& held = rep.holdout.heldout;
  const double share = variance_share(model_sh(model, bake, held), bake.visibility, bake.vertex_count(), held,
                                      rep.holdout.clip_training);
  // Per band l, and through the diffuse operator M_1 (what diffuse shading sees): the share of
  // the held-out error against the clip training mean.
  if (get("bands", "0") == "1") {
    const std::vector<float> pred = model_sh(model, bake, held);
    const std::size_t nv = bake.vertex_count();
    std::vector<double> mean(nv * kShCoeffs, 0.0);
    for (auto f : rep.holdout.clip_training)
      for (std::size_t i = 0; i < mean.size(); ++i) mean[i] += bake.visibility[f * nv * kShCoeffs + i] / double(rep.holdout.clip_training.size());
    const BrdfOperator M1 = phong_operator(1.0);
    double num[5] = {}, den[5] = {};
    for (std::size_t h = 0; h < held.size(); ++h)
      for (std::size_t p = 0; p < nv; ++p) {
        const float* v = bake.vis(held[h], p);
        const float* e = &pred[(h * nv + p) * kShCoeffs];
        float de[kShCoeffs], dm[kShCoeffs], me[kShCoeffs], mm[kShCoeffs];
        for (int i = 0; i < kShCoeffs; ++i) de[i] = e[i] - v[i], dm[i] = float(mean[p * kShCoeffs + i]) - v[i];
        M1.apply(de, me), M1.apply(dm, mm);
        for (int i = 0; i < kShCoeffs; ++i) {
          num[sh_band(i)] += double(de[i]) * de[i], den[sh_band(i)] += double(dm[i]) * dm[i];
          num[4] += double(me[i]) * me[i], den[4] += double(mm[i]) * mm[i];
        }
      }
    std::printf("per band share: %.4f %.4f %.4f %.4f, through M_1 %.4f (band energy of the variance: %.3g %.3g %.3g %.3g)\n",
                num[0] / den[0], num[1] / den[1], num[2] / den[2], num[3] / den[3], num[4] / den[4], den[0], den[1],
                den[2], den[3]);
  }
  std::string settings;
  for (const auto& [k, v] : opt) settings += k + "=" + v + " ";
  std::printf("%s%s: %zu training poses (%zu clip), share %.4f, fit %.1f s (basis %.4f of the variance, code error %.4f)",
              settings.c_str(), argv[2], rep.trained.size(), rep.holdout.clip_training.size(), share, seconds,
              rep.basis_captured, rep.code_error);
  if (get("floor", "0") == "1") std::printf(", floor %.4f", projection_floor(bake, rep.holdout, s.basis));
  std::printf("\n");
  return 0;
} catch (const std::exception& e) {
  std::fprintf(stderr, "%s: %s\n", argv[0], e.what());
  return 1;
}
