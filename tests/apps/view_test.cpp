// `zhskin view` under Xvfb (xvfb-run): its --screenshot of a baked and fitted procedural tube
// is neither blank nor one colour, and differs between shadows on and off in the 3D view
// (not only in the panel's numbers); no display and a bad model are clear errors.
#include <gtest/gtest.h>

#define STB_IMAGE_STATIC
#define STB_IMAGE_IMPLEMENTATION
#include <stb/stb_image.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>

#include "fitted_tube.hpp"
#include "test_support.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/offline/fit.hpp"
#include "zhskin/runtime/image.hpp"
#include "zhskin/runtime/model.hpp"

using namespace zhskin;
using zhskin::test::cli_path;
using zhskin::test::run_command;

namespace {

namespace fs = std::filesystem;

std::string shq(const std::string& s) { return "'" + s + "'"; }

const std::string& tube_model_path() { return zhskin::test::fitted_tube_model_path(); }

bool have_xvfb() { return run_command("command -v xvfb-run").status == 0; }

ImageRGB8 read_png(const std::string& path) {
  int w = 0, h = 0, n = 0;
  unsigned char* data = stbi_load(path.c_str(), &w, &h, &n, 3);
  ImageRGB8 img;
  if (!data) return img;
  img = ImageRGB8(w, h);
  std::copy(data, data + std::size_t(w) * h * 3, img.rgb.begin());
  stbi_image_free(data);
  return img;
}

// The viewer's screenshot after a few frames at a fixed, paused pose (the bent tube).
ImageRGB8 screenshot(const std::string& extra, const std::string& name, std::string* output = nullptr) {
  const std::string out = zhskin::test::temp_dir() + "/" + name;
  const auto r = run_command("xvfb-run -a -s '-screen 0 1024x768x24' " + shq(cli_path()) + " view " +
                             shq(tube_model_path()) + " --paused --time 1 --up z --brdf diffuse --width 800 --height 500 "
                             "--screenshot " + shq(out) + " --frames 4 " + extra);
  EXPECT_EQ(r.status, 0) << r.output;
  if (output) *output = r.output;
  return read_png(out);
}

// The 3D view: right of the 330-pixel control panel.
std::vector<std::uint32_t> view_pixels(const ImageRGB8& img) {
  std::vector<std::uint32_t> px;
  for (int y = 0; y < img.height; ++y)
    for (int x = 340; x < img.width; ++x) {
      const std::uint8_t* p = &img.rgb[(std::size_t(y) * img.width + x) * 3];
      px.push_back(std::uint32_t(p[0]) << 16 | std::uint32_t(p[1]) << 8 | p[2]);
    }
  return px;
}

TEST(ViewCli, ScreenshotIsNotBlankAndShowsTheShadows) {
  ASSERT_FALSE(cli_path().empty());
  if (!have_xvfb()) GTEST_SKIP() << "xvfb-run is not installed";
  const ImageRGB8 on = screenshot("", "on.png"), off = screenshot("--no-shadows", "off.png");
  ASSERT_EQ(on.width, 800);
  ASSERT_EQ(on.height, 500);
  ASSERT_EQ(off.rgb.size(), on.rgb.size());
  std::vector<std::uint32_t> a = view_pixels(on), b = view_pixels(off);
  // Not blank and not one colour: the character is drawn with many shades over the background.
  std::vector<std::uint32_t> distinct = a;
  std::sort(distinct.begin(), distinct.end());
  const std::size_t colours = std::unique(distinct.begin(), distinct.end()) - distinct.begin();
  EXPECT_GT(colours, 50u);
  const std::uint32_t background = a.front();  // a corner of the view
  const double covered = double(std::count_if(a.begin(), a.end(), [&](std::uint32_t p) { return p != background; })) /
                         double(a.size());
  EXPECT_GT(covered, 0.03) << "the character covers part of the view";
  // Shadows on vs off: the 3D view differs, and is darker with shadows on.
  std::size_t differing = 0;
  double sum_on = 0, sum_off = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    differing += a[i] != b[i];
    for (int k = 0; k < 3; ++k) sum_on += (a[i] >> (8 * k)) & 255, sum_off += (b[i] >> (8 * k)) & 255;
  }
  EXPECT_GT(double(differing) / double(a.size()), 0.01);
  EXPECT_LT(sum_on, sum_off) << "shadows darken";
}

TEST(ViewCli, GpuPathShowsTheSameCharacterAsTheCpuPath) {
  ASSERT_FALSE(cli_path().empty());
  if (!have_xvfb()) GTEST_SKIP() << "xvfb-run is not installed";
  std::string out;
  const ImageRGB8 cpu = screenshot("", "cpu.png"), gpu = screenshot("--path gpu", "gpu.png", &out);
  if (out.find("built without") != std::string::npos) GTEST_SKIP() << out;
  EXPECT_NE(out.find("shading on the GPU"), std::string::npos) << out;
  const std::vector<std::uint32_t> a = view_pixels(cpu), b = view_pixels(gpu);
  ASSERT_EQ(a.size(), b.size());
  int worst = 0;
  for (std::size_t i = 0; i < a.size(); ++i)
    for (int k = 0; k < 3; ++k) worst = std::max(worst, std::abs(int((a[i] >> (8 * k)) & 255) - int((b[i] >> (8 * k)) & 255)));
  EXPECT_LE(worst, 2) << "the 3D views differ by more than rounding";
}

TEST(ViewCli, SplitViewScreenshot) {
  ASSERT_FALSE(cli_path().empty());
  if (!have_xvfb()) GTEST_SKIP() << "xvfb-run is not installed";
  const ImageRGB8 split = screenshot("--split", "split.png");
  EXPECT_EQ(split.width, 800);
}

TEST(ViewCli, NoDisplayPointsToRender) {
  ASSERT_FALSE(cli_path().empty());
  const auto r = run_command("env -u DISPLAY -u WAYLAND_DISPLAY " + shq(cli_path()) + " view " + shq(tube_model_path()));
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("no display"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("zhskin render"), std::string::npos) << r.output;
}

TEST(ViewCli, BadModelIsAClearError) {
  ASSERT_FALSE(cli_path().empty());
  if (!have_xvfb()) GTEST_SKIP() << "xvfb-run is not installed";
  const std::string bad = zhskin::test::temp_dir() + "/bad.zhmodel";
  const auto r = run_command("printf 'not a model' > " + shq(bad) + " && xvfb-run -a " + shq(cli_path()) + " view " +
                             shq(bad) + " --screenshot " + shq(zhskin::test::temp_dir() + "/x.png"));
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("bad.zhmodel"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("terminate"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(zhskin::test::temp_dir() + "/x.png"));
}

}  // namespace
