// Dominant lights of an environment map and its residual (lights.hpp, docs/lighting.md).
#include "zhskin/runtime/lights.hpp"

#include <algorithm>
#include <cmath>
#include <queue>

#include "zhskin/runtime/error.hpp"

namespace zhskin {
namespace {

constexpr double kPi = 3.14159265358979323846;

// The 4-neighbours of texel (x, y): longitude wraps; across a pole the neighbour is the
// texel half a turn away in the same row.
template <class F>
void for_each_neighbour(int x, int y, int W, int H, F&& f) {
  f((x + 1) % W, y);
  f((x + W - 1) % W, y);
  if (y > 0) f(x, y - 1);
  else f((x + W / 2) % W, 0);
  if (y < H - 1) f(x, y + 1);
  else f((x + W / 2) % W, H - 1);
}

// Bins a light's texels (direction, power) on a g x g grid in the plane tangent to its
// direction, g the largest with g² <= max_samples; one piece per non-empty cell.
std::vector<LightSample> light_pieces(const Vec3& axis, const std::vector<LightSample>& texels, int max_samples) {
  const int g = std::max(1, int(std::floor(std::sqrt(double(max_samples)) + 1e-9)));
  if (g == 1 || texels.size() <= std::size_t(max_samples)) return texels;
  const Mat3 T = frame_from_z(axis);
  double lo[2] = {1e300, 1e300}, hi[2] = {-1e300, -1e300};
  std::vector<Eigen::Vector2d> uv(texels.size());
  for (std::size_t i = 0; i < texels.size(); ++i) {
    const Vec3 l = T.transpose() * texels[i].direction;
    uv[i] = {l.x(), l.y()};
    for (int a = 0; a < 2; ++a) lo[a] = std::min(lo[a], uv[i][a]), hi[a] = std::max(hi[a], uv[i][a]);
  }
  std::vector<LightSample> cells(std::size_t(g) * g);
  std::vector<double> weight(cells.size(), 0.0);
  for (auto& c : cells) c.direction = Vec3::Zero();
  for (std::size_t i = 0; i < texels.size(); ++i) {
    int c[2];
    for (int a = 0; a < 2; ++a) {
      const double span = hi[a] - lo[a];
      c[a] = span > 0 ? std::clamp(int((uv[i][a] - lo[a]) / span * g), 0, g - 1) : 0;
    }
    LightSample& cell = cells[std::size_t(c[1]) * g + c[0]];
    const double w = std::max(luminance(texels[i].power), 1e-300);
    cell.direction += w * texels[i].direction;
    weight[std::size_t(c[1]) * g + c[0]] += w;
    cell.power += texels[i].power;
  }
  std::vector<LightSample> out;
  for (std::size_t k = 0; k < cells.size(); ++k)
    if (weight[k] > 0) {
      cells[k].direction.normalize();
      out.push_back(cells[k]);
    }
  return out;
}

}  // namespace

LightExtraction extract_lights(const EnvironmentMap& env, const LightExtractionSettings& s) {
  const int W = env.width, H = env.height;
  if (W <= 0 || H <= 0 || env.rgb.size() != std::size_t(W) * H * 3)
    throw Error("light extraction: empty or inconsistent environment map");
  if (s.lights < 0) throw Error("light extraction: the number of lights must be >= 0");
  if (!(s.threshold > 0 && s.threshold <= 1)) throw Error("light extraction: threshold must be in (0, 1]");
  if (!(s.max_solid_angle > 0)) throw Error("light extraction: max_solid_angle must be > 0");
  if (s.max_samples < 1) throw Error("light extraction: max_samples must be >= 1");

  LightExtraction out;
  out.residual = env;
  EnvironmentMap& res = out.residual;
  std::vector<double> omega(H);
  for (int y = 0; y < H; ++y) omega[y] = equirect_texel_solid_angle(y, W, H);
  const std::size_t n = std::size_t(W) * H;
  std::vector<double> lum(n);
  for (std::size_t t = 0; t < n; ++t) {
    lum[t] = luminance(Eigen::Vector3d(env.rgb[3 * t], env.rgb[3 * t + 1], env.rgb[3 * t + 2]));
    out.map_power += lum[t] * omega[t / W];
  }
  std::vector<char> taken(n, 0);

  for (int j = 0; j < s.lights; ++j) {
    std::size_t seed = n;
    for (std::size_t t = 0; t < n; ++t)
      if (!taken[t] && (seed == n || lum[t] > lum[seed])) seed = t;
    if (seed == n || !(lum[seed] > 0)) break;
    const double peak = lum[seed], cut = s.threshold * peak;

    // Grow brightest first through connected texels above the cut, up to the solid angle.
    std::vector<std::size_t> region;
    std::vector<char> queued(n, 0);  // per light: queued or in the region
    std::priority_queue<std::pair<double, std::size_t>> frontier;
    frontier.push({lum[seed], seed});
    queued[seed] = 1;
    double area = 0;
    while (!frontier.empty()) {
      const std::size_t t = frontier.top().second;
      frontier.pop();
      const double w = omega[t / W];
      if (!region.empty() && area + w > s.max_solid_angle) break;
      region.push_back(t);
      area += w;
      for_each_neighbour(int(t % W), int(t / W), W, H, [&](int x, int y) {
        const std::size_t u = std::size_t(y) * W + x;
        if (!queued[u] && !taken[u] && lum[u] >= cut) queued[u] = 1, frontier.push({lum[u], u});
      });
    }
    for (std::size_t t : region) taken[t] = 2;  // 2: this light's (the border test below)

    // Fill: the solid-angle-weighted mean of the texels bordering the light.
    Eigen::Vector3d fill = Eigen::Vector3d::Zero();
    double fill_w = 0;
    std::vector<char> seen(n, 0);
    for (std::size_t t : region)
      for_each_neighbour(int(t % W), int(t / W), W, H, [&](int x, int y) {
        const std::size_t u = std::size_t(y) * W + x;
        if (taken[u] == 2 || seen[u]) return;
        seen[u] = 1;
        const double w = omega[y];
        fill += w * Eigen::Vector3d(res.rgb[3 * u], res.rgb[3 * u + 1], res.rgb[3 * u + 2]);
        fill_w += w;
      });
    if (fill_w > 0) fill /= fill_w;

    EnvironmentLight L;
    L.peak = peak;
    L.texels = region.size();
    L.solid_angle = area;
    std::vector<LightSample> pieces;
    Vec3 dir = Vec3::Zero();
    for (std::size_t t : region) {
      const int x = int(t % W), y = int(t / W);
      LightSample p;
      p.direction = equirect_direction((x + 0.5) / W, (y + 0.5) / H);
      for (int c = 0; c < 3; ++c) {
        const double v = res.rgb[3 * t + c], f = std::min(fill[c], v);
        p.power[c] = (v - f) * omega[y];
        res.rgb[3 * t + c] = float(f);
      }
      L.power += p.power;
      dir += luminance(p.power) * p.direction;
      pieces.push_back(p);
      taken[t] = 1;
    }
    L.direction = dir.norm() > 0 ? dir.normalized() : pieces[0].direction;
    double spread = 0, lp = 0;
    for (const LightSample& p : pieces) {
      const double a = std::acos(std::clamp(p.direction.dot(L.direction), -1.0, 1.0));
      spread += luminance(p.power) * a * a, lp += luminance(p.power);
    }
    L.spread = lp > 0 ? std::sqrt(spread / lp) : 0.0;
    L.radius = std::acos(std::clamp(1.0 - area / (2 * kPi), -1.0, 1.0));
    L.share = out.map_power > 0 ? luminance(L.power) / out.map_power : 0.0;
    L.samples = s.max_samples == 1 ? std::vector<LightSample>{{L.direction, L.power}}
                                   : light_pieces(L.direction, pieces, s.max_samples);
    out.lights.push_back(std::move(L));
    // The residual's luminance changed where the light was.
    for (std::size_t t : region)
      lum[t] = luminance(Eigen::Vector3d(res.rgb[3 * t], res.rgb[3 * t + 1], res.rgb[3 * t + 2]));
  }
  return out;
}

std::vector<EnvironmentLight> rotate_lights(const std::vector<EnvironmentLight>& lights, const Mat3& R) {
  std::vector<EnvironmentLight> out = lights;
  for (EnvironmentLight& l : out) {
    l.direction = (R * l.direction).normalized();
    for (LightSample& p : l.samples) p.direction = (R * p.direction).normalized();
  }
  return out;
}

ShLighting project_lights(const std::vector<EnvironmentLight>& lights) {
  ShLighting L = ShLighting::Zero();
  for (const EnvironmentLight& l : lights)
    for (const LightSample& p : l.samples) L += directional_light(p.direction, p.power);
  return L;
}

}  // namespace zhskin
