// Procedural characters for tests and examples (zhskin/runtime/character.hpp): the two-bone
// bending tube above a plane, and the closed box with a closed cavity.
#include <algorithm>
#include <cmath>
#include <utility>

#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/procedural.hpp"
#include "zhskin/runtime/error.hpp"

namespace zhskin {

namespace {

constexpr double kPi = 3.14159265358979323846;

struct MeshBuilder {
  Character c;
  std::vector<std::vector<std::pair<std::uint32_t, float>>> w;

  int add(const Eigen::Vector3d& p, const Eigen::Vector3d& n, std::vector<std::pair<std::uint32_t, float>> weights) {
    c.rest_positions.push_back(p.cast<float>());
    c.rest_normals.push_back(n.normalized().cast<float>());
    w.push_back(std::move(weights));
    return static_cast<int>(c.rest_positions.size()) - 1;
  }
  // Adds triangle (a, b, c), wound counter-clockwise when seen from the side `front`
  // points to.
  void tri(int a, int b, int cc, const Eigen::Vector3d& front) {
    const Eigen::Vector3d pa = c.rest_positions[a].cast<double>(), pb = c.rest_positions[b].cast<double>(),
                          pc = c.rest_positions[cc].cast<double>();
    if ((pb - pa).cross(pc - pa).dot(front) < 0) std::swap(b, cc);
    c.triangles.insert(c.triangles.end(), {std::uint32_t(a), std::uint32_t(b), std::uint32_t(cc)});
  }
  void quad(int a, int b, int cc, int d, const Eigen::Vector3d& front) {  // a b c d around
    tri(a, b, cc, front);
    tri(a, cc, d, front);
  }
  Character finish(const std::string& what) {
    c.weights.offsets.assign(1, 0);
    for (auto& ws : w) {
      std::erase_if(ws, [](const auto& x) { return !(x.second > 0.0f); });
      std::sort(ws.begin(), ws.end(), [](const auto& x, const auto& y) { return x.second > y.second; });
      float sum = 0;
      for (const auto& x : ws) sum += x.second;
      for (const auto& x : ws) {
        c.weights.bones.push_back(x.first);
        c.weights.values.push_back(x.second / sum);
      }
      c.weights.offsets.push_back(static_cast<std::uint32_t>(c.weights.values.size()));
    }
    compute_rest_tangents(c);
    c.validate(what);
    return std::move(c);
  }
};

double smoothstep01(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return x * x * (3 - 2 * x);
}

}  // namespace

int Tube::bottom_centre() const { return params.rings * params.segments; }
int Tube::top_centre() const { return params.rings * params.segments + 1 + params.segments; }
int Tube::crook_inner() const { return side_vertex((params.rings - 1) / 2, params.segments / 2); }
int Tube::outer_lower() const { return side_vertex((params.rings - 1) / 4, 0); }
int Tube::first_plane_vertex() const {
  return params.with_plane ? params.rings * params.segments + 2 * (1 + params.segments) : -1;
}

Tube make_bending_tube(const TubeParams& p) {
  if (p.segments < 3 || p.rings < 3 || !(p.radius > 0) || !(p.length > 0) || !(p.gap >= 0) || !(p.blend >= 0) ||
      p.clip_keys < 2 || !(p.duration > 0) || !(p.plane_size > 0))
    fail("bending tube: bad parameters (segments >= 3, rings >= 3, clip_keys >= 2, positive sizes)");
  MeshBuilder m;
  auto& c = m.c;
  c.name = "bending_tube";
  const double zj = p.gap + 0.5 * p.length;
  c.joints.push_back({"root", -1, {}});
  Joint bend{"bend", 0, {}};
  bend.bind_local.translation = {0, 0, zj};
  c.joints.push_back(bend);
  // Bone k on joint k; inverse bind = inverse of the joint's global bind matrix.
  c.bones.push_back({0, Mat4::Identity()});
  Mat4 ib1 = Mat4::Identity();
  ib1(2, 3) = -zj;
  c.bones.push_back({1, ib1});

  auto tube_weights = [&](double z) -> std::vector<std::pair<std::uint32_t, float>> {
    const double w1 = p.blend > 0 ? smoothstep01((z - (zj - p.blend)) / (2 * p.blend)) : (z >= zj ? 1.0 : 0.0);
    return {{0u, float(1 - w1)}, {1u, float(w1)}};
  };
  // Side rings.
  for (int i = 0; i < p.rings; ++i) {
    const double z = p.gap + p.length * i / (p.rings - 1);
    for (int s = 0; s < p.segments; ++s) {
      const double phi = 2 * kPi * s / p.segments;
      const Eigen::Vector3d radial(std::sin(phi), std::cos(phi), 0);
      m.add(Eigen::Vector3d(p.radius * radial.x(), p.radius * radial.y(), z), radial, tube_weights(z));
    }
  }
  for (int i = 0; i + 1 < p.rings; ++i)
    for (int s = 0; s < p.segments; ++s) {
      const int s1 = (s + 1) % p.segments;
      const double phi = 2 * kPi * (s + 0.5) / p.segments;
      m.quad(i * p.segments + s, i * p.segments + s1, (i + 1) * p.segments + s1, (i + 1) * p.segments + s,
             Eigen::Vector3d(std::sin(phi), std::cos(phi), 0));
    }
  // Caps: centre, then a rim that repeats the end ring's positions with the axial normal.
  for (int cap = 0; cap < 2; ++cap) {
    const int ring = cap == 0 ? 0 : p.rings - 1;
    const double z = p.gap + p.length * ring / (p.rings - 1);
    const Eigen::Vector3d n(0, 0, cap == 0 ? -1 : 1);
    const int centre = m.add(Eigen::Vector3d(0, 0, z), n, tube_weights(z));
    for (int s = 0; s < p.segments; ++s) {
      const Eigen::Vector3d q = c.rest_positions[ring * p.segments + s].cast<double>();
      m.add(q, n, tube_weights(z));
    }
    for (int s = 0; s < p.segments; ++s) m.tri(centre, centre + 1 + s, centre + 1 + (s + 1) % p.segments, n);
  }
  if (p.with_plane) {
    const double h = 0.5 * p.plane_size;
    const Eigen::Vector3d up(0, 0, 1);
    const int a = m.add({-h, -h, 0}, up, {{0u, 1.0f}});
    const int b = m.add({h, -h, 0}, up, {{0u, 1.0f}});
    const int cc = m.add({h, h, 0}, up, {{0u, 1.0f}});
    const int d = m.add({-h, h, 0}, up, {{0u, 1.0f}});
    m.quad(a, b, cc, d, up);
  }
  // Clip "bend": joint 1 about +x, angle linear in time from 0 to bend_degrees.
  Clip clip;
  clip.name = "bend";
  clip.duration = p.duration;
  clip.ticks_per_second = 0;
  JointTrack tr;
  tr.joint = 1;
  for (int k = 0; k < p.clip_keys; ++k) {
    const double u = double(k) / (p.clip_keys - 1);
    tr.rotation_times.push_back(u * p.duration);
    tr.rotations.push_back(Quat(Eigen::AngleAxisd(u * p.bend_degrees * kPi / 180, Eigen::Vector3d::UnitX())));
  }
  clip.tracks.push_back(tr);
  c.clips.push_back(clip);
  Tube t;
  t.params = p;
  t.character = m.finish("bending tube");
  return t;
}

CavityBox make_cavity_box(double outer_half, double inner_half, int subdivisions) {
  if (!(inner_half > 0) || !(outer_half > inner_half) || subdivisions < 1)
    fail("cavity box: need 0 < inner_half < outer_half and subdivisions >= 1");
  MeshBuilder m;
  m.c.name = "cavity_box";
  m.c.joints.push_back({"root", -1, {}});
  m.c.bones.push_back({0, Mat4::Identity()});
  CavityBox box;
  const int g = subdivisions;
  for (int shell = 0; shell < 2; ++shell) {
    const double h = shell == 0 ? outer_half : inner_half;
    for (int axis = 0; axis < 3; ++axis)
      for (int side = -1; side <= 1; side += 2) {
        Eigen::Vector3d out_dir = Eigen::Vector3d::Zero();
        out_dir[axis] = side;
        const Eigen::Vector3d front = shell == 0 ? out_dir : Eigen::Vector3d(-out_dir);  // cavity faces look inward
        const int ua = (axis + 1) % 3, va = (axis + 2) % 3;
        const int base = static_cast<int>(m.c.rest_positions.size());
        for (int i = 0; i <= g; ++i)
          for (int j = 0; j <= g; ++j) {
            Eigen::Vector3d q = out_dir * h;
            q[ua] = -h + 2 * h * i / g;
            q[va] = -h + 2 * h * j / g;
            const int v = m.add(q, front, {{0u, 1.0f}});
            (shell == 0 ? box.outer_vertices : box.cavity_vertices).push_back(v);
          }
        for (int i = 0; i < g; ++i)
          for (int j = 0; j < g; ++j) {
            const int v00 = base + i * (g + 1) + j;
            m.quad(v00, v00 + (g + 1), v00 + (g + 1) + 1, v00 + 1, front);
          }
      }
  }
  box.character = m.finish("cavity box");
  return box;
}

}  // namespace zhskin
