// subdivide (procedural.hpp): the midpoint 1 -> 4 split of every triangle, weights blended.
#include <algorithm>
#include <unordered_map>
#include <utility>

#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/procedural.hpp"

namespace zhskin {
namespace {

constexpr std::size_t kMaxInfluences = 4;

// The blended weights of two vertices: 0.5 of each, merged per bone, the largest four kept,
// renormalised, sorted by decreasing weight (SkinWeights' order).
void append_blended_weights(const SkinWeights& in, std::uint32_t a, std::uint32_t b, SkinWeights& out) {
  std::vector<std::pair<std::uint32_t, float>> w;
  for (std::uint32_t v : {a, b})
    for (std::uint32_t k = in.offsets[v]; k < in.offsets[v + 1]; ++k) {
      auto at = std::find_if(w.begin(), w.end(), [&](const auto& e) { return e.first == in.bones[k]; });
      if (at == w.end()) w.emplace_back(in.bones[k], 0.5f * in.values[k]);
      else at->second += 0.5f * in.values[k];
    }
  std::sort(w.begin(), w.end(), [](const auto& x, const auto& y) { return x.second > y.second || (x.second == y.second && x.first < y.first); });
  if (w.size() > kMaxInfluences) w.resize(kMaxInfluences);
  float sum = 0;
  for (const auto& e : w) sum += e.second;
  for (const auto& e : w) {
    out.bones.push_back(e.first);
    out.values.push_back(e.second / sum);
  }
  out.offsets.push_back(std::uint32_t(out.bones.size()));
}

Character subdivide_once(const Character& c) {
  Character s = c;
  std::unordered_map<std::uint64_t, std::uint32_t> midpoint;  // edge (lo, hi) -> its new vertex
  midpoint.reserve(c.triangles.size());
  auto mid = [&](std::uint32_t a, std::uint32_t b) {
    const std::uint64_t key = (std::uint64_t(std::min(a, b)) << 32) | std::max(a, b);
    const auto [at, added] = midpoint.try_emplace(key, std::uint32_t(s.rest_positions.size()));
    if (added) {
      const std::uint32_t lo = std::min(a, b), hi = std::max(a, b);  // the same sums from either side
      s.rest_positions.push_back(0.5f * (c.rest_positions[lo] + c.rest_positions[hi]));
      Vec3f nrm = c.rest_normals[lo] + c.rest_normals[hi];
      if (nrm.norm() < 1e-6f) nrm = c.rest_normals[lo];  // opposite normals (a sheet's two sides)
      s.rest_normals.push_back(nrm.normalized());
      append_blended_weights(c.weights, lo, hi, s.weights);
    }
    return at->second;
  };
  s.triangles.clear();
  s.triangles.reserve(c.triangles.size() * 4);
  for (std::size_t t = 0; t + 2 < c.triangles.size(); t += 3) {
    const std::uint32_t a = c.triangles[t], b = c.triangles[t + 1], v = c.triangles[t + 2];
    const std::uint32_t ab = mid(a, b), bc = mid(b, v), ca = mid(v, a);
    for (std::uint32_t i : {a, ab, ca, ab, b, bc, ca, bc, v, ab, bc, ca}) s.triangles.push_back(i);  // counter-clockwise kept
  }
  if (s.rest_positions.size() >= (std::size_t(1) << 26))
    fail("subdivide: " + std::to_string(s.rest_positions.size()) + " vertices exceed the 2^26 that the formats allow");
  compute_rest_tangents(s);
  return s;
}

}  // namespace

Character subdivide(const Character& c, int levels) {
  if (levels < 0 || levels > 6) fail("subdivide: levels must be 0..6 (each multiplies the vertices by about 4)");
  Character s = c;
  for (int l = 0; l < levels; ++l) s = subdivide_once(s);
  if (levels > 0) s.validate("subdivided character");
  return s;
}

}  // namespace zhskin
