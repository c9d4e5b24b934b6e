// ZH lobes: ZH -> SH, evaluation, canonicalisation, flat encodings (METHOD.md §3).
// The fit is in zh_fit.cpp.
#include "zhskin/runtime/zh.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "zhskin/runtime/error.hpp"

namespace zhskin {
namespace {

constexpr int kBandOf[16] = {0, 1, 1, 1, 2, 2, 2, 2, 2, 3, 3, 3, 3, 3, 3, 3};

// The unit axis of a lobe; Error for a zero or non-finite one.
Vec3 unit_axis(const Vec3& a, const char* what) {
  const double n = a.norm();
  if (!std::isfinite(n) || n == 0.0) fail(std::string(what) + ": lobe axis is zero or not finite");
  return a / n;
}

void check_g(const Eigen::Vector4d& g, const char* what) {
  if (!g.allFinite()) fail(std::string(what) + ": lobe coefficient g is not finite");
}

// Legendre polynomials P_0..P_3 at t.
inline void legendre4(double t, double* p) {
  p[0] = 1.0;
  p[1] = t;
  p[2] = 0.5 * (3.0 * t * t - 1.0);
  p[3] = 0.5 * t * (5.0 * t * t - 3.0);
}

void check_count(int count, const char* what) {
  if (count < 1 || count > kZhMaxLobes)
    fail(std::string(what) + ": lobe count " + std::to_string(count) + " is outside 1.." +
                 std::to_string(kZhMaxLobes));
}

}  // namespace

// ---- ZH -> SH, paper eq. 1 --------------------------------------------------

ShVector zh_to_sh(const ZhLobe& lobe) {
  const Vec3 a = unit_axis(lobe.axis, "zh_to_sh");
  check_g(lobe.g, "zh_to_sh");
  double y[16];
  sh_eval_unit(a.x(), a.y(), a.z(), y);
  ShVector h;
  for (int i = 0; i < 16; ++i) {
    const int l = kBandOf[i];
    h[i] = kZhBandFactor[l] * lobe.g[l] * y[i];  // h_i = sqrt(4π/(2l+1)) g_l y_i(a)
  }
  return h;
}

ShVector zh_to_sh(std::span<const ZhLobe> lobes) {
  ShVector h = ShVector::Zero();
  for (const ZhLobe& lobe : lobes) h += zh_to_sh(lobe);
  return h;
}

double zh_eval(const ZhLobe& lobe, const Vec3& s) {
  const Vec3 a = unit_axis(lobe.axis, "zh_eval");
  check_g(lobe.g, "zh_eval");
  const double n = s.norm();
  if (!std::isfinite(n) || n == 0.0) fail("zh_eval: direction is zero or not finite");
  double p[4];
  legendre4(a.dot(s) / n, p);
  double h = 0;
  for (int l = 0; l < 4; ++l) h += lobe.g[l] / kZhBandFactor[l] * p[l];  // sqrt((2l+1)/4π) = 1/k_l
  return h;
}

double zh_eval(std::span<const ZhLobe> lobes, const Vec3& s) {
  double h = 0;
  for (const ZhLobe& lobe : lobes) h += zh_eval(lobe, s);
  return h;
}

void zh_to_sh(const ZhLobeF* lobes, int count, float* out) {
  for (int i = 0; i < 16; ++i) out[i] = 0.0f;
  for (int x = 0; x < count; ++x) {
    const ZhLobeF& L = lobes[x];
    float y[16];
    sh_eval_unit(L.axis[0], L.axis[1], L.axis[2], y);
    const float s0 = float(kZhBandFactor[0]) * L.g[0], s1 = float(kZhBandFactor[1]) * L.g[1],
                s2 = float(kZhBandFactor[2]) * L.g[2], s3 = float(kZhBandFactor[3]) * L.g[3];
    out[0] += s0 * y[0];
    for (int i = 1; i < 4; ++i) out[i] += s1 * y[i];
    for (int i = 4; i < 9; ++i) out[i] += s2 * y[i];
    for (int i = 9; i < 16; ++i) out[i] += s3 * y[i];
  }
}

Eigen::Vector4d zh_project_axis(const ShVector& v, const Vec3& axis) {
  if (!v.allFinite()) fail("zh_project_axis: SH vector has a non-finite coefficient");
  const Vec3 a = unit_axis(axis, "zh_project_axis");
  double y[16];
  sh_eval_unit(a.x(), a.y(), a.z(), y);
  Eigen::Vector4d g = Eigen::Vector4d::Zero();
  for (int i = 0; i < 16; ++i) g[kBandOf[i]] += v[i] * y[i];
  for (int l = 0; l < 4; ++l) g[l] *= kZhBandFactor[l];  // g_l = sqrt(4π/(2l+1)) Σ_m v_lm y_lm(a)
  return g;
}

// ---- canonicalisation -------------------------------------------------------

ZhLobe zh_flipped(const ZhLobe& lobe) {
  ZhLobe f;
  f.axis = -lobe.axis;
  f.g = Eigen::Vector4d(lobe.g[0], -lobe.g[1], lobe.g[2], -lobe.g[3]);  // (-1)^l g_l
  return f;
}

bool zh_axis_is_canonical(const Vec3& a) {
  if (a.z() != 0.0) return a.z() > 0.0;
  if (a.y() != 0.0) return a.y() > 0.0;
  return a.x() >= 0.0;
}

ZhLobe zh_canonical(const ZhLobe& lobe) {
  return zh_axis_is_canonical(lobe.axis) ? lobe : zh_flipped(lobe);
}

double zh_band_energy(const ZhLobe& lobe) {
  return lobe.g[1] * lobe.g[1] + lobe.g[2] * lobe.g[2] + lobe.g[3] * lobe.g[3];
}

void zh_canonicalize(std::span<ZhLobe> lobes) {
  double g0 = 0;
  for (ZhLobe& lobe : lobes) {
    lobe = zh_canonical(lobe);
    g0 += lobe.g[0];
    lobe.g[0] = 0;
  }
  // Stable insertion sort by descending band-1..3 energy (no allocation).
  for (std::size_t i = 1; i < lobes.size(); ++i) {
    const ZhLobe key = lobes[i];
    const double e = zh_band_energy(key);
    std::size_t j = i;
    while (j > 0 && zh_band_energy(lobes[j - 1]) < e) {
      lobes[j] = lobes[j - 1];
      --j;
    }
    lobes[j] = key;
  }
  if (!lobes.empty()) lobes[0].g[0] = g0;
}

void zh_match_order(std::span<ZhLobe> lobes, std::span<const ZhLobe> reference, ZhSignRule sign) {
  const int c = static_cast<int>(lobes.size());
  check_count(c, "zh_match_order");
  if (reference.size() != lobes.size())
    fail("zh_match_order: " + std::to_string(lobes.size()) + " lobes but " +
                 std::to_string(reference.size()) + " reference lobes");
  std::array<ShVector, kZhMaxLobes> h, r;
  double g0 = 0;
  for (int x = 0; x < c; ++x) {
    h[x] = zh_to_sh(lobes[x]);
    r[x] = zh_to_sh(reference[x]);
    g0 += lobes[x].g[0];
  }
  std::array<int, kZhMaxLobes> perm = {0, 1, 2}, best = perm;
  double best_cost = std::numeric_limits<double>::infinity();
  do {
    double cost = 0;
    for (int x = 0; x < c; ++x) cost += (h[perm[x]].tail<15>() - r[x].tail<15>()).squaredNorm();
    if (cost < best_cost) {
      best_cost = cost;
      best = perm;
    }
  } while (std::next_permutation(perm.begin(), perm.begin() + c));
  std::array<ZhLobe, kZhMaxLobes> out;
  for (int x = 0; x < c; ++x) {
    ZhLobe lobe = lobes[best[x]];
    lobe.axis.normalize();
    lobe.g[0] = 0;
    const bool flip = sign == ZhSignRule::kKeepWarm ? lobe.axis.dot(reference[x].axis) < 0
                                                     : !zh_axis_is_canonical(lobe.axis);
    out[x] = flip ? zh_flipped(lobe) : lobe;
  }
  out[0].g[0] = g0;
  for (int x = 0; x < c; ++x) lobes[x] = out[x];
}

// ---- flat encodings ---------------------------------------------------------

int zh_param_count(int count, ZhAxisEncoding encoding) {
  check_count(count, "zh_param_count");
  if (encoding != ZhAxisEncoding::kHemisphereXY && encoding != ZhAxisEncoding::kUnitXYZ &&
      encoding != ZhAxisEncoding::kBand1Vector)
    fail("zh_param_count: unknown axis encoding");
  const int per_lobe = encoding == ZhAxisEncoding::kUnitXYZ ? 7 : 6;
  return per_lobe * count - (count - 1);  // lobes x >= 2 carry no g_0
}

void zh_encode(std::span<const ZhLobe> lobes, std::span<double> out, ZhAxisEncoding encoding) {
  const int count = static_cast<int>(lobes.size());
  check_count(count, "zh_encode");
  if (static_cast<int>(out.size()) != zh_param_count(count, encoding))
    fail("zh_encode: output has " + std::to_string(out.size()) + " values, expected " +
                 std::to_string(zh_param_count(count, encoding)));
  double g0 = 0;
  for (const ZhLobe& lobe : lobes) {
    unit_axis(lobe.axis, "zh_encode");
    check_g(lobe.g, "zh_encode");
    g0 += lobe.g[0];  // band-0 rule: Σ_x g^x_0 goes to lobe 1
  }
  std::size_t k = 0;
  for (int x = 0; x < count; ++x) {
    ZhLobe lobe{unit_axis(lobes[x].axis, "zh_encode"), lobes[x].g};
    switch (encoding) {
      case ZhAxisEncoding::kHemisphereXY:
        lobe = zh_canonical(lobe);
        out[k++] = lobe.axis.x();
        out[k++] = lobe.axis.y();
        if (x == 0) out[k++] = g0;
        for (int l = 1; l < 4; ++l) out[k++] = lobe.g[l];
        break;
      case ZhAxisEncoding::kUnitXYZ:
        for (int j = 0; j < 3; ++j) out[k++] = lobe.axis[j];
        if (x == 0) out[k++] = g0;
        for (int l = 1; l < 4; ++l) out[k++] = lobe.g[l];
        break;
      case ZhAxisEncoding::kBand1Vector: {
        const double sgn = lobe.g[1] < 0 ? -1.0 : 1.0;
        for (int j = 0; j < 3; ++j) out[k++] = lobe.g[1] * lobe.axis[j];  // w = g_1 a
        if (x == 0) out[k++] = g0;
        out[k++] = lobe.g[2];
        out[k++] = sgn * lobe.g[3];
        break;
      }
    }
  }
}

namespace {

// One decoder for double and float; unchecked (callers validate).
template <class T>
void decode_lobe(const T* p, bool first, ZhAxisEncoding encoding, T* axis, T* g) {
  int k = 0;
  g[0] = T(0);
  switch (encoding) {
    case ZhAxisEncoding::kHemisphereXY: {
      T ax = p[k++], ay = p[k++];
      const T r2 = ax * ax + ay * ay;
      T az = T(0);
      if (r2 > T(1)) {  // scale to norm 1: the equator
        const T s = T(1) / std::sqrt(r2);
        ax *= s;
        ay *= s;
      } else {
        az = std::sqrt(T(1) - r2);
      }
      const T n = std::sqrt(ax * ax + ay * ay + az * az);  // 1 up to rounding
      axis[0] = ax / n;
      axis[1] = ay / n;
      axis[2] = az / n;
      if (first) g[0] = p[k++];
      for (int l = 1; l < 4; ++l) g[l] = p[k++];
      break;
    }
    case ZhAxisEncoding::kUnitXYZ: {
      const T ax = p[k++], ay = p[k++], az = p[k++];
      const T n = std::sqrt(ax * ax + ay * ay + az * az);
      if (n > T(0) && std::isfinite(n)) {
        axis[0] = ax / n;
        axis[1] = ay / n;
        axis[2] = az / n;
      } else {
        axis[0] = axis[1] = T(0);
        axis[2] = T(1);
      }
      if (first) g[0] = p[k++];
      for (int l = 1; l < 4; ++l) g[l] = p[k++];
      break;
    }
    case ZhAxisEncoding::kBand1Vector: {
      const T wx = p[k++], wy = p[k++], wz = p[k++];
      const T n = std::sqrt(wx * wx + wy * wy + wz * wz);
      if (n > T(0) && std::isfinite(n)) {
        axis[0] = wx / n;
        axis[1] = wy / n;
        axis[2] = wz / n;
      } else {
        axis[0] = axis[1] = T(0);
        axis[2] = T(1);
      }
      if (first) g[0] = p[k++];
      g[1] = n;
      g[2] = p[k++];
      g[3] = p[k++];
      break;
    }
  }
}

int lobe_param_count(bool first, ZhAxisEncoding encoding) {
  return (encoding == ZhAxisEncoding::kUnitXYZ ? 7 : 6) - (first ? 0 : 1);
}

}  // namespace

ZhLobes zh_decode(std::span<const double> params, int count, ZhAxisEncoding encoding) {
  check_count(count, "zh_decode");
  if (static_cast<int>(params.size()) != zh_param_count(count, encoding))
    fail("zh_decode: parameter vector has " + std::to_string(params.size()) +
                 " values, expected " + std::to_string(zh_param_count(count, encoding)));
  for (double p : params)
    if (!std::isfinite(p)) fail("zh_decode: parameter vector has a non-finite value");
  ZhLobes out;
  out.count = count;
  const double* p = params.data();
  for (int x = 0; x < count; ++x) {
    double axis[3] = {0, 0, 1}, g[4] = {0, 0, 0, 0};
    decode_lobe(p, x == 0, encoding, axis, g);
    out.lobe[x].axis = Vec3(axis[0], axis[1], axis[2]);
    out.lobe[x].g = Eigen::Vector4d(g[0], g[1], g[2], g[3]);
    p += lobe_param_count(x == 0, encoding);
  }
  return out;
}

void zh_decode(const float* params, int count, ZhAxisEncoding encoding, ZhLobeF* out) {
  const float* p = params;
  for (int x = 0; x < count; ++x) {
    decode_lobe(p, x == 0, encoding, out[x].axis, out[x].g);
    p += lobe_param_count(x == 0, encoding);
  }
}

}  // namespace zhskin
