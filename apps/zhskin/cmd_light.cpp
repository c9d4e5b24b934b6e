// zhskin light MAP: project an environment map to RGB SH (16 coefficients per channel,
// bands 0..3), print the coefficients and write the map beside its reconstruction; with
// --lights K, take out the K dominant lights first (lights.hpp) and print them.
#include <cmath>
#include <cstdio>
#include <string>

#include "command.hpp"
#include "stages.hpp"
#include "zhskin/runtime/image.hpp"
#include "zhskin/runtime/lighting.hpp"
#include "zhskin/runtime/lights.hpp"
#include "zhskin/runtime/output_file.hpp"

namespace zhskin::cli {

namespace {

constexpr double kPi = 3.14159265358979323846;

void print_sh(const char* what, const ShLighting& L) {
  std::printf("%s, 16 coefficients (bands 0..3), linear RGB:\n", what);
  std::printf("   i  l  m            R            G            B\n");
  for (int i = 0; i < kShCoeffs; ++i)
    std::printf("  %2d %2d %2d %12.6f %12.6f %12.6f\n", i, sh_band(i), sh_order_m(i), L(i, 0), L(i, 1), L(i, 2));
}

}  // namespace

void run_light(const std::string& map_path, const std::string& png, int width, const LightExtractionSettings& ls) {
  using namespace zhskin;
  if (!png.empty()) check_output_file(png);
  const EnvironmentMap env = load_environment(map_path);
  const ShLighting L = project_environment(env);
  std::printf("%s: %dx%d texels\n", map_path.c_str(), env.width, env.height);
  print_sh("SH lighting", L);
  LightExtraction lights;
  ShLighting R = L;
  if (ls.lights > 0) {
    lights = extract_lights(env, ls);
    R = project_environment(lights.residual);
    std::printf("\n%zu light(s) (threshold %.3g of each one's brightest texel, at most %.3g sr, %d pieces):\n",
                lights.lights.size(), ls.threshold, ls.max_solid_angle, ls.max_samples);
    std::printf("   k   direction (x, y, z)        solid angle   radius  spread   share   power R, G, B\n");
    for (std::size_t k = 0; k < lights.lights.size(); ++k) {
      const EnvironmentLight& l = lights.lights[k];
      std::printf("  %2zu  (%7.4f, %7.4f, %7.4f)  %.3e sr  %5.2f°  %5.2f°  %5.1f %%  %.5g, %.5g, %.5g  (%zu texels)\n",
                  k, l.direction.x(), l.direction.y(), l.direction.z(), l.solid_angle, l.radius * 180 / kPi,
                  l.spread * 180 / kPi, 100 * l.share, l.power.x(), l.power.y(), l.power.z(), l.texels);
    }
    std::printf("\n");
    print_sh("Residual SH lighting (the map without the lights)", R);
  }
  if (png.empty()) return;

  // The map, its SH reconstruction and (with --lights) the residual's, clamped at 0 for display
  // only. Same exposure.
  const int w = width, h = width / 2, panels = ls.lights > 0 ? 3 : 2;
  const float mean_luminance = float(L(0, 1) / std::sqrt(4.0 * kPi));
  const float exposure = mean_luminance > 0 ? 0.6f / mean_luminance : 1.0f;
  ImageRGB8 out(panels * w + 8 * (panels - 1), h, 255);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const Vec3 s = equirect_direction((x + 0.5) / w, (y + 0.5) / h);
      const auto a = tonemap_rgb(sample_environment(env, s), exposure);
      const auto b = tonemap_rgb(eval_lighting(L, s).cast<float>().cwiseMax(0.0f), exposure);
      out.set(x, y, a[0], a[1], a[2]);
      out.set(w + 8 + x, y, b[0], b[1], b[2]);
      if (panels == 3) {
        const auto c = tonemap_rgb(eval_lighting(R, s).cast<float>().cwiseMax(0.0f), exposure);
        out.set(2 * (w + 8) + x, y, c[0], c[1], c[2]);
      }
    }
  write_png(png, out);
  std::printf("wrote %s (the map, its 16-coefficient SH reconstruction%s)\n", png.c_str(),
              panels == 3 ? ", the residual's" : "");
}

}  // namespace zhskin::cli

namespace {

ZHSKIN_COMMAND([](CLI::App& app) {
  auto* cmd = app.add_subcommand("light", "Project an environment map to SH, take out its dominant lights, picture it");
  auto map = std::make_shared<std::string>();
  auto png = std::make_shared<std::string>();
  auto width = std::make_shared<int>(512);
  auto ls = std::make_shared<zhskin::LightExtractionSettings>();
  ls->lights = 0;
  cmd->add_option("MAP", *map, "Equirectangular .exr or .hdr environment map")->required();
  cmd->add_option("-o,--output", *png, "PNG: the map beside its SH reconstruction (and the residual's)");
  cmd->add_option("--width", *width, "Width of each panel in pixels")->check(CLI::Range(16, 8192));
  cmd->add_option("--lights", ls->lights, "Take out the K dominant lights (docs/lighting.md)")
      ->check(CLI::Range(0, 64));
  cmd->add_option("--threshold", ls->threshold, "A light's texels: luminance >= this x its brightest")
      ->capture_default_str()
      ->check(CLI::Range(1e-6, 1.0));
  cmd->add_option("--max-solid-angle", ls->max_solid_angle, "A light stops growing at this solid angle (sr)")
      ->capture_default_str()
      ->check(CLI::Range(1e-9, 12.6));
  cmd->add_option("--pieces", ls->max_samples, "Pieces per light (1: a delta at its direction)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  cmd->callback([=] { zhskin::cli::run_light(*map, *png, *width, *ls); });
});

}  // namespace
