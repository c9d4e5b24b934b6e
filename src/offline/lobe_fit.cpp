// Per-frame ZH lobe fits of a bake (lobe_fit.hpp, METHOD.md §3).
#include "zhskin/offline/lobe_fit.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <chrono>

#include "zhskin/offline/progress.hpp"
#include "zhskin/runtime/error.hpp"

namespace zhskin {

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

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

}  // namespace zhskin
