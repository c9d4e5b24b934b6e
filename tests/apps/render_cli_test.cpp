// `zhskin render` on a baked and fitted tube: single images, sequences (and the .mp4),
// --compare (its zhskin panel must be nearer the ray-traced panel than the unshadowed one
// is, in the printed numbers and in the pixels), the software fall-back, and bad input.
#include <gtest/gtest.h>

#define STB_IMAGE_STATIC
#define STB_IMAGE_IMPLEMENTATION
#include <stb/stb_image.h>
#include <tinyexr.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <regex>

#include "fitted_tube.hpp"
#include "test_support.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/offline/fit.hpp"
#include "zhskin/runtime/image.hpp"
#include "zhskin/runtime/lighting.hpp"
#include "zhskin/runtime/model.hpp"
#include "zhskin/runtime/software_render.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/procedural.hpp"

using namespace zhskin;
using zhskin::test::cli_path;
using zhskin::test::run_command;

namespace {

namespace fs = std::filesystem;

std::string shq(const std::string& s) { return "'" + s + "'"; }

const std::string& tube_model_path() { return zhskin::test::fitted_tube_model_path(); }

const std::string kCamera = "--camera 1.2,-2.2,0.9,0,-0.2,0.45 --up z";

ImageRGB8 read_png(const std::string& path) {
  int w = 0, h = 0, n = 0;
  unsigned char* data = stbi_load(path.c_str(), &w, &h, &n, 3);
  EXPECT_NE(data, nullptr) << path;
  ImageRGB8 img;
  if (!data) return img;
  img = ImageRGB8(w, h);
  std::copy(data, data + std::size_t(w) * h * 3, img.rgb.begin());
  stbi_image_free(data);
  return img;
}

test::CommandResult render(const std::string& args) {
  return run_command(shq(cli_path()) + " render " + shq(tube_model_path()) + " " + args);
}

// Mean absolute difference per channel of two panels of `img` (x ranges [a, a+w), [b, b+w)).
double panel_difference(const ImageRGB8& img, int a, int b, int w, int h) {
  double sum = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int k = 0; k < 3; ++k)
        sum += std::abs(int(img.rgb[(std::size_t(y) * img.width + a + x) * 3 + k]) -
                        int(img.rgb[(std::size_t(y) * img.width + b + x) * 3 + k]));
  return sum / (3.0 * w * h);
}

int distinct_colours(const ImageRGB8& img) {
  std::vector<std::uint32_t> seen;
  for (std::size_t i = 0; i < img.rgb.size(); i += 3)
    seen.push_back(std::uint32_t(img.rgb[i]) << 16 | std::uint32_t(img.rgb[i + 1]) << 8 | img.rgb[i + 2]);
  std::sort(seen.begin(), seen.end());
  return int(std::unique(seen.begin(), seen.end()) - seen.begin());
}

TEST(RenderCli, WritesAShadedPng) {
  ASSERT_FALSE(cli_path().empty());
  const std::string out = zhskin::test::temp_dir() + "/one.png";
  const auto r = render("--time 1 --width 96 --height 80 --brdf diffuse " + kCamera + " -o " + shq(out));
  ASSERT_EQ(r.status, 0) << r.output;
  const ImageRGB8 img = read_png(out);
  EXPECT_EQ(img.width, 96);
  EXPECT_EQ(img.height, 80);
  EXPECT_GT(distinct_colours(img), 30) << "a shaded character, not a flat image";
}

TEST(RenderCli, CompareZhskinPanelIsNearerTheRayTracedTruthThanUnshadowed) {
  ASSERT_FALSE(cli_path().empty());
  const std::string out = zhskin::test::temp_dir() + "/compare.png";
  const int w = 120, h = 120;
  const auto r = render("--compare --time 1 --animation bend --rays 512 --brdf diffuse --width 120 --height 120 " +
                        kCamera + " -o " + shq(out));
  ASSERT_EQ(r.status, 0) << r.output;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(r.output, m, std::regex("unshadowed ([0-9.]+), zhskin ([0-9.]+) \\(truth noise ([0-9.]+)\\)")))
      << r.output;
  const double e_open = std::stod(m[1]), e_zh = std::stod(m[2]), noise = std::stod(m[3]);
  EXPECT_LT(e_zh, 0.6 * e_open) << r.output;
  EXPECT_LT(noise, 0.5 * e_zh + 0.02) << r.output;
  const ImageRGB8 img = read_png(out);
  ASSERT_EQ(img.width, 3 * w);
  ASSERT_GT(img.height, h);
  const double d_open = panel_difference(img, 0, 2 * w, w, h), d_zh = panel_difference(img, w, 2 * w, w, h);
  std::printf("per-vertex rel. RMS: unshadowed %.4f, zhskin %.4f (noise %.4f); panel |diff| vs truth: unshadowed "
              "%.3f, zhskin %.3f\n", e_open, e_zh, noise, d_open, d_zh);
  EXPECT_GT(d_open, 0.5) << "the shadows must show in the picture";
  EXPECT_LT(d_zh, 0.7 * d_open);
}

// An environment that is one small bright disc (a directional light, 10° radius) around `l`
// over a faint uniform floor, as an EXR.
std::string directional_map(const Eigen::Vector3d& l) {
  const int W = 256, H = 128;
  std::vector<float> rgb(std::size_t(W) * H * 3, 0.01f);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x)
      if (equirect_direction((x + 0.5) / W, (y + 0.5) / H).dot(l) > std::cos(10 * 3.14159265358979 / 180))
        for (int k = 0; k < 3; ++k) rgb[(std::size_t(y) * W + x) * 3 + k] = 20.0f;
  const std::string path = zhskin::test::temp_dir() + "/sun.exr";
  const char* err = nullptr;
  EXPECT_EQ(SaveEXR(rgb.data(), W, H, 3, 0, path.c_str(), &err), 0) << (err ? err : "");
  return path;
}

// Pixel of a world point for software_render.hpp's camera conventions (look-at, vertical fov, aspect),
// computed here independently of the renderer.
Eigen::Vector2d project(const Camera& c, const Eigen::Vector3d& p, int w, int h) {
  const Eigen::Vector3d f = (c.target - c.eye).normalized(), r = f.cross(c.up).normalized(), u = r.cross(f);
  const double focal = 1 / std::tan(0.5 * c.fov_y_degrees * 3.14159265358979 / 180), z = (p - c.eye).dot(f);
  return {(focal * (p - c.eye).dot(r) / (z * double(w) / h) + 1) * 0.5 * w, (1 - focal * (p - c.eye).dot(u) / z) * 0.5 * h};
}

double patch_luminance(const ImageRGB8& img, const Eigen::Vector2d& at) {
  double sum = 0;
  int n = 0;
  for (int dy = -1; dy <= 1; ++dy)
    for (int dx = -1; dx <= 1; ++dx) {
      const int x = int(at.x()) + dx, y = int(at.y()) + dy;
      if (x < 0 || y < 0 || x >= img.width || y >= img.height) continue;
      const std::uint8_t* p = &img.rgb[(std::size_t(y) * img.width + x) * 3];
      sum += (p[0] + p[1] + p[2]) / 3.0, ++n;
    }
  return n ? sum / n : -1;
}

// The whole pipeline (bake, fit, zhskin render) under a directional light from the -y side,
// a little above: the side facing it is lit, the side facing away dark, and the crook of the
// bent joint (its upper half overhead toward -y) darker with shadows on than off.
TEST(RenderCli, DirectionalLightLitSideDarkSideAndCrookShadow) {
  ASSERT_FALSE(cli_path().empty());
  const Eigen::Vector3d l = Eigen::Vector3d(0, -1, 0.25).normalized();
  const std::string env = directional_map(l), dir = zhskin::test::temp_dir();
  const Tube tube = make_bending_tube({.segments = 16, .rings = 13});
  const Character& c = tube.character;
  SkinnedMesh mesh;
  Skinner(c).skin_pose(sample_clip(c, c.clip("bend"), 1.0), mesh);
  const int w = 240, h = 240;
  auto shot = [&](const Eigen::Vector3d& view, const std::string& extra, const std::string& name, Camera& cam) {
    cam.target = Eigen::Vector3d(0, -0.2, 0.5);
    cam.eye = cam.target + 1.6 * view.normalized();
    cam.up = Eigen::Vector3d::UnitZ();
    char spec[160];
    std::snprintf(spec, sizeof spec, "--camera %.17g,%.17g,%.17g,%.17g,%.17g,%.17g,40 --up z", cam.eye.x(), cam.eye.y(),
                  cam.eye.z(), cam.target.x(), cam.target.y(), cam.target.z());
    const auto r = render("--time 1 --animation bend --brdf diffuse --exposure 1.5 --width 240 --height 240 --env " +
                          shq(env) + " " + spec + " " + extra + " -o " + shq(dir + "/" + name));
    EXPECT_EQ(r.status, 0) << r.output;
    return read_png(dir + "/" + name);
  };
  Camera side, crook;
  const ImageRGB8 side_img = shot({1, 0, 0.1}, "", "side.png", side);
  const ImageRGB8 crook_on = shot({0.8, -1, 0.15}, "", "crook_on.png", crook);
  const ImageRGB8 crook_off = shot({0.8, -1, 0.15}, "--no-shadows", "crook_off.png", crook);
  const int S = tube.params.segments, low = 2;
  // Segment s sits at φ = 2π s / S, normal (sin φ, cos φ, 0): 3S/8 faces -y and +x (lit, seen
  // from +x), S/8 faces +y and +x (away from the light, seen from +x).
  const auto at = [&](const Camera& cam, int v) { return project(cam, mesh.position(v).cast<double>(), w, h); };
  const double lit = patch_luminance(side_img, at(side, tube.side_vertex(low, 3 * S / 8)));
  const double dark = patch_luminance(side_img, at(side, tube.side_vertex(low, S / 8)));
  const double on = patch_luminance(crook_on, at(crook, tube.crook_inner()));
  const double off = patch_luminance(crook_off, at(crook, tube.crook_inner()));
  std::printf("lit side %.1f, dark side %.1f; crook %.1f with shadows, %.1f without\n", lit, dark, on, off);
  EXPECT_GT(lit, 2 * dark + 20);
  EXPECT_LT(on, 0.75 * off);
}

// --path gpu (the OpenGL compute shading, where this build has it) draws the same picture as
// the CPU path: the two shade the same model to float rounding.
TEST(RenderCli, GpuPathDrawsTheSamePictureAsTheCpuPath) {
  ASSERT_FALSE(cli_path().empty());
  const std::string dir = zhskin::test::temp_dir();
  const auto cpu = render("--time 0.7 --width 100 --height 100 " + kCamera + " -o " + shq(dir + "/cpu.png"));
  const auto gpu = render("--path gpu --time 0.7 --width 100 --height 100 " + kCamera + " -o " + shq(dir + "/gpu.png"));
  ASSERT_EQ(cpu.status, 0) << cpu.output;
  if (gpu.status != 0 && gpu.output.find("built without") != std::string::npos) GTEST_SKIP() << gpu.output;
  if (gpu.status != 0 && gpu.output.find("OpenGL 4.5") != std::string::npos) GTEST_SKIP() << gpu.output;
  ASSERT_EQ(gpu.status, 0) << gpu.output;
  EXPECT_NE(gpu.output.find("shading on the GPU"), std::string::npos) << gpu.output;
  const ImageRGB8 a = read_png(dir + "/cpu.png"), b = read_png(dir + "/gpu.png");
  ASSERT_EQ(a.rgb.size(), b.rgb.size());
  int worst = 0;
  for (std::size_t i = 0; i < a.rgb.size(); ++i) worst = std::max(worst, std::abs(int(a.rgb[i]) - int(b.rgb[i])));
  EXPECT_LE(worst, 2) << "8-bit values differ by more than rounding";
}

TEST(RenderCli, SequenceWritesFramesAndAVideo) {
  ASSERT_FALSE(cli_path().empty());
  const std::string dir = zhskin::test::temp_dir() + "/seq";
  const auto r = render("--frames 3 --width 64 --height 64 " + kCamera + " -o " + shq(dir));
  ASSERT_EQ(r.status, 0) << r.output;
  for (int f = 0; f < 3; ++f) {
    char name[32];
    std::snprintf(name, sizeof name, "/frame_%04d.png", f);
    EXPECT_EQ(read_png(dir + name).width, 64);
  }
  if (run_command("command -v ffmpeg").status == 0) {
    EXPECT_TRUE(fs::exists(dir + "/animation.mp4")) << r.output;
    EXPECT_GT(fs::file_size(dir + "/animation.mp4"), 100u);
  }
  // The pose changes along the clip: first and last frames differ.
  EXPECT_NE(read_png(dir + "/frame_0000.png").rgb, read_png(dir + "/frame_0002.png").rgb);
}

TEST(RenderCli, SoftwareFallbackDrawsTheSamePicture) {
  ASSERT_FALSE(cli_path().empty());
  const std::string dir = zhskin::test::temp_dir();
  const auto gl = render("--time 0.5 --width 100 --height 100 " + kCamera + " -o " + shq(dir + "/gl.png"));
  const auto sw = render("--software --time 0.5 --width 100 --height 100 " + kCamera + " -o " + shq(dir + "/sw.png"));
  ASSERT_EQ(gl.status, 0) << gl.output;
  ASSERT_EQ(sw.status, 0) << sw.output;
  EXPECT_NE(sw.output.find("software rasteriser"), std::string::npos) << sw.output;
  const ImageRGB8 a = read_png(dir + "/gl.png"), b = read_png(dir + "/sw.png");
  ASSERT_EQ(a.rgb.size(), b.rgb.size());
  double diff = 0;
  for (std::size_t i = 0; i < a.rgb.size(); ++i) diff += std::abs(int(a.rgb[i]) - int(b.rgb[i]));
  EXPECT_LT(diff / double(a.rgb.size()), 6.0) << "the same picture up to anti-aliasing and interpolation";
}

TEST(RenderCli, NoOpenGL45FallsBackToTheSoftwareRasteriser) {
  ASSERT_FALSE(cli_path().empty());
  // Mesa offers at most OpenGL 3.3 under this override: no 4.5 context can be made.
  const std::string out = zhskin::test::temp_dir() + "/fallback.png";
  const auto r = run_command("MESA_GL_VERSION_OVERRIDE=3.3 " + shq(cli_path()) + " render " + shq(tube_model_path()) +
                             " --width 48 --height 48 -o " + shq(out));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_TRUE(fs::exists(out));
  if (r.output.find("OpenGL (") == std::string::npos) {  // the override took: the message says why
    EXPECT_NE(r.output.find("falling back to the software rasteriser"), std::string::npos) << r.output;
  }
}

// --mode hybrid / lights (the fast path's lit modes, docs/lighting.md §8): a shaded picture that
// differs from sh's at the same exposure; --compare (an SH-lit truth) refuses them.
TEST(RenderCli, LitModesDrawAnotherPicture) {
  ASSERT_FALSE(cli_path().empty());
  const std::string dir = zhskin::test::temp_dir();
  std::vector<ImageRGB8> imgs;
  for (const char* mode : {"sh", "lights", "hybrid"}) {
    const std::string out = dir + "/mode_" + mode + ".png";
    const auto r = render(std::string("--mode ") + mode + " --time 1 --width 96 --height 80 --brdf phong:16 --exposure 0.4 " +
                          kCamera + " -o " + shq(out));
    ASSERT_EQ(r.status, 0) << r.output;
    imgs.push_back(read_png(out));
    EXPECT_GT(distinct_colours(imgs.back()), 30) << mode;
  }
  double diff = 0;
  for (std::size_t i = 0; i < imgs[0].rgb.size(); ++i) diff += std::abs(int(imgs[0].rgb[i]) - int(imgs[2].rgb[i]));
  EXPECT_GT(diff / double(imgs[0].rgb.size()), 0.5) << "hybrid draws the same picture as sh";
}

// --compare --mode hybrid: the sh mode | hybrid | truth lit by the full map (not its SH), with
// the lights' shadow rays; for a glossy kernel under forest.exr the hybrid mode is closer to
// that truth than the SH lighting (docs/results.md: 2.7x on the default character).
TEST(RenderCli, CompareInTheHybridModeAgainstTheFullMap) {
  ASSERT_FALSE(cli_path().empty());
  const std::string dir = zhskin::test::temp_dir(), out = dir + "/cmp_hybrid.png";
  const auto r = render("--mode hybrid --compare --brdf phong:32 --time 1 --rays 256 --width 96 --height 80 -o " + shq(out));
  ASSERT_EQ(r.status, 0) << r.output;
  const std::size_t z = r.output.find("zhskin "), m = r.output.find("sh mode ");
  ASSERT_NE(z, std::string::npos) << r.output;
  ASSERT_NE(m, std::string::npos) << r.output;
  const double hybrid = std::stod(r.output.substr(z + 7)), sh = std::stod(r.output.substr(m + 8));
  EXPECT_LT(hybrid, 0.8 * sh) << r.output;
  const ImageRGB8 img = read_png(out);
  EXPECT_EQ(img.width, 3 * 96) << r.output;
}

TEST(RenderCli, BadInputIsAClearError) {
  ASSERT_FALSE(cli_path().empty());
  const std::string dir = zhskin::test::temp_dir();
  auto expect_fail = [&](const std::string& command, const std::string& needle) {
    const auto r = run_command(command);
    EXPECT_NE(r.status, 0) << command;
    EXPECT_NE(r.output.find(needle), std::string::npos) << command << "\n" << r.output;
    EXPECT_EQ(r.output.find("terminate"), std::string::npos) << r.output;
  };
  expect_fail(shq(cli_path()) + " render " + shq(tube_model_path()) + " -o /nonexistent-dir/x.png", "/nonexistent-dir");
  const std::string readonly = dir + "/readonly";
  fs::create_directories(readonly);
  fs::permissions(readonly, fs::perms::owner_read | fs::perms::owner_exec);
  if (run_command("test -w " + shq(readonly)).status != 0)  // (root can write anywhere)
    expect_fail(shq(cli_path()) + " render " + shq(tube_model_path()) + " -o " + shq(readonly + "/x.png"),
                "not writable");
  expect_fail(shq(cli_path()) + " render /etc/hostname -o " + shq(dir + "/x.png"), "/etc/hostname");
  expect_fail(shq(cli_path()) + " render " + shq(dir + "/missing.zhmodel") + " -o " + shq(dir + "/x.png"),
              "missing.zhmodel");
  expect_fail(shq(cli_path()) + " render " + shq(tube_model_path()) + " --camera 1,2,3 -o " + shq(dir + "/x.png"),
              "--camera");
  expect_fail(shq(cli_path()) + " render " + shq(tube_model_path()) + " --frames 3 -o " + shq(dir + "/x.png"),
              "directory");
  expect_fail(shq(cli_path()) + " render " + shq(tube_model_path()) + " --time 1 --frames 3 -o " + shq(dir + "/d"),
              "excludes");
  expect_fail(shq(cli_path()) + " render " + shq(tube_model_path()) + " --brdf phong:-1 -o " + shq(dir + "/x.png"),
              "brdf");
  expect_fail(shq(cli_path()) + " render " + shq(tube_model_path()) + " --env /nonexistent.exr -o " +
                  shq(dir + "/x.png"), "nonexistent.exr");
  EXPECT_FALSE(fs::exists(dir + "/x.png")) << "no half-written output";
}

}  // namespace
