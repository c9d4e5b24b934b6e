// The measures of METHOD.md §7 (measures.hpp).
#include "zhskin/offline/measures.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cmath>

#include "zhskin/offline/lobe_fit.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/pose_features.hpp"

namespace zhskin {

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
