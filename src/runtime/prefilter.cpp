// Environment maps prefiltered by a 1D kernel (prefilter.hpp, docs/lighting.md §3).
#include "zhskin/runtime/prefilter.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>

#include "zhskin/runtime/error.hpp"

namespace zhskin {
namespace {

constexpr double kPi = 3.14159265358979323846;

void check_map(const EnvironmentMap& env, const char* what) {
  if (env.width <= 0 || env.height <= 0 || env.rgb.size() != std::size_t(env.width) * env.height * 3)
    throw Error(std::string(what) + ": empty or inconsistent environment map");
}

int even_width(double w, int lo, int hi) {
  const int v = std::clamp(int(std::ceil(w / 2.0)) * 2, lo, hi);
  return v - (v % 2);
}

// ρ tabulated uniformly in z over [z0, 1] (linear interpolation), 0 below z0.
struct KernelTableZ {
  double z0 = -1, step = 0;
  std::vector<double> v;
  double operator()(double z) const {
    if (z < z0) return 0.0;
    const double f = (z - z0) / step;
    const std::size_t i = std::min(std::size_t(f), v.size() - 2);
    const double a = f - double(i);
    return v[i] + a * (v[i + 1] - v[i]);
  }
};

}  // namespace

EnvironmentMap rebin_environment(const EnvironmentMap& env, int width, int height) {
  check_map(env, "rebin");
  if (width < 1 || height < 1) throw Error("rebin: the new size must be at least 1x1");
  const int W = env.width, H = env.height;
  // Columns: uniform in φ, fractional overlaps of [x W/w, (x+1) W/w).
  std::vector<double> cols(std::size_t(H) * width * 3, 0.0);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < width; ++x) {
      const double a = double(x) * W / width, b = double(x + 1) * W / width;
      for (int s = int(std::floor(a)); s < int(std::ceil(b)) && s < W; ++s) {
        const double w = std::min<double>(b, s + 1) - std::max<double>(a, s);
        if (w <= 0) continue;
        for (int c = 0; c < 3; ++c) cols[(std::size_t(y) * width + x) * 3 + c] += w * env.rgb[(std::size_t(y) * W + s) * 3 + c];
      }
      for (int c = 0; c < 3; ++c) cols[(std::size_t(y) * width + x) * 3 + c] *= double(width) / W;
    }
  // Rows: weights are the overlaps in cos θ (solid angle per unit φ).
  EnvironmentMap out;
  out.width = width, out.height = height;
  out.rgb.assign(std::size_t(width) * height * 3, 0.0f);
  for (int y = 0; y < height; ++y) {
    const double t0 = kPi * y / height, t1 = kPi * (y + 1) / height;
    const double total = std::cos(t0) - std::cos(t1);
    const int s0 = std::max(0, int(std::floor(t0 / kPi * H))), s1 = std::min(H, int(std::ceil(t1 / kPi * H)));
    std::vector<double> acc(std::size_t(width) * 3, 0.0);
    for (int s = s0; s < s1; ++s) {
      const double a = std::max(t0, kPi * s / H), b = std::min(t1, kPi * (s + 1) / H);
      if (b <= a) continue;
      const double w = (std::cos(a) - std::cos(b)) / total;
      for (std::size_t k = 0; k < acc.size(); ++k) acc[k] += w * cols[std::size_t(s) * width * 3 + k];
    }
    for (std::size_t k = 0; k < acc.size(); ++k) out.rgb[std::size_t(y) * width * 3 + k] = float(acc[k]);
  }
  return out;
}

double kernel_rms_angle(const Kernel1D& rho, KernelDomain domain) {
  // ∫ f(θ) ρ ds = 2π ∫ f(acos z) ρ(z) dz, Gauss-Legendre on panels in z (fine near z = 1).
  const auto& gl = detail::gauss_legendre(64);
  const double lo = domain == KernelDomain::kHemisphere ? 0.0 : -1.0;
  double m0 = 0, m2 = 0;
  const int panels = 64;
  for (int p = 0; p < panels; ++p) {
    // panel edges on a grid dense near z = 1: z = 1 - (1 - lo) (1 - t)², t uniform
    const double ta = double(p) / panels, tb = double(p + 1) / panels;
    for (std::size_t k = 0; k < gl.x.size(); ++k) {
      const double t = ta + (tb - ta) * 0.5 * (gl.x[k] + 1), dt = (tb - ta) * 0.5 * gl.w[k];
      const double z = 1 - (1 - lo) * (1 - t) * (1 - t), dz = 2 * (1 - lo) * (1 - t) * dt;
      const double r = rho(z);
      if (!std::isfinite(r)) throw Error("prefilter: the kernel is not finite at z = " + std::to_string(z));
      const double th = std::acos(std::clamp(z, -1.0, 1.0));
      m0 += r * dz, m2 += r * th * th * dz;
    }
  }
  if (!(m0 > 0)) throw Error("prefilter: the kernel's integral is not positive");
  return std::sqrt(m2 / m0);
}

PrefilteredEnvironment prefilter_environment(const EnvironmentMap& env, const Kernel1D& rho, KernelDomain domain,
                                             const std::string& name, const PrefilterSettings& s) {
  check_map(env, "prefilter");
  for (int w : {s.width, s.source_width})
    if (w != 0 && (w < 8 || w > 8192)) throw Error("prefilter: widths must be in [8, 8192], got " + std::to_string(w));
  PrefilteredEnvironment out;
  out.name = name;
  out.rms_angle = kernel_rms_angle(rho, domain);
  const double sigma = out.rms_angle;
  const int sw = s.source_width ? s.source_width : even_width(2 * kPi / (sigma / 8), 64, std::max(64, env.width));
  const int ow = s.width ? s.width : even_width(2 * kPi / (sigma / 8), 32, 1024);
  const EnvironmentMap src = sw == env.width && env.height * 2 == env.width ? env : rebin_environment(env, sw, sw / 2);
  out.source_width = src.width, out.source_height = src.height;

  // The kernel's table and support.
  const double lo = domain == KernelDomain::kHemisphere ? 0.0 : -1.0;
  constexpr int kScan = 1 << 16;
  double peak = 0;
  std::vector<double> scan(kScan + 1);
  for (int i = 0; i <= kScan; ++i) {
    scan[i] = std::max(0.0, rho(lo + (1 - lo) * i / kScan));
    if (!std::isfinite(scan[i])) throw Error("prefilter: the kernel is not finite");
    peak = std::max(peak, scan[i]);
  }
  int first = 0;
  while (first < kScan && scan[first] < s.support * peak) ++first;
  KernelTableZ table;
  table.z0 = lo + (1 - lo) * std::max(0, first - 1) / kScan;
  out.support_z = table.z0;
  constexpr int kTable = 4096;
  table.step = (1 - table.z0) / (kTable - 1);
  table.v.resize(kTable);
  for (int i = 0; i < kTable; ++i) table.v[i] = std::max(0.0, rho(table.z0 + table.step * i));
  if (domain == KernelDomain::kHemisphere && table.z0 <= 0) table.v[0] = std::max(0.0, rho(1e-12));

  // Source texel directions and solid angles.
  const int W = src.width, H = src.height;
  std::vector<float> dx(std::size_t(W) * H), dy(dx.size()), dz(dx.size());
  std::vector<double> omega(H), theta(H);
  for (int y = 0; y < H; ++y) {
    omega[y] = equirect_texel_solid_angle(y, W, H);
    theta[y] = kPi * (y + 0.5) / H;
    for (int x = 0; x < W; ++x) {
      const Vec3 d = equirect_direction((x + 0.5) / W, (y + 0.5) / H);
      dx[std::size_t(y) * W + x] = float(d.x()), dy[std::size_t(y) * W + x] = float(d.y()),
                                dz[std::size_t(y) * W + x] = float(d.z());
    }
  }
  out.map.width = ow, out.map.height = ow / 2;
  out.map.rgb.assign(std::size_t(ow) * (ow / 2) * 3, 0.0f);
  const double zmin = table.z0;
  tbb::parallel_for(tbb::blocked_range<int>(0, out.map.height), [&](const tbb::blocked_range<int>& rows) {
    for (int oy = rows.begin(); oy != rows.end(); ++oy)
      for (int ox = 0; ox < ow; ++ox) {
        const double u = (ox + 0.5) / ow, v = (oy + 0.5) / out.map.height;
        const Vec3 r = equirect_direction(u, v);
        const double tr = kPi * v, phr = 2 * kPi * (u - 0.5);
        const double ct = std::cos(tr), st = std::sin(tr);
        Eigen::Vector3d acc = Eigen::Vector3d::Zero();
        for (int y = 0; y < H; ++y) {
          // cos γ = cos θ cos θ_r + sin θ sin θ_r cos Δφ >= zmin picks the columns.
          const double cy = std::cos(theta[y]), sy = std::sin(theta[y]);
          const double den = sy * st;
          int x0 = 0, x1 = W - 1;
          if (den > 1e-12) {
            const double c = (zmin - cy * ct) / den;
            if (c > 1 + 1e-9) continue;
            if (c > -1) {
              const double dphi = std::acos(std::min(1.0, c));
              const double centre = (phr / (2 * kPi) + 0.5) * W - 0.5;
              x0 = int(std::floor(centre - dphi / (2 * kPi) * W)) - 1;
              x1 = int(std::ceil(centre + dphi / (2 * kPi) * W)) + 1;
              if (x1 - x0 + 1 >= W) x0 = 0, x1 = W - 1;
            }
          } else if (cy * ct < zmin) {
            continue;
          }
          Eigen::Vector3d row = Eigen::Vector3d::Zero();
          for (int xx = x0; xx <= x1; ++xx) {
            const int x = ((xx % W) + W) % W;
            const std::size_t t = std::size_t(y) * W + x;
            const double z = dx[t] * r.x() + dy[t] * r.y() + dz[t] * r.z();
            if (z < zmin) continue;
            const double k = table(std::min(z, 1.0));
            const float* L = &src.rgb[t * 3];
            row += k * Eigen::Vector3d(L[0], L[1], L[2]);
          }
          acc += omega[y] * row;
        }
        for (int c = 0; c < 3; ++c) out.map.rgb[(std::size_t(oy) * ow + ox) * 3 + c] = float(acc[c]);
      }
  });
  return out;
}

Eigen::Vector3f PrefilteredEnvironment::lookup(const Vec3& r) const {
  const int W = map.width, H = map.height;
  const Eigen::Vector2d uv = equirect_uv(r);
  const double fx = uv.x() * W - 0.5, fy = uv.y() * H - 0.5;
  const int x0 = int(std::floor(fx)), y0 = int(std::floor(fy));
  const float ax = float(fx - x0), ay = float(fy - y0);
  // Texel (x, y) with y = -1 or H the row across the pole, half a turn away.
  auto at = [&](int x, int y) {
    if (y < 0) y = 0, x += W / 2;
    else if (y >= H) y = H - 1, x += W / 2;
    return map.texel(((x % W) + W) % W, y);
  };
  const Eigen::Vector3f top = (1 - ax) * at(x0, y0) + ax * at(x0 + 1, y0);
  const Eigen::Vector3f bot = (1 - ax) * at(x0, y0 + 1) + ax * at(x0 + 1, y0 + 1);
  return (1 - ay) * top + ay * bot;
}

Kernel1D phong_kernel(double alpha) {
  if (!(alpha >= 0) || !std::isfinite(alpha)) throw Error("Phong kernel: α must be >= 0 and finite");
  return [alpha](double z) { return z > 0 ? (alpha + 1) / (2 * kPi) * std::pow(z, alpha) : 0.0; };
}

std::vector<double> default_phong_chain_alphas() {
  std::vector<double> a = {0.0};
  for (int k = 0; k <= 18; ++k) a.push_back(std::pow(2.0, 0.5 * k));
  return a;
}

PhongPrefilterChain phong_prefilter_chain(const EnvironmentMap& env, const std::vector<double>& alphas) {
  if (alphas.empty()) throw Error("prefilter chain: no exponents");
  for (std::size_t i = 0; i < alphas.size(); ++i)
    if (!(alphas[i] >= 0) || !std::isfinite(alphas[i]) || (i > 0 && !(alphas[i] > alphas[i - 1])))
      throw Error("prefilter chain: exponents must be finite, >= 0 and ascending");
  PhongPrefilterChain chain;
  chain.alphas = alphas;
  for (double a : alphas)
    chain.levels.push_back(prefilter_environment(env, phong_kernel(a), KernelDomain::kHemisphere,
                                                 "phong:" + std::to_string(a)));
  return chain;
}

Eigen::Vector3f PhongPrefilterChain::lookup(double alpha, const Vec3& r) const {
  if (alpha <= alphas.front()) return levels.front().lookup(r);
  if (alpha >= alphas.back()) return levels.back().lookup(r);
  const std::size_t hi = std::size_t(std::upper_bound(alphas.begin(), alphas.end(), alpha) - alphas.begin());
  const std::size_t lo = hi - 1;
  const double a = std::log1p(alphas[lo]), b = std::log1p(alphas[hi]);
  const float f = float((std::log1p(alpha) - a) / (b - a));
  return (1 - f) * levels[lo].lookup(r) + f * levels[hi].lookup(r);
}

}  // namespace zhskin
