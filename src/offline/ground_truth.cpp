// Ray-traced ground-truth shading with fresh, importance-sampled rays (METHOD.md §5, §6).
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/eval.hpp"
#include "zhskin/offline/raycast.hpp"
#include "zhskin/runtime/skinning.hpp"

namespace zhskin {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kInvGolden = 0.6180339887498949;  // Fibonacci lattice generator

std::uint64_t mix64(std::uint64_t z) {
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
double unit_from(std::uint64_t z) { return double(z >> 11) * (1.0 / 9007199254740992.0); }

// Samples z = cos θ to the axis with density ∝ ρ(z) on [0, 1] (hemisphere kernels).
struct ZSampler {
  double alpha = -1;           // >= 0: Phong, exact inverse, weight 1
  std::vector<double> cdf;     // tabulated kernel: bin CDF (bins+1 values, last = 1)
  std::vector<double> mass;    // bin masses (unnormalised), ∫_bin ρ dz
  double total = 0;            // ∫_0^1 ρ dz
  Kernel1D rho;

  static constexpr int kBins = 1024;

  explicit ZSampler(const TruthKernel& k) {
    if (!k.rho || k.translucency) {
      alpha = k.translucency ? 1.0 : k.phong_alpha;
      return;
    }
    rho = k.rho;
    cdf.assign(kBins + 1, 0.0);
    mass.assign(kBins, 0.0);
    for (int b = 0; b < kBins; ++b) {  // 8-point midpoint rule per bin
      double m = 0;
      for (int j = 0; j < 8; ++j) m += std::max(0.0, rho((b + (j + 0.5) / 8) / kBins));
      mass[b] = m / (8.0 * kBins);
      cdf[b + 1] = cdf[b] + mass[b];
    }
    total = cdf[kBins];
    if (!(total > 0)) throw Error("ground truth: kernel '" + k.name + "' has no mass on the hemisphere");
    for (double& c : cdf) c /= total;
  }

  // ρ(z) and the sampling density in solid angle at z (z = cos θ to the axis).
  double value(double z) const {
    if (z <= 0) return 0.0;
    if (alpha >= 0) return (alpha + 1) / (2 * kPi) * std::pow(z, alpha);
    return std::max(0.0, rho(z));
  }
  double pdf(double z) const {
    if (z <= 0) return 0.0;
    if (alpha >= 0) return value(z);
    const int b = std::clamp(int(z * kBins), 0, kBins - 1);
    return mass[b] / total * kBins / (2 * kPi);
  }

  // Returns z and the estimator weight w = ρ(z)·2π / q(z) (q the density in z·φ/2π).
  void sample(double u, double& z, double& w) const {
    if (alpha >= 0) {  // density (α+1) z^α dz · dφ/2π = ρ(s) ds exactly: w = ∫ρ = 1
      z = std::pow(std::max(u, 1e-300), 1.0 / (alpha + 1.0));
      w = 1.0;
      return;
    }
    int b = int(std::upper_bound(cdf.begin(), cdf.end(), u) - cdf.begin()) - 1;
    b = std::clamp(b, 0, kBins - 1);
    while (mass[b] <= 0 && b > 0) --b;
    const double width = cdf[b + 1] - cdf[b];
    const double f = width > 0 ? (u - cdf[b]) / width : 0.5;
    z = (b + std::clamp(f, 0.0, 1.0)) / kBins;
    const double q = mass[b] / total * kBins;  // density in z
    // ∫ρ(s·a) f ds = ∫∫ ρ(z) f dz dφ with z ~ q, φ ~ 1/(2π): w = 2π ρ(z) / q(z).
    w = q > 0 ? 2.0 * kPi * std::max(0.0, rho(z)) / q : 0.0;
  }
};

// Environment importance sampling: texels ∝ (3x3-max luminance + floor) × solid angle;
// within a texel uniform in solid angle (φ and cos θ uniform), so pdf = P_texel / Ω_texel.
struct EnvSampler {
  int W = 0, H = 0;
  std::vector<double> cdf;  // W·H + 1
  std::vector<double> p;    // texel probability
  std::vector<double> omega;  // per row

  explicit EnvSampler(const EnvironmentMap& env) : W(env.width), H(env.height) {
    std::vector<double> lum(std::size_t(W) * H);
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const Eigen::Vector3f t = env.texel(x, y);
        lum[std::size_t(y) * W + x] = 0.2126 * t.x() + 0.7152 * t.y() + 0.0722 * t.z();
      }
    omega.resize(H);
    double mean = 0;
    for (double l : lum) mean += l;
    mean /= double(lum.size());
    p.assign(lum.size(), 0.0);
    cdf.assign(lum.size() + 1, 0.0);
    for (int y = 0; y < H; ++y) {
      omega[y] = 2 * kPi / W * (std::cos(kPi * y / H) - std::cos(kPi * (y + 1) / H));
      for (int x = 0; x < W; ++x) {
        double m = 0;  // the bilinear lookup reaches the neighbours
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            const int yy = std::clamp(y + dy, 0, H - 1), xx = ((x + dx) % W + W) % W;
            m = std::max(m, lum[std::size_t(yy) * W + xx]);
          }
        p[std::size_t(y) * W + x] = (m + 1e-3 * mean + 1e-12) * omega[y];
      }
    }
    for (std::size_t i = 0; i < p.size(); ++i) cdf[i + 1] = cdf[i] + p[i];
    for (std::size_t i = 0; i < p.size(); ++i) p[i] /= cdf.back();
    const double tot = cdf.back();
    for (double& c : cdf) c /= tot;
  }
  Vec3 sample(double u, double j1, double j2) const {
    std::size_t i = std::size_t(std::upper_bound(cdf.begin(), cdf.end(), u) - cdf.begin());
    i = std::clamp<std::size_t>(i, 1, p.size()) - 1;
    const int y = int(i / W), x = int(i % W);
    const double ct = std::cos(kPi * y / H), cb = std::cos(kPi * (y + 1) / H);
    const double c = ct + j2 * (cb - ct);
    const double v = std::acos(std::clamp(c, -1.0, 1.0)) / kPi;
    return equirect_direction((x + j1) / W, v);
  }
  double pdf(const Vec3& s) const {
    const Eigen::Vector2d uv = equirect_uv(s);
    const int x = std::clamp(int(uv.x() * W), 0, W - 1), y = std::clamp(int(uv.y() * H), 0, H - 1);
    return p[std::size_t(y) * W + x] / omega[y];
  }
};

struct Accum {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero(), sq = Eigen::Vector3d::Zero();
  void add(const Eigen::Vector3d& x) { sum += x, sq += x.cwiseProduct(x); }
  Eigen::Vector3f mean(int n) const { return (sum / n).cast<float>(); }
  Eigen::Vector3f var(int n) const {
    const Eigen::Vector3d m = sum / n;
    return ((sq / n - m.cwiseProduct(m)).cwiseMax(0.0) / std::max(1, n - 1)).cast<float>();
  }
};

}  // namespace

TruthKernel phong_truth(double alpha, BrdfAxis axis) {
  if (!(alpha >= 0) || !std::isfinite(alpha)) throw Error("ground truth: Phong exponent must be >= 0");
  TruthKernel k;
  k.name = "phong_" + std::to_string(int(alpha));
  k.axis = axis;
  k.phong_alpha = alpha;
  return k;
}

TruthKernel kernel_truth(const std::string& name, Kernel1D rho, BrdfAxis axis) {
  TruthKernel k;
  k.name = name;
  k.axis = axis;
  k.rho = std::move(rho);
  return k;
}

TruthKernel translucency_truth(double tau) {
  TruthKernel k;
  k.name = "translucency";
  k.axis = BrdfAxis::kNormal;
  k.translucency = true;
  k.tau = tau;
  return k;
}

TruthFrame ground_truth(const SkinnedMesh& mesh, const RayScene& scene, const Vec3& eye,
                        std::span<const TruthKernel> kernels, const ShLighting* sh, const EnvironmentMap* env,
                        const TruthSettings& settings) {
  if (settings.rays < 16) throw Error("ground truth: rays must be >= 16, got " + std::to_string(settings.rays));
  if (!sh && !env) throw Error("ground truth: no lighting given");
  const std::size_t nv = mesh.count, nk = kernels.size();
  const int N = settings.rays;
  std::vector<ZSampler> samplers;
  for (const TruthKernel& k : kernels) samplers.emplace_back(k);

  TruthFrame out;
  auto init = [&](std::vector<std::vector<Eigen::Vector3f>>& v, bool on) {
    v.assign(nk, {});
    if (on)
      for (auto& x : v) x.assign(nv, Eigen::Vector3f::Zero());
  };
  init(out.sh, sh), init(out.sh_var, sh), init(out.env, env), init(out.env_var, env);

  auto light = [&](const Vec3& s, Eigen::Vector3d& ls, Eigen::Vector3d& le) {
    if (sh) {
      double y[kShCoeffs];
      sh_eval_unit(s.x(), s.y(), s.z(), y);
      ls = sh->transpose() * Eigen::Map<const Eigen::Matrix<double, kShCoeffs, 1>>(y);
    }
    if (env) le = sample_environment(*env, s).cast<double>();
  };

  std::optional<EnvSampler> env_sampler;
  if (env) env_sampler.emplace(*env);

  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nv, 16), [&](const tbb::blocked_range<std::size_t>& r) {
    std::vector<Vec3> dirs(N), edirs(N);
    std::vector<char> vis(N), evis(N);
    alignas(64) RayPacket16 packet;
    int valid[16];
    char* lane_out[16];
    for (std::size_t p = r.begin(); p != r.end(); ++p) {
      const Vec3 pos = mesh.position(p).cast<double>();
      const Vec3 n = mesh.normal(p).cast<double>().normalized();
      const Eigen::Vector3f origin = (pos + double(settings.offset) * n).cast<float>();
      int lanes = 0;
      auto flush = [&] {
        for (int j = lanes; j < 16; ++j) valid[j] = 0;
        scene.occluded16(valid, packet);
        for (int j = 0; j < lanes; ++j) *lane_out[j] = packet.tfar[j] >= 0;
        lanes = 0;
      };
      auto queue = [&](const Vec3& d, char* result) {  // V: 0 below the tangent plane, else a ray
        *result = 0;
        if (!(d.dot(n) > 0)) return;
        const int j = lanes++;
        packet.ox[j] = origin.x(), packet.oy[j] = origin.y(), packet.oz[j] = origin.z();
        packet.dx[j] = float(d.x()), packet.dy[j] = float(d.y()), packet.dz[j] = float(d.z());
        packet.tnear[j] = 0.0f;
        packet.tfar[j] = std::numeric_limits<float>::infinity();
        packet.time[j] = 0, packet.mask[j] = 0xFFFFFFFFu, packet.id[j] = j, packet.flags[j] = 0;
        valid[j] = -1;
        lane_out[j] = result;
        if (lanes == 16) flush();
      };
      for (std::size_t k = 0; k < nk; ++k) {
        const TruthKernel& K = kernels[k];
        const ZSampler& Z = samplers[k];
        Vec3 axis = n;
        if (K.axis == BrdfAxis::kReflection && !K.translucency) {
          const Vec3 d = eye - pos;
          if (!(d.norm() > 0)) throw Error("ground truth: the eye coincides with a vertex");
          const Vec3 wo = d.normalized();
          axis = (2.0 * n.dot(wo) * n - wo).normalized();  // r = 2(n·ω_o)n - ω_o
        }
        // Fresh per-vertex, per-kernel lattice shifts.
        const std::uint64_t h = mix64(settings.seed * 0x9E3779B97F4A7C15ull ^ mix64(p * 64 + k + 1));
        const double sx = unit_from(h), sy = unit_from(mix64(h + 0x632BE59BD9B4E019ull));
        const double ex = unit_from(mix64(h + 2)), ey = unit_from(mix64(h + 3)), ez = unit_from(mix64(h + 4));
        auto frac = [](double x) { return x - std::floor(x); };
        auto direction = [&](int i, const Mat3& T) {  // kernel sampling about T's z
          double z, w;
          Z.sample(frac((i + 0.5) / N + sx), z, w);
          const double st = std::sqrt(std::max(0.0, 1 - z * z)), ph = 2 * kPi * frac(i * kInvGolden + sy);
          return Vec3(T * Vec3(st * std::cos(ph), st * std::sin(ph), z));
        };
        auto env_direction = [&](int i) {
          return env_sampler->sample(frac((i + 0.5) / N + ex), frac(i * kInvGolden + ey),
                                     frac(i * 0.7548776662466927 + ez));
        };
        // One term ∫ L (V) ρ(s·a) ds: SH lighting by kernel sampling; the map by multiple
        // importance sampling (balance heuristic) of N kernel and N environment samples.
        auto term = [&](const Vec3& a, bool shadowed, double scale, Accum& as, Accum& ae) {
          const Mat3 T = frame_from_z(a);
          for (int i = 0; i < N; ++i) {
            dirs[i] = direction(i, T);
            if (shadowed) queue(dirs[i], &vis[i]);
            else vis[i] = 1;
            if (env) {
              edirs[i] = env_direction(i);
              if (shadowed && Z.value(edirs[i].dot(a)) > 0) queue(edirs[i], &evis[i]);
              else evis[i] = !shadowed;
            }
          }
          if (lanes) flush();
          Eigen::Vector3d ls = Eigen::Vector3d::Zero(), le = Eigen::Vector3d::Zero();
          for (int i = 0; i < N; ++i) {
            const double z = dirs[i].dot(a);
            const double rho = Z.value(z), pb = Z.pdf(z);
            Eigen::Vector3d cs = Eigen::Vector3d::Zero(), ce = Eigen::Vector3d::Zero();
            if (vis[i] && pb > 0) {
              light(dirs[i], ls, le);
              if (sh) cs = scale * rho / pb * ls;
              if (env) ce = scale * rho / (pb + env_sampler->pdf(dirs[i])) * le;
            }
            if (env && evis[i]) {
              const double ze = edirs[i].dot(a), rho_e = Z.value(ze);
              if (rho_e > 0) {
                const Eigen::Vector3d lv = sample_environment(*env, edirs[i]).cast<double>();
                ce += scale * rho_e / (Z.pdf(ze) + env_sampler->pdf(edirs[i])) * lv;
              }
            }
            as.add(cs), ae.add(ce);
          }
        };
        Accum as, ae;
        term(axis, true, 1.0, as, ae);
        // §6 back: τ (1/π) ∫ L max(0, -s·n) ds, unshadowed, the same estimators about -n.
        if (K.translucency) term(-n, false, K.tau, as, ae);
        // Each term's samples were added as separate rows: the estimate is Σ rows / N.
        const int rows = K.translucency ? 2 * N : N;
        auto finish = [&](const Accum& a, Eigen::Vector3f& mean, Eigen::Vector3f& var) {
          mean = (a.sum / N).cast<float>();
          var = (a.var(rows) * float(rows) * float(rows) / float(N * N)).cast<float>();
        };
        if (sh) finish(as, out.sh[k][p], out.sh_var[k][p]);
        if (env) finish(ae, out.env[k][p], out.env_var[k][p]);
      }
    }
  });
  return out;
}

}  // namespace zhskin
