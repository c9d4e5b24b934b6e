// The bake file (docs/formats.md, "Bake file"): versioned, checksummed, written atomically.
#include <algorithm>
#include <cmath>
#include <cstring>

#include "bake_checkpoint.hpp"
#include "zhskin/bake.hpp"
#include "zhskin/error.hpp"
#include "zhskin/io.hpp"

namespace zhskin {

void write_bake_settings(BinaryWriter& w, const BakeSettings& s) {
  w.put<std::int32_t>(s.frames);
  w.put<std::int32_t>(s.rays);
  w.put(s.offset_fraction);
  w.put(s.seed);
  w.put<std::int32_t>(static_cast<std::int32_t>(s.encoding));
  w.put<std::uint64_t>(s.animations.size());
  for (const auto& a : s.animations) w.put_string(a);
}

void save_bake(const std::string& path, const Bake& b) {
  BinaryWriter w;
  w.put_header(kBakeMagic, kBakeVersion);
  write_bake_settings(w, b.settings);
  write_character(w, b.character);
  std::vector<std::int32_t> joints(b.feature_spec.joints.begin(), b.feature_spec.joints.end());
  w.put_vector(joints);
  w.put<std::int32_t>(static_cast<std::int32_t>(b.feature_spec.encoding));
  w.put<std::uint64_t>(b.frames.size());
  for (const BakeFrame& f : b.frames) {
    w.put(f.animation);
    w.put(f.index);
    w.put(f.time);
  }
  w.put_vector(b.features);
  w.put_vector(b.visibility);
  w.put_vector(b.visibility_cos);
  write_checksummed_file_atomic(path, w);
}

Bake load_bake(const std::string& path) {
  const std::vector<std::uint8_t> bytes =
      read_checksummed_file(path, kBakeMagic, "zhskin bake file", kBakeVersion, kBakeVersion);
  BinaryReader body = open_checksummed_body(bytes, path);

  Bake b;
  BakeSettings& s = b.settings;
  s.frames = body.get<std::int32_t>();
  s.rays = body.get<std::int32_t>();
  s.offset_fraction = body.get<double>();
  s.seed = body.get<std::uint64_t>();
  const auto enc = body.get<std::int32_t>();
  if (enc < 0 || enc > 2) body.corrupt("unknown feature encoding " + std::to_string(enc));
  s.encoding = static_cast<FeatureEncoding>(enc);
  const auto n_anim = body.get<std::uint64_t>();
  if (n_anim > 100000) body.corrupt("absurd animation count");
  for (std::uint64_t a = 0; a < n_anim; ++a) s.animations.push_back(body.get_string(4096));
  b.character = read_character(body);
  for (const auto& a : s.animations)
    if (std::none_of(b.character.clips.begin(), b.character.clips.end(),
                                                        [&](const Clip& c) { return c.name == a; }))
      body.corrupt("baked animation '" + a + "' is not a clip of the embedded character");
  const auto joints = body.get_vector<std::int32_t>(b.character.joints.size());
  for (auto j : joints) {
    if (j < 0 || std::size_t(j) >= b.character.joints.size()) body.corrupt("feature joint index out of range");
    b.feature_spec.joints.push_back(j);
  }
  const auto fenc = body.get<std::int32_t>();
  if (fenc != enc) body.corrupt("feature encoding disagrees with the settings");
  b.feature_spec.encoding = s.encoding;
  const auto nf = body.get<std::uint64_t>();
  if (nf > body.remaining() / 16) body.truncated();
  b.frames.resize(nf);
  for (auto& f : b.frames) {
    f.animation = body.get<std::uint32_t>();
    f.index = body.get<std::uint32_t>();
    f.time = body.get<double>();
    if (f.animation >= n_anim || !std::isfinite(f.time)) body.corrupt("bad frame entry");
  }
  const std::size_t nv = b.character.vertex_count(), fw = b.feature_spec.size();
  b.features = body.get_vector<double>(nf * fw);
  b.visibility = body.get_vector<float>(nf * nv * kShCoeffs);
  b.visibility_cos = body.get_vector<float>(nf * nv * kShCoeffs);
  if (b.features.size() != nf * fw || b.visibility.size() != nf * nv * kShCoeffs ||
      b.visibility_cos.size() != nf * nv * kShCoeffs)
    body.corrupt("array sizes disagree with frames x vertices");
  if (body.remaining() != 0) body.corrupt("trailing bytes");
  for (double v : b.features)
    if (!std::isfinite(v)) body.corrupt("non-finite pose feature");
  for (float v : b.visibility)
    if (!std::isfinite(v)) body.corrupt("non-finite visibility coefficient");
  for (float v : b.visibility_cos)
    if (!std::isfinite(v)) body.corrupt("non-finite visibility coefficient");
  return b;
}

}  // namespace zhskin
