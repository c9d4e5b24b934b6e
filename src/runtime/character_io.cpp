// The runtime character file, "ZHSKCHAR" version 1 (docs/formats.md, "Runtime character
// file"). Every value is written explicitly, little-endian, so the form does not depend
// on Eigen's memory layout; reading checks every count against the bytes left and
// validates the whole character before returning it.
#include <algorithm>
#include <cmath>

#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/character_file.hpp"
#include "zhskin/runtime/error.hpp"

namespace zhskin {

namespace {

// Sanity limits: far above any real character, low enough to refuse absurd counts early.
constexpr std::uint64_t kMaxVertices = 1ull << 26;
constexpr std::uint64_t kMaxIndices = 3ull << 27;
constexpr std::uint64_t kMaxJoints = 1ull << 16;
constexpr std::uint64_t kMaxClips = 1ull << 16;
constexpr std::uint64_t kMaxKeys = 1ull << 26;
constexpr std::uint64_t kMaxName = 1ull << 12;

void put_vec3f_array(BinaryWriter& w, const std::vector<Vec3f>& v) {
  w.put<std::uint64_t>(v.size());
  for (const auto& p : v) {
    w.put(p.x());
    w.put(p.y());
    w.put(p.z());
  }
}

std::vector<Vec3f> get_vec3f_array(BinaryReader& r, std::uint64_t expected) {
  const auto n = r.get<std::uint64_t>();
  if (n != expected) r.corrupt("array of " + std::to_string(n) + " vectors, expected " + std::to_string(expected));
  r.need(n * 12);
  std::vector<Vec3f> v(n);
  for (auto& p : v) {
    p.x() = r.get<float>();
    p.y() = r.get<float>();
    p.z() = r.get<float>();
  }
  return v;
}

void put_mat4(BinaryWriter& w, const Mat4& m) {  // column-major, 16 doubles
  for (int c = 0; c < 4; ++c)
    for (int rr = 0; rr < 4; ++rr) w.put(m(rr, c));
}
Mat4 get_mat4(BinaryReader& r) {
  Mat4 m;
  for (int c = 0; c < 4; ++c)
    for (int rr = 0; rr < 4; ++rr) m(rr, c) = r.get<double>();
  return m;
}

void put_v3d(BinaryWriter& w, const Eigen::Vector3d& v) {
  w.put(v.x());
  w.put(v.y());
  w.put(v.z());
}
Eigen::Vector3d get_v3d(BinaryReader& r) {
  Eigen::Vector3d v;
  v.x() = r.get<double>();
  v.y() = r.get<double>();
  v.z() = r.get<double>();
  return v;
}
void put_quat(BinaryWriter& w, const Quat& q) {  // x y z w
  w.put(q.x());
  w.put(q.y());
  w.put(q.z());
  w.put(q.w());
}
Quat get_quat(BinaryReader& r) {
  const double x = r.get<double>(), y = r.get<double>(), z = r.get<double>(), ww = r.get<double>();
  return Quat(ww, x, y, z);
}

void put_v3d_keys(BinaryWriter& w, const std::vector<double>& t, const std::vector<Eigen::Vector3d>& v) {
  w.put_vector(t);
  for (const auto& x : v) put_v3d(w, x);
}
void get_v3d_keys(BinaryReader& r, std::vector<double>& t, std::vector<Eigen::Vector3d>& v) {
  t = r.get_vector<double>(kMaxKeys);
  r.need(t.size() * 24);
  v.resize(t.size());
  for (auto& x : v) x = get_v3d(r);
}

}  // namespace

void write_character(BinaryWriter& w, const Character& c) {
  w.put_header(kCharacterMagic, kCharacterVersion);
  w.put_string(c.name);
  put_vec3f_array(w, c.rest_positions);
  put_vec3f_array(w, c.rest_normals);
  put_vec3f_array(w, c.rest_tangents);
  w.put_vector(c.triangles);
  w.put<std::uint64_t>(c.joints.size());
  for (const auto& j : c.joints) {
    w.put_string(j.name);
    w.put(j.parent);
    put_v3d(w, j.bind_local.translation);
    put_quat(w, j.bind_local.rotation);
    put_v3d(w, j.bind_local.scale);
  }
  w.put<std::uint64_t>(c.bones.size());
  for (const auto& b : c.bones) {
    w.put(b.joint);
    put_mat4(w, b.inverse_bind);
  }
  w.put_vector(c.weights.offsets);
  w.put_vector(c.weights.bones);
  w.put_vector(c.weights.values);
  w.put<std::uint64_t>(c.clips.size());
  for (const auto& clip : c.clips) {
    w.put_string(clip.name);
    w.put(clip.duration);
    w.put(clip.ticks_per_second);
    w.put<std::uint64_t>(clip.tracks.size());
    for (const auto& t : clip.tracks) {
      w.put(t.joint);
      put_v3d_keys(w, t.translation_times, t.translations);
      w.put_vector(t.rotation_times);
      for (const auto& q : t.rotations) put_quat(w, q);
      put_v3d_keys(w, t.scale_times, t.scales);
    }
  }
  put_mat4(w, c.root_transform);
}

Character read_character(BinaryReader& r) {
  const auto version = r.expect_header(kCharacterMagic, "zhskin character file");
  r.expect_version(version, 1, kCharacterVersion, "character file");
  Character c;
  c.name = r.get_string(kMaxName);
  {
    // The vertex count is the first array's own count; the other two must match it.
    const auto n = r.get<std::uint64_t>();
    if (n > kMaxVertices) r.corrupt("vertex count " + std::to_string(n) + " exceeds limit");
    r.need(n * 12);
    c.rest_positions.resize(n);
    for (auto& p : c.rest_positions) {
      p.x() = r.get<float>();
      p.y() = r.get<float>();
      p.z() = r.get<float>();
    }
    c.rest_normals = get_vec3f_array(r, n);
    c.rest_tangents = get_vec3f_array(r, n);
  }
  c.triangles = r.get_vector<std::uint32_t>(kMaxIndices);
  const auto nj = r.get<std::uint64_t>();
  if (nj > kMaxJoints) r.corrupt("joint count " + std::to_string(nj) + " exceeds limit");
  r.need(nj * (8 + 4 + 80));
  c.joints.resize(nj);
  for (auto& j : c.joints) {
    j.name = r.get_string(kMaxName);
    j.parent = r.get<std::int32_t>();
    j.bind_local.translation = get_v3d(r);
    j.bind_local.rotation = get_quat(r);
    j.bind_local.scale = get_v3d(r);
  }
  const auto nb = r.get<std::uint64_t>();
  if (nb > kMaxJoints) r.corrupt("bone count " + std::to_string(nb) + " exceeds limit");
  r.need(nb * (4 + 128));
  c.bones.resize(nb);
  for (auto& b : c.bones) {
    b.joint = r.get<std::int32_t>();
    b.inverse_bind = get_mat4(r);
  }
  c.weights.offsets = r.get_vector<std::uint32_t>(kMaxVertices + 1);
  c.weights.bones = r.get_vector<std::uint32_t>(kMaxKeys);
  c.weights.values = r.get_vector<float>(kMaxKeys);
  const auto nc = r.get<std::uint64_t>();
  if (nc > kMaxClips) r.corrupt("clip count " + std::to_string(nc) + " exceeds limit");
  c.clips.resize(nc);
  for (auto& clip : c.clips) {
    clip.name = r.get_string(kMaxName);
    clip.duration = r.get<double>();
    clip.ticks_per_second = r.get<double>();
    const auto nt = r.get<std::uint64_t>();
    if (nt > nj) r.corrupt("clip '" + clip.name + "' has " + std::to_string(nt) + " tracks for " + std::to_string(nj) + " joints");
    clip.tracks.resize(nt);
    for (auto& t : clip.tracks) {
      t.joint = r.get<std::int32_t>();
      get_v3d_keys(r, t.translation_times, t.translations);
      t.rotation_times = r.get_vector<double>(kMaxKeys);
      r.need(t.rotation_times.size() * 32);
      t.rotations.resize(t.rotation_times.size());
      for (auto& q : t.rotations) q = get_quat(r);
      get_v3d_keys(r, t.scale_times, t.scales);
    }
  }
  c.root_transform = get_mat4(r);
  try {
    c.validate("corrupt character");
  } catch (const Error& e) {
    fail(r.path(), e.what());
  }
  return c;
}

void save_character(const std::string& path, const Character& c) {
  c.validate("refusing to save an invalid character");
  BinaryWriter w;
  write_character(w, c);
  write_file_atomic(path, w.bytes());
}

Character load_character(const std::string& path) {
  const auto bytes = read_file(path);
  BinaryReader r(bytes, path);
  Character c = read_character(r);
  if (r.remaining() != 0) r.corrupt(std::to_string(r.remaining()) + " bytes after the character");
  return c;
}

bool is_character_file(const std::string& path) {
  const std::vector<std::uint8_t> magic = read_file_prefix(path, 8);  // refuses what is not a regular file
  return magic.size() == 8 && std::equal(magic.begin(), magic.end(), kCharacterMagic);
}

}  // namespace zhskin
