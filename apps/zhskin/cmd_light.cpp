// zhskin light MAP: project an environment map to RGB SH (16 coefficients per channel,
// bands 0..3), print the coefficients and write the map beside its reconstruction.
#include <cstdio>
#include <string>

#include "command.hpp"
#include "stages.hpp"
#include "zhskin/image.hpp"
#include "zhskin/lighting.hpp"

namespace zhskin::cli {

void run_light(const std::string& map_path, const std::string& png, int width) {
  using namespace zhskin;
  const EnvironmentMap env = load_environment(map_path);
  const ShLighting L = project_environment(env);
  std::printf("%s: %dx%d texels; SH lighting, 16 coefficients (bands 0..3), linear RGB:\n", map_path.c_str(), env.width,
              env.height);
  std::printf("   i  l  m            R            G            B\n");
  for (int i = 0; i < kShCoeffs; ++i)
    std::printf("  %2d %2d %2d %12.6f %12.6f %12.6f\n", i, sh_band(i), sh_order_m(i), L(i, 0), L(i, 1), L(i, 2));
  if (png.empty()) return;

  // Left: the map; right: Σ_i L_i y_i(s) (clamped at 0 for display only). Same exposure.
  const int w = width, h = width / 2;
  const float mean_luminance = float(L(0, 1) / std::sqrt(4.0 * 3.14159265358979323846));
  const float exposure = mean_luminance > 0 ? 0.6f / mean_luminance : 1.0f;
  ImageRGB8 out(2 * w + 8, h, 255);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const Vec3 s = equirect_direction((x + 0.5) / w, (y + 0.5) / h);
      const auto a = tonemap_rgb(sample_environment(env, s), exposure);
      const auto b = tonemap_rgb(eval_lighting(L, s).cast<float>().cwiseMax(0.0f), exposure);
      out.set(x, y, a[0], a[1], a[2]);
      out.set(w + 8 + x, y, b[0], b[1], b[2]);
    }
  write_png(png, out);
  std::printf("wrote %s (left: the map, right: its 16-coefficient SH reconstruction)\n", png.c_str());
}

}  // namespace zhskin::cli

namespace {

ZHSKIN_COMMAND([](CLI::App& app) {
  auto* cmd = app.add_subcommand("light", "Project an environment map to SH and picture the reconstruction");
  auto map = std::make_shared<std::string>();
  auto png = std::make_shared<std::string>();
  auto width = std::make_shared<int>(512);
  cmd->add_option("MAP", *map, "Equirectangular .exr or .hdr environment map")->required();
  cmd->add_option("-o,--output", *png, "PNG: the map beside its SH reconstruction");
  cmd->add_option("--width", *width, "Width of each panel in pixels")->check(CLI::Range(16, 8192));
  cmd->callback([=] { zhskin::cli::run_light(*map, *png, *width); });
});

}  // namespace
