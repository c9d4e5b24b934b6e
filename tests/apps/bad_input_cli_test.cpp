// The bad-input corpus (tests/data/bad/, docs/robustness.md) through the CLI: every bad file
// is refused with one line that names the file and the problem and exit status 1, or is
// handled as documented (exit 0 and the documented warning). Damaged zhskin files are made
// at run time from a good bake / model / character, so they follow the current formats:
// truncated, bit-flipped, wrong magic, wrong version, a huge count (refused before
// allocating: run under a low address-space limit where the build allows it) and NaN
// values behind a valid checksum.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>

#include "small_pipeline.hpp"
#include "test_support.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/character_file.hpp"
#include "zhskin/runtime/procedural.hpp"
#include "zhskin/runtime/io.hpp"
#include "zhskin/runtime/model.hpp"

using namespace zhskin;
namespace fs = std::filesystem;

namespace {

#if defined(__SANITIZE_ADDRESS__)
constexpr bool kAddressSanitizer = true;  // ASan reserves terabytes: no RLIMIT_AS
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr bool kAddressSanitizer = true;
#else
constexpr bool kAddressSanitizer = false;
#endif
#else
constexpr bool kAddressSanitizer = false;
#endif

using Bytes = std::vector<std::uint8_t>;

std::string bad(const std::string& name) { return zhskin::test::source_dir() + "/tests/data/bad/" + name; }
std::string tmp(const std::string& name) { return zhskin::test::temp_dir() + "/" + name; }

Bytes read_bytes(const std::string& path) { return read_file(path); }
void write_bytes(const std::string& path, const Bytes& b) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}
// Recomputes the trailing FNV-1a of a checksummed file (bake, model) after an edit.
void fix_checksum(Bytes& b) {
  const std::uint64_t sum = fnv1a64(b.data(), b.size() - 8);
  std::memcpy(b.data() + b.size() - 8, &sum, 8);
}
template <class T>
void poke(Bytes& b, std::size_t at, T v) {
  ASSERT_LE(at + sizeof(T), b.size());
  std::memcpy(b.data() + at, &v, sizeof(T));
}

std::size_t character_bytes(const Character& c) {
  BinaryWriter w;
  write_character(w, c);
  return w.bytes().size();
}

using Good = zhskin::test::SmallPipeline;
const Good& good() { return zhskin::test::small_pipeline(); }

struct Outcome {
  int status;
  std::string output;
};

Outcome cli(const std::string& args, const std::string& limits = "") {
  // limits: shell ulimit commands run first (e.g. "ulimit -v 1000000"), SIGXFSZ ignored.
  std::string cmd = zhskin::test::cli_path() + " " + args;
  if (!limits.empty()) cmd = "sh -c \"trap '' XFSZ; " + limits + "; exec " + cmd + "\"";
  const auto r = zhskin::test::run_command(cmd);
  return {r.status, r.output};
}

// One line, exit 1, naming the file and containing `problem`.
void expect_refused(const Outcome& o, const std::string& file, const std::string& problem) {
  EXPECT_EQ(o.status, 1) << o.output;
  EXPECT_EQ(std::count(o.output.begin(), o.output.end(), '\n'), 1) << "not one line: " << o.output;
  EXPECT_NE(o.output.find(fs::path(file).filename().string()), std::string::npos) << "file not named: " << o.output;
  EXPECT_NE(o.output.find(problem), std::string::npos) << "expected '" << problem << "' in: " << o.output;
  EXPECT_LT(o.output.size(), 600u) << "an error line this long is not readable";
}

// A skinned strip whose skinning bone sits at the end of a chain `depth` frames deep
// (DirectX .x text; tests/data/bad/skinned_ok.x is the same with depth 1).
std::string deep_skeleton_x(int depth) {
  const std::string I = "1.0,0.0,0.0,0.0,0.0,1.0,0.0,0.0,0.0,0.0,1.0,0.0,0.0,0.0,0.0,1.0;;";
  std::string s = "xof 0303txt 0032\nFrame Root {\n FrameTransformMatrix { " + I + " }\n";
  for (int d = 0; d <= depth; ++d) s += "Frame Bone" + std::to_string(d) + " {\nFrameTransformMatrix { " + I + " }\n";
  for (int d = 0; d <= depth; ++d) s += "}\n";
  s += " Frame Body {\n  FrameTransformMatrix { " + I + " }\n  Mesh Body {\n   4;\n"
       "   0.0;0.0;0.0;,\n   1.0;0.0;0.0;,\n   1.0;1.0;0.0;,\n   0.0;1.0;0.0;;\n"
       "   2;\n   3;0,1,2;,\n   3;0,2,3;;\n"
       "   MeshNormals {\n    1;\n    0.0;0.0;1.0;;\n    2;\n    3;0,0,0;,\n    3;0,0,0;;\n   }\n"
       "   SkinWeights {\n    \"Bone" + std::to_string(depth) + "\";\n    4;\n    0,1,2,3;\n"
       "    1.0,1.0,1.0,1.0;\n    " + I + "\n   }\n  }\n }\n}\n";
  return s;
}

}  // namespace

// ---- meshes (zhskin info / bake) ---------------------------------------------

TEST(BadMesh, BaselineSkinnedFileImports) {
  // The variants below differ from this file in one respect each.
  const auto o = cli("info " + bad("skinned_ok.x"));
  EXPECT_EQ(o.status, 0) << o.output;
  EXPECT_NE(o.output.find("warnings:    0"), std::string::npos) << o.output;
}

TEST(BadMesh, NoTriangles) {
  expect_refused(cli("info " + bad("no_triangles.obj")), "no_triangles.obj", "No meshes remaining");
}

TEST(BadMesh, NanPositions) {
  expect_refused(cli("info " + bad("nan_position.obj")), "nan_position.obj", "non-finite position");
}

TEST(BadMesh, OnlyDegenerateTriangles) {
  expect_refused(cli("info " + bad("degenerate_triangles.obj")), "degenerate_triangles.obj",
                 "no triangles (after dropping 3 degenerate ones)");
}

TEST(BadMesh, BoneWithoutWeightsIsHandled) {
  // Documented: a bone that weights no vertex moves nothing; its joint and track are dropped.
  const auto o = cli("info " + bad("bone_without_weights.x"));
  EXPECT_EQ(o.status, 0) << o.output;
  EXPECT_NE(o.output.find("joints:      3"), std::string::npos) << o.output;
}

TEST(BadMesh, WeightsNotSummingToOneAreRenormalised) {
  const auto o = cli("info " + bad("weights_not_one.x"));
  EXPECT_EQ(o.status, 0) << o.output;
  EXPECT_NE(o.output.find("weights not summing to 1 (worst off by 0.5): renormalised"), std::string::npos) << o.output;
}

TEST(BadMesh, SkeletonDeeperThanSaneIsRefused) {
  // The chain Root, Bone0, ..., BoneN puts BoneN at depth N + 1.
  const std::string ok = tmp("depth1000.x"), deep = tmp("depth1001.x"), abyss = tmp("depth100001.x");
  std::ofstream(ok) << deep_skeleton_x(999);       // the limit
  std::ofstream(deep) << deep_skeleton_x(1000);    // one more
  std::ofstream(abyss) << deep_skeleton_x(100000);  // overflowed assimp's recursion on an 8 MB stack
  auto o = cli("info " + ok);
  EXPECT_EQ(o.status, 0) << o.output.substr(0, 400);
  expect_refused(cli("info " + deep), "depth1001.x", "node hierarchy is deeper than 1000 levels");
  expect_refused(cli("info " + abyss), "depth100001.x", "node hierarchy is deeper than 1000 levels");
}

TEST(BadMesh, ZeroDurationAnimationBakesOneFrame) {
  // Documented (bake.hpp): a zero-duration clip is sampled once, at t = 0.
  const auto o = cli("bake " + bad("zero_duration.x") + " --frames 8 --rays 32 --augment none --threads 1 -o " + tmp("zd.zhbake"));
  EXPECT_EQ(o.status, 0) << o.output;
  EXPECT_NE(o.output.find(": 1 frames"), std::string::npos) << o.output;
  EXPECT_EQ(load_bake(tmp("zd.zhbake")).frame_count(), 1u);
}

TEST(BadMesh, ZeroTicksPerSecondUsesTheDefault) {
  const auto o = cli("info " + bad("zero_ticks_per_second.x"));
  EXPECT_EQ(o.status, 0) << o.output;
  EXPECT_NE(o.output.find("has ticks per second 0; using 25"), std::string::npos) << o.output;
}

TEST(BadMesh, CrashInsideAssimpIsContained) {
  // Found by fuzz_import: assimp 5.2.5's MD5 loader dereferences null on this file. The
  // import runs in a child process, so the CLI reports it instead of dying.
  const std::string f = bad("fuzz/assimp_crash/md5_null_read.md5mesh");
  Outcome o = cli("info " + f);
  if (kAddressSanitizer) {
    // Under ASan the child prints its own crash report first; our error is the last line.
    const auto cut = o.output.rfind('\n', o.output.size() >= 2 ? o.output.size() - 2 : 0);
    if (cut != std::string::npos) o.output = o.output.substr(cut + 1);
  }
  expect_refused(o, "md5_null_read.md5mesh", "the importer (assimp) crashed on this file");
}

// ---- environment maps (zhskin light) -------------------------------------------

TEST(BadEnvironment, Empty) { expect_refused(cli("light " + bad("empty.exr")), "empty.exr", "not an OpenEXR image (file too short)"); }

TEST(BadEnvironment, NotFloat) {
  expect_refused(cli("light " + bad("eight_bit.png")), "eight_bit.png", "not a floating-point");
  expect_refused(cli("light " + bad("eight_bit_named.hdr")), "eight_bit_named.hdr", "not a floating-point");
}

TEST(BadEnvironment, AbsurdSizeRefusedFromTheHeader) {
  // 100000 x 100000 texels declared by a 1.6 KB file; and 16 x 2^30 + 1.
  const std::string limits = kAddressSanitizer ? "" : "ulimit -v 4000000";
  expect_refused(cli("light " + bad("absurd_size.exr"), limits), "absurd_size.exr", "absurdly large (100000x100000");
  expect_refused(cli("light " + bad("absurd_height.exr"), limits), "absurd_height.exr", "absurdly large");
}

TEST(BadEnvironment, AttributeLargerThanTheFile) {
  // Found by fuzz_environment: an EXR header attribute claiming ~1 GB in a 157-byte file made
  // OpenEXR allocate and clear it (a 10 s timeout under ASan). Now refused from the header walk.
  const std::string f = tmp("huge_attribute.exr");
  const Bytes b = read_bytes(bad("fuzz/fuzz_environment/huge_attribute_timeout"));
  write_bytes(f, Bytes(b.begin() + 1, b.end()));  // the harness's first byte picks .exr
  expect_refused(cli("light " + f), "huge_attribute.exr", "corrupt OpenEXR header");
}

TEST(BadEnvironment, Missing) {
  expect_refused(cli("light " + tmp("nowhere.exr")), "nowhere.exr", "does not exist");
}

// ---- bake files (zhskin fit) -----------------------------------------------------

class BadBake : public ::testing::Test {
 protected:
  void SetUp() override {
    bytes = read_bytes(good().bake);
    bake = load_bake(good().bake);
  }
  Outcome fit(const Bytes& b, const std::string& name, const std::string& limits = "") {
    write_bytes(tmp(name), b);
    const auto o = cli("fit " + tmp(name) + " --holdout every:4 -o " + tmp(name + ".zhmodel"), limits);
    EXPECT_FALSE(fs::exists(tmp(name + ".zhmodel"))) << "a model was written from a bad bake";
    return o;
  }
  Bytes bytes;
  Bake bake;
};

TEST_F(BadBake, Truncated) {
  Bytes b(bytes.begin(), bytes.begin() + bytes.size() / 2);
  expect_refused(fit(b, "truncated.zhbake"), "truncated.zhbake", "checksum mismatch");
  b.resize(10);
  expect_refused(fit(b, "stub.zhbake"), "stub.zhbake", "too short for a header");
}

TEST_F(BadBake, BitFlipped) {
  Bytes b = bytes;
  b[b.size() / 3] ^= 0x10;
  expect_refused(fit(b, "flipped.zhbake"), "flipped.zhbake", "checksum mismatch");
}

TEST_F(BadBake, WrongMagic) {
  Bytes b = bytes;
  b[3] = 'X';
  expect_refused(fit(b, "magic.zhbake"), "magic.zhbake", "not a zhskin bake file (wrong magic)");
}

TEST_F(BadBake, WrongVersion) {
  Bytes b = bytes;
  poke<std::uint32_t>(b, 8, 7);
  fix_checksum(b);
  expect_refused(fit(b, "version.zhbake"), "version.zhbake", "version 7 is not supported");
}

TEST_F(BadBake, HugeDimensionsRefusedBeforeAllocating) {
  const std::string limits = kAddressSanitizer ? "" : "ulimit -v 3000000";
  // The cosine-weighted block's count (the last array): 2^60 floats.
  const std::size_t n = bake.visibility_cos.size();
  Bytes b = bytes;
  poke<std::uint64_t>(b, b.size() - 8 - 4 * n - 8, std::uint64_t(1) << 60);
  fix_checksum(b);
  expect_refused(fit(b, "huge_array.zhbake", limits), "huge_array.zhbake", "exceeds limit");
  // The embedded character's vertex count: 2^26 (the format's limit; 2.4 GB of positions,
  // normals, tangents had the reader trusted it) in a file of a few KB.
  const std::size_t ch = std::search(bytes.begin(), bytes.end(), kCharacterMagic, kCharacterMagic + 8) - bytes.begin();
  std::uint64_t name_len;
  std::memcpy(&name_len, bytes.data() + ch + 12, 8);
  b = bytes;
  poke<std::uint64_t>(b, ch + 12 + 8 + name_len, std::uint64_t(1) << 26);
  fix_checksum(b);
  expect_refused(fit(b, "huge_vertices.zhbake", limits), "huge_vertices.zhbake", "truncated file");
  // The frame count: 2^62 frames.
  // Layout (docs/formats.md, bake v2): frame count, 28 bytes per frame, the stored poses
  // (10 doubles per joint and frame), features, the two visibility arrays, the checksum.
  const std::size_t pose_doubles = bake.frames.size() * bake.character.joints.size() * 10;
  const std::size_t frames_at = bytes.size() - 8 - (8 + 4 * n) * 2 - (8 + 8 * bake.features.size()) -
                                (8 + 8 * pose_doubles) - bake.frames.size() * 28 - 8;
  b = bytes;
  ASSERT_EQ(*reinterpret_cast<const std::uint64_t*>(b.data() + frames_at), bake.frames.size());
  poke<std::uint64_t>(b, frames_at, std::uint64_t(1) << 62);
  fix_checksum(b);
  expect_refused(fit(b, "huge_frames.zhbake", limits), "huge_frames.zhbake", "truncated file");
}

TEST_F(BadBake, NanFilledBehindAValidChecksum) {
  const std::size_t n = bake.visibility_cos.size();
  Bytes b = bytes;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (std::size_t i = 0; i < n; ++i) poke(b, b.size() - 8 - 4 * n + 4 * i, nan);
  fix_checksum(b);
  expect_refused(fit(b, "nan.zhbake"), "nan.zhbake", "non-finite visibility coefficient");
}

// ---- model files (zhskin shade) ----------------------------------------------------

class BadModel : public ::testing::Test {
 protected:
  void SetUp() override {
    bytes = read_bytes(good().model);
    model = load_model(good().model);
    // Byte offset of the coefficient array's count (docs/formats.md, "Model file").
    coef_at = 12 + character_bytes(model.character) + 8 + 4 * model.feature_spec.joints.size() + 16 + 8 +
              4 * model.feature_offsets.size() + 8 + 2 * model.feature_index.size() + 4;  // + storage (v4)
  }
  Outcome shade(const Bytes& b, const std::string& name, const std::string& limits = "") {
    write_bytes(tmp(name), b);
    return cli("shade " + tmp(name) + " --time 0 -o " + tmp(name + ".csv"), limits);
  }
  Bytes bytes;
  PoseModel model;
  std::size_t coef_at = 0;
};

TEST_F(BadModel, Truncated) {
  Bytes b(bytes.begin(), bytes.end() - 100);
  expect_refused(shade(b, "truncated.zhmodel"), "truncated.zhmodel", "checksum mismatch");
}

TEST_F(BadModel, BitFlipped) {
  Bytes b = bytes;
  b[b.size() - 20] ^= 0x01;
  expect_refused(shade(b, "flipped.zhmodel"), "flipped.zhmodel", "checksum mismatch");
  EXPECT_FALSE(fs::exists(tmp("flipped.zhmodel.csv")));
}

TEST_F(BadModel, WrongMagic) {
  Bytes b = bytes;
  b[0] = 'z';
  expect_refused(shade(b, "magic.zhmodel"), "magic.zhmodel", "not a zhskin model file (wrong magic)");
}

TEST_F(BadModel, WrongVersion) {
  Bytes b = bytes;
  poke<std::uint32_t>(b, 8, 99);
  fix_checksum(b);
  expect_refused(shade(b, "version.zhmodel"), "version.zhmodel", "version 99 is not supported");
}

TEST_F(BadModel, HugeDimensionsRefusedBeforeAllocating) {
  const std::string limits = kAddressSanitizer ? "" : "ulimit -v 3000000";
  Bytes b = bytes;
  ASSERT_EQ(*reinterpret_cast<const std::uint64_t*>(b.data() + coef_at), model.coefficients.size());
  poke<std::uint64_t>(b, coef_at, std::uint64_t(1) << 40);  // 4 TB of coefficients
  fix_checksum(b);
  expect_refused(shade(b, "huge.zhmodel", limits), "huge.zhmodel", "truncated file");
}

TEST_F(BadModel, NanFilledBehindAValidChecksum) {
  Bytes b = bytes;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const std::uint16_t half_nan = 0x7E00;  // the model file may hold float16 coefficients
  if (model.storage == CoefficientStorage::i8) {  // int8 values cannot be NaN: the scales after them
    const std::size_t scales_at = coef_at + 8 + model.coefficients.size();
    const std::uint64_t scales = *reinterpret_cast<const std::uint64_t*>(b.data() + scales_at);
    ASSERT_EQ(scales, model.coefficient_scales.size());
    for (std::size_t i = 0; i < scales; ++i) poke(b, scales_at + 8 + 4 * i, nan);
    fix_checksum(b);
    expect_refused(shade(b, "nan.zhmodel"), "nan.zhmodel", "i8 coefficient scale negative or not finite");
    return;
  }
  for (std::size_t i = 0; i < model.coefficients.size(); ++i) {
    if (model.storage == CoefficientStorage::f16) poke(b, coef_at + 8 + 2 * i, half_nan);
    else poke(b, coef_at + 8 + 4 * i, nan);
  }
  fix_checksum(b);
  expect_refused(shade(b, "nan.zhmodel"), "nan.zhmodel", "non-finite coefficient");
}

// ---- runtime character files (zhskin info) -------------------------------------------

class BadCharacter : public ::testing::Test {
 protected:
  void SetUp() override { bytes = read_bytes(good().character); }
  Outcome info(const Bytes& b, const std::string& name, const std::string& limits = "") {
    write_bytes(tmp(name), b);
    return cli("info " + tmp(name), limits);
  }
  Bytes bytes;
};

TEST_F(BadCharacter, Truncated) {
  Bytes b(bytes.begin(), bytes.end() - 7);
  expect_refused(info(b, "truncated.zhchar"), "truncated.zhchar", "truncated file");
}

TEST_F(BadCharacter, BitFlippedCount) {
  // No checksum in a character file: a flip in a value is caught by validation (see
  // NanPosition), a flip in a count by the limits and the bytes left.
  std::uint64_t name_len;
  std::memcpy(&name_len, bytes.data() + 12, 8);
  Bytes b = bytes;
  b[12 + 8 + name_len + 5] ^= 0x01;  // the vertex count + 2^40
  expect_refused(info(b, "flipped.zhchar"), "flipped.zhchar", "exceeds limit");
}

TEST_F(BadCharacter, WrongMagicIsNotTakenForACharacter) {
  // Without the magic the file is handed to assimp, which knows no such format.
  Bytes b = bytes;
  b[2] = 'x';
  expect_refused(info(b, "magic.zhchar"), "magic.zhchar", "cannot import");
}

TEST_F(BadCharacter, WrongVersion) {
  Bytes b = bytes;
  poke<std::uint32_t>(b, 8, 9);
  expect_refused(info(b, "version.zhchar"), "version.zhchar", "character file version 9 is not supported");
}

TEST_F(BadCharacter, NanPosition) {
  std::uint64_t name_len;
  std::memcpy(&name_len, bytes.data() + 12, 8);
  Bytes b = bytes;
  poke(b, 12 + 8 + name_len + 8 + 4, std::numeric_limits<float>::quiet_NaN());
  expect_refused(info(b, "nan.zhchar"), "nan.zhchar", "vertex 0 has a non-finite position");
}

// ---- inputs that are not files (issue 27) ---------------------------------------------------
//
// Every file argument of every command, given a directory, a named pipe, a dangling symbolic
// link or a symbolic link loop: one line naming it and saying what it is, exit status 1,
// within a second. Each run is killed after 10 s (`timeout`), so a command that waits on a
// pipe for a writer fails the test instead of hanging it.

namespace {

struct NotAFile {
  const char* kind;
  const char* problem;  // what the error line must say
};
constexpr NotAFile kNotFiles[] = {
    {"directory", "not a regular file (a directory)"},
    {"pipe", "not a regular file (a named pipe)"},
    {"dangling", "does not exist (a dangling symbolic link)"},
    {"loop", "cannot open: a symbolic link loop"},
};

// Makes `path` a thing of that kind; returns path.
std::string make_not_a_file(const std::string& kind, const std::string& path) {
  std::error_code ec;
  fs::remove_all(path, ec);
  if (kind == std::string("directory")) fs::create_directories(path);
  if (kind == std::string("pipe")) EXPECT_EQ(::mkfifo(path.c_str(), 0644), 0) << path;
  if (kind == std::string("dangling")) fs::create_symlink(path + ".nowhere", path);
  if (kind == std::string("loop")) {  // path -> path.2 -> path
    fs::remove(path + ".2", ec);
    fs::create_symlink(fs::path(path).filename().string() + ".2", path);
    fs::create_symlink(fs::path(path).filename(), path + ".2");
  }
  return path;
}

struct Timed {
  Outcome outcome;
  double seconds;
};
Timed timed_cli(const std::string& args, const std::string& env = "") {
  const auto t0 = std::chrono::steady_clock::now();
  const auto r = zhskin::test::run_command(env + "timeout -k 2 10 " + zhskin::test::cli_path() + " " + args);
  return {{r.status, r.output}, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()};
}

// One file argument of one command: `args` with {} where the file goes, `ext` the file's
// extension (the readers dispatch on it: .exr, .fbx, ...), env: variables set for the run.
struct FileArgument {
  std::string args, ext, env;
};

std::vector<FileArgument> file_arguments() {
  const Good& g = good();
  const std::string out = tmp("notfile_out");
  fs::create_directories(out);
  // A display that is not there: `zhskin view` reads its files before it opens a window.
  const std::string no_display = "DISPLAY=:4099 ";
  return {
      {"light {}", ".exr", ""},
      {"info {}", ".fbx", ""},
      {"info {}", ".zhchar", ""},
      {"bake {} --frames 8 --rays 64 --augment none --threads 1 -o " + out + "/b.zhbake", ".fbx", ""},
      {"bake --batch {}", ".json", ""},
      {"ambient {} -o " + out + "/a.png", ".zhbake", ""},
      {"fit {} --holdout every:4 -o " + out + "/m.zhmodel", ".zhbake", ""},
      {"eval {} --bake " + g.bake, ".zhmodel", ""},
      {"eval " + g.model + " --bake {}", ".zhbake", ""},
      {"eval " + g.model + " --bake " + g.bake + " --env {}", ".exr", ""},
      {"shade {} --time 0 -o " + out + "/s.csv", ".zhmodel", ""},
      {"shade " + g.model + " --time 0 --env {} -o " + out + "/s.csv", ".exr", ""},
      {"shade " + g.model + " --time 0 --brdf kernel:{} -o " + out + "/s.csv", ".txt", ""},
      {"bench {} --seconds 0.01", ".zhmodel", ""},
      {"bench " + g.model + " --seconds 0.01 --env {}", ".exr", ""},
      {"render {} -o " + out + "/r.png", ".zhmodel", ""},
      {"render " + g.model + " --env {} -o " + out + "/r.png", ".exr", ""},
      {"render " + g.model + " --brdf kernel:{} -o " + out + "/r.png", ".txt", ""},
      {"view {}", ".zhmodel", no_display},
      {"view " + g.model + " --env {}", ".exr", no_display},
      {"view " + g.model + " --brdf kernel:{}", ".txt", no_display},
      {"demo --character {} --out " + out + "/demo", ".fbx", ""},
      {"demo --character " + g.character + " --env {} --out " + out + "/demo", ".exr", ""},
  };
}

std::string substitute(std::string args, const std::string& file) {
  const auto at = args.find("{}");
  return args.replace(at, 2, file);
}

}  // namespace

TEST(NotAFile, EveryFileArgumentOfEveryCommand) {
  const auto arguments = file_arguments();
  double slowest = 0;
  std::string slowest_case;
  for (const auto& nf : kNotFiles)
    for (std::size_t i = 0; i < arguments.size(); ++i) {
      const FileArgument& a = arguments[i];
      const std::string file = make_not_a_file(nf.kind, tmp(std::string("notfile_") + nf.kind + "_" +
                                                            std::to_string(i) + a.ext));
      const std::string args = substitute(a.args, file);
      SCOPED_TRACE(std::string(nf.kind) + ": zhskin " + args);
      Timed t = timed_cli(args, a.env);
      // The limit is one second; a loaded machine (2 shared cores) can stall a run once, so
      // a case over it runs again and fails only if it is slow twice.
      if (t.seconds >= 1.0) t = timed_cli(args, a.env);
      EXPECT_NE(t.outcome.status, 124) << "killed after 10 s: the command waited on the " << nf.kind;
      expect_refused(t.outcome, file, nf.problem);
      EXPECT_NE(t.outcome.output.find(file + ": " + nf.problem), std::string::npos) << t.outcome.output;
      EXPECT_LT(t.seconds, kAddressSanitizer ? 10.0 : 1.0);
      if (t.seconds > slowest) slowest = t.seconds, slowest_case = args;
    }
  std::printf("slowest refusal: %.3f s (zhskin %s)\n", slowest, slowest_case.c_str());
}

TEST(NotAFile, JobOfABatchFile) {
  // A job whose character is not a file fails on its own line; the others still run.
  for (const auto& nf : kNotFiles) {
    const std::string file = make_not_a_file(nf.kind, tmp(std::string("notfile_job_") + nf.kind + ".fbx"));
    const std::string jobs = tmp(std::string("notfile_jobs_") + nf.kind + ".json");
    std::ofstream(jobs) << "{\"settings\": {\"frames\": 2, \"rays\": 32}, \"jobs\": [{\"character\": \"" << file
                        << "\", \"output\": \"" << tmp("notfile_job.zhbake") << "\"}]}";
    SCOPED_TRACE(nf.kind);
    const Timed t = timed_cli("bake --batch " + jobs);
    EXPECT_EQ(t.outcome.status, 1) << t.outcome.output;
    EXPECT_NE(t.outcome.output.find("batch [1/1]: " + file + ": " + nf.problem), std::string::npos) << t.outcome.output;
    EXPECT_LT(t.seconds, kAddressSanitizer ? 10.0 : 2.0);
  }
}

TEST(NotAFile, CheckpointOfAResumedBake) {
  // `bake --resume -o OUT` reads OUT.partial when there is one.
  for (const auto& nf : kNotFiles) {
    const std::string out = tmp(std::string("notfile_resume_") + nf.kind + ".zhbake");
    const std::string partial = make_not_a_file(nf.kind, out + ".partial");
    SCOPED_TRACE(nf.kind);
    const Timed t = timed_cli("bake " + good().character + " --frames 8 --rays 64 --augment none --threads 1 --resume -o " + out);
    expect_refused(t.outcome, partial, nf.problem);
    EXPECT_FALSE(fs::exists(out));
  }
}

// ---- failed writes: a full disk is reported, not ignored ---------------------------------

TEST(FailedWrite, FileSizeLimitIsReportedAndLeavesNothing) {
  // RLIMIT_FSIZE with SIGXFSZ ignored: write() fails with EFBIG, as on a full disk.
  const std::string dir = tmp("fsize");
  fs::create_directories(dir);
  auto o = cli("bake " + good().character + " --frames 8 --rays 64 --augment none --threads 1 -o " + dir + "/b.zhbake", "ulimit -f 4");
  expect_refused(o, "b.zhbake", "File too large");
  o = cli("fit " + good().bake + " --holdout every:4 --threads 1 -o " + dir + "/m.zhmodel", "ulimit -f 2");
  expect_refused(o, "m.zhmodel", "write failed: File too large");
  o = cli("shade " + good().model + " --time 0 -o " + dir + "/s.csv", "ulimit -f 1");
  expect_refused(o, "s.csv", "File too large");
  for (const auto& e : fs::directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos) << "temporary left: " << e.path();
  EXPECT_FALSE(fs::exists(dir + "/m.zhmodel"));
  EXPECT_FALSE(fs::exists(dir + "/s.csv"));
}
