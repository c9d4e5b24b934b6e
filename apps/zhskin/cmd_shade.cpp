// zhskin shade MODEL --time T: every vertex's RGB shade for one pose (METHOD.md §5 steps 0-5,
// the fast CPU path of shade_fast.hpp; lobe or SH-target models, linear or pose-code), as CSV
// or .npy, in the welded vertex order.
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "command.hpp"
#include "stages.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/io.hpp"
#include "zhskin/runtime/shade_fast.hpp"
#include "zhskin/runtime/animation.hpp"

namespace zhskin::cli {
namespace {


struct ShadeArgs {
  std::string model, animation, env = zhskin::kDefaultEnvironmentMap, brdf = "phong:16", camera, output;
  double time = 0;
  bool no_shadows = false;
};

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// "EX,EY,EZ,TX,TY,TZ": eye then target (world space).

void write_csv(const std::string& path, const std::vector<Eigen::Vector3f>& rgb) {
  std::string text = "r,g,b\n";
  char line[96];
  for (const auto& c : rgb) {
    std::snprintf(line, sizeof line, "%.9g,%.9g,%.9g\n", c.x(), c.y(), c.z());
    text += line;
  }
  write_file_atomic(path, std::vector<std::uint8_t>(text.begin(), text.end()));
}

// NumPy .npy version 1.0: float32 little-endian, shape (vertices, 3), C order.
void write_npy(const std::string& path, const std::vector<Eigen::Vector3f>& rgb) {
  std::string header = "{'descr': '<f4', 'fortran_order': False, 'shape': (" + std::to_string(rgb.size()) + ", 3), }";
  const std::size_t unpadded = 10 + header.size() + 1;
  header.append((64 - unpadded % 64) % 64, ' ');
  header += '\n';
  std::vector<std::uint8_t> bytes = {0x93, 'N', 'U', 'M', 'P', 'Y', 1, 0};
  bytes.push_back(std::uint8_t(header.size() & 0xff));
  bytes.push_back(std::uint8_t(header.size() >> 8));
  bytes.insert(bytes.end(), header.begin(), header.end());
  const std::size_t at = bytes.size();
  bytes.resize(at + rgb.size() * 12);
  for (std::size_t i = 0; i < rgb.size(); ++i) std::memcpy(&bytes[at + i * 12], rgb[i].data(), 12);
  write_file_atomic(path, bytes);
}

// .csv or .npy by the name; a device, a FIFO or /dev/stdout without either gets CSV.
bool npy_output(const std::string& output) {
  if (ends_with(output, ".npy")) return true;
  if (ends_with(output, ".csv") || writes_through(output)) return false;
  fail(ErrorKind::bad_argument, output, "output must end in .csv or .npy");
}

void run_shade(const ShadeArgs& a) {
  const bool npy = npy_output(a.output);
  check_output_file(a.output);
  if (!std::isfinite(a.time)) fail("--time is not finite");
  const Brdf brdf = parse_brdf(a.brdf);
  const ShLighting lighting = project_environment(load_environment(a.env));
  const PoseModel model = load_model(a.model);
  const Character& c = model.character;
  Pose pose = rest_pose(c);
  if (!a.animation.empty()) sample_clip(c, c.clip(a.animation), a.time, pose);
  else if (!c.clips.empty()) sample_clip(c, c.clips.front(), a.time, pose);
  const Camera cam = a.camera.empty() ? camera_framing(bounding_box(c.rest_positions), Eigen::Vector3d(0.2, 0.3, 1).normalized(),
                                                        Eigen::Vector3d::UnitY())
                                      : parse_camera_option(a.camera, Eigen::Vector3d::UnitY());
  ShadeEngine engine(model);
  std::vector<Eigen::Vector3f> rgb;
  engine.shade(pose, {}, {.lighting = lighting, .eye = cam.eye, .brdf = &brdf, .shadows = !a.no_shadows}, rgb);
  if (npy) write_npy(a.output, rgb);
  else write_csv(a.output, rgb);
  // With -o /dev/stdout the summary goes to standard error, out of the CSV's way.
  std::fprintf(output_is_standard_output(a.output) ? stderr : stdout, "wrote %s: %zu vertices, RGB (%s, eye %.4g,%.4g,%.4g)\n", a.output.c_str(), rgb.size(), brdf.spec.c_str(),
              cam.eye.x(), cam.eye.y(), cam.eye.z());
}

ZHSKIN_COMMAND([](CLI::App& app) {
  auto* cmd = app.add_subcommand("shade", "Every vertex's RGB shade for one pose (CSV or .npy, welded vertex order)");
  auto a = std::make_shared<ShadeArgs>();
  cmd->add_option("MODEL", a->model, "Model file from zhskin fit")->required();
  cmd->add_option("--time", a->time, "Clip time in seconds (clamped to the clip)")->required();
  cmd->add_option("--animation", a->animation, "Clip name (default: the first clip)");
  cmd->add_option("--env", a->env, "Environment map (.exr/.hdr)")->capture_default_str();
  cmd->add_option("--brdf", a->brdf, brdf_syntax())->capture_default_str();
  cmd->add_option("--camera", a->camera, "EYE_X,EYE_Y,EYE_Z,TGT_X,TGT_Y,TGT_Z (default: framing the rest pose)");
  cmd->add_flag("--no-shadows", a->no_shadows, "Unoccluded hemisphere instead of the model's visibility");
  cmd->add_option("-o,--output", a->output, "FILE.csv or FILE.npy")->required();
  cmd->callback([a] { run_shade(*a); });
});

}  // namespace
}  // namespace zhskin::cli
