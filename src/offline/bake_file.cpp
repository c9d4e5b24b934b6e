// The bake file (docs/formats.md, "Bake file"): versioned, checksummed, written atomically.
#include <algorithm>
#include <cmath>
#include <cstring>

#include "bake_checkpoint.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/holdout.hpp"
#include "zhskin/runtime/io.hpp"
#include "zhskin/runtime/character_file.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/pose_features.hpp"

namespace zhskin {

void write_bake_settings(BinaryWriter& w, const BakeSettings& s) {
  w.put<std::int32_t>(s.frames);
  w.put<std::int32_t>(s.rays);
  w.put(s.offset_fraction);
  w.put(s.seed);
  w.put<std::int32_t>(static_cast<std::int32_t>(s.encoding));
  w.put<std::uint64_t>(s.animations.size());
  for (const auto& a : s.animations) w.put_string(a);
  w.put_string(s.augment.spec());  // version 2
  w.put<std::int32_t>(s.augment_rays);  // version 3
  w.put_string(s.holdout);
}

std::uint64_t fingerprint(const BakeSettings& s) {
  // A field added to BakeSettings or BakeAugment changes these sizes: put it in the fingerprint
  // (and in tests/offline/fingerprint_test.cpp), then update them.
  static_assert(sizeof(BakeSettings) == 136, "BakeSettings changed: fingerprint the new field");
  static_assert(sizeof(BakeAugment) == 40, "BakeAugment changed: fingerprint the new field");
  BinaryWriter w;
  w.put_string("BakeSettings 1");
  write_bake_settings(w, s);  // what the bake file stores, then the augmentation's numbers exactly
  const BakeAugment& a = s.augment;
  w.put(a.blend), w.put(a.mix), w.put(a.perturb), w.put(a.shuffle), w.put(a.box), w.put(a.mix_extend);
  w.put(a.perturb_radians);
  return fnv1a64(w.bytes().data(), w.bytes().size());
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
    w.put(static_cast<std::uint32_t>(f.kind));
    w.put(f.source[0]);
    w.put(f.source[1]);
  }
  // Every baked pose: per frame, per joint translation (3), rotation (w x y z), scale (3).
  if (b.poses.size() != b.frames.size()) fail(ErrorKind::bad_argument, "save_bake", "the bake has no stored pose for every frame");
  std::vector<double> poses;
  poses.reserve(b.frames.size() * b.character.joints.size() * 10);
  for (const Pose& p : b.poses) {
    if (p.size() != b.character.joints.size()) fail(ErrorKind::bad_argument, "save_bake", "a stored pose has the wrong joint count");
    for (const Transform& t : p) {
      const double v[10] = {t.translation.x(), t.translation.y(), t.translation.z(), t.rotation.w(), t.rotation.x(),
                            t.rotation.y(), t.rotation.z(), t.scale.x(), t.scale.y(), t.scale.z()};
      poses.insert(poses.end(), v, v + 10);
    }
  }
  w.put_vector(poses);
  w.put_vector(b.features);
  if (b.visibility_cos.size() != cos_frames(b) * b.vertex_count() * kShCoeffs)
    fail(ErrorKind::bad_argument, "save_bake", "the cosine-weighted visibility does not cover exactly the frames before the first synthetic pose");
  // The two visibility arrays (all but a few MB of the file) straight from the bake: no copy of
  // them in memory (a 40,000-vertex bake's are gigabytes).
  ChecksummedOutput out(path);
  out.write(w);
  out.write_vector(b.visibility);
  out.write_vector(b.visibility_cos);
  out.commit();
}

namespace {

// Everything of a bake file up to its visibility arrays, parsed from the reader over the file's
// head; returns the position where the visibility arrays start.
std::size_t read_bake_head(BinaryReader& body, std::uint32_t version, Bake& b) {
  BakeSettings& s = b.settings;
  s.frames = body.get<std::int32_t>();
  s.rays = body.get<std::int32_t>();
  s.offset_fraction = body.get<double>();
  s.seed = body.get<std::uint64_t>();
  const auto enc = body.get<std::int32_t>();
  if (enc < 0 || enc > 3) body.corrupt("unknown feature encoding " + std::to_string(enc));
  s.encoding = static_cast<FeatureEncoding>(enc);
  const auto n_anim = body.get<std::uint64_t>();
  if (n_anim > 100000) body.corrupt("absurd animation count");
  for (std::uint64_t a = 0; a < n_anim; ++a) s.animations.push_back(body.get_string(4096));
  if (version >= 2) {
    try {
      s.augment = parse_bake_augment(body.get_string(4096));
    } catch (const Error& e) {
      body.corrupt(std::string("bad augmentation spec: ") + e.what());
    }
  }
  if (version >= 3) {
    s.augment_rays = body.get<std::int32_t>();
    if (s.augment_rays != 0 && (s.augment_rays < 2 || s.augment_rays % 2 != 0 || s.augment_rays > (1 << 20)))
      body.corrupt("bad synthetic-pose ray count");
    s.holdout = body.get_string(4096);
    std::string canonical;
    try {
      canonical = HoldoutSpec::parse(s.holdout).str();
    } catch (const Error& e) {
      body.corrupt(std::string("bad hold-out spec: ") + e.what());
    }
    if (canonical != s.holdout) body.corrupt("hold-out spec '" + s.holdout + "' is not canonical");
  } else {
    s.holdout = "";  // unknown: synthetic poses (blend, mix, perturb) are split by their sources
  }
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
  for (std::uint64_t i = 0; i < nf; ++i) {
    BakeFrame& f = b.frames[i];
    f.animation = body.get<std::uint32_t>();
    f.index = body.get<std::uint32_t>();
    f.time = body.get<double>();
    if (f.animation >= n_anim || !std::isfinite(f.time)) body.corrupt("bad frame entry");
    if (version >= 2) {
      const auto kind = body.get<std::uint32_t>();
      const auto last = version >= 3 ? BakePoseKind::box : BakePoseKind::perturb;
      if (kind > static_cast<std::uint32_t>(last) || kind == static_cast<std::uint32_t>(BakePoseKind::heldout_perturb))
        body.corrupt("bad frame kind " + std::to_string(kind));
      f.kind = static_cast<BakePoseKind>(kind);
      f.source[0] = body.get<std::uint32_t>();
      f.source[1] = body.get<std::uint32_t>();
      for (std::uint32_t src : f.source)
        if (!f.is_clip() && (src >= i || !b.frames[src].is_clip())) body.corrupt("augmented frame with a bad source");
    }
  }
  const std::size_t nj = b.character.joints.size();
  if (version >= 2) {
    const auto poses = body.get_vector<double>(nf * nj * 10);
    if (poses.size() != nf * nj * 10) body.corrupt("pose array size disagrees with frames x joints");
    for (double v : poses)
      if (!std::isfinite(v)) body.corrupt("non-finite stored pose");
    b.poses.resize(nf, Pose(nj));
    for (std::size_t f = 0; f < nf; ++f)
      for (std::size_t j = 0; j < nj; ++j) {
        const double* v = &poses[(f * nj + j) * 10];
        Transform& t = b.poses[f][j];
        t.translation = {v[0], v[1], v[2]};
        t.rotation = Quat(v[3], v[4], v[5], v[6]);
        t.scale = {v[7], v[8], v[9]};
        if (std::abs(t.rotation.norm() - 1.0) > 1e-6) body.corrupt("stored pose rotation is not a unit quaternion");
      }
  } else {  // version 1: clip frames only, sampled again
    for (std::size_t f = 0; f < nf; ++f)
      b.poses.push_back(sample_clip(b.character, b.character.clip(b.animation_of(f)), b.frames[f].time));
  }
  const std::size_t fw = b.feature_spec.size();
  b.features = body.get_vector<double>(nf * fw);
  if (b.features.size() != nf * fw) body.corrupt("array sizes disagree with frames x vertices");
  for (double v : b.features)
    if (!std::isfinite(v)) body.corrupt("non-finite pose feature");
  return body.position();
}

}  // namespace

Bake load_bake(const std::string& path) {
  // The head (settings, character, frames, poses, features: megabytes) is parsed in memory, the
  // visibility arrays read straight into the bake, so that loading holds one copy of them.
  ChecksummedInput in(path, kBakeMagic, "zhskin bake file", 1, kBakeVersion);
  Bake b;
  try {
    std::size_t at = 0;
    for (std::size_t n = std::size_t(64) << 20;; n *= 4) {  // a head larger than 64 MB: read more
      BinaryReader body = in.head(n);
      try {
        b = Bake{};
        at = read_bake_head(body, in.version(), b);
        break;
      } catch (const Error&) {
        if (n >= in.body_bytes()) throw;  // the whole file was there: the error is the file's
      }
    }
    in.continue_at(at);
    const std::size_t nf = b.frame_count(), nv = b.character.vertex_count();
    b.visibility = in.get_vector<float>(nf * nv * kShCoeffs);
    // Version 3: the cosine-weighted visibility of the frames before the first synthetic pose.
    b.visibility_cos = in.get_vector<float>((in.version() >= 3 ? cos_frames(b) : nf) * nv * kShCoeffs);
    in.finish();
  } catch (const Error&) {
    // A damaged file is reported as such, whatever its parse met first (as when the checksum
    // was checked before parsing).
    if (!in.checksum_matches()) fail(path, "corrupt file: checksum mismatch (the file is truncated or damaged)");
    throw;
  }
  for (float v : b.visibility)
    if (!std::isfinite(v)) fail(path, "corrupt file: non-finite visibility coefficient");
  for (float v : b.visibility_cos)
    if (!std::isfinite(v)) fail(path, "corrupt file: non-finite visibility coefficient");
  return b;
}

}  // namespace zhskin
