// Shading modes (shade_reference.hpp): the Brdf factories and the text syntax shared by the CLI.
#include <charconv>
#include <cmath>
#include <string_view>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/shade_reference.hpp"

namespace zhskin {
namespace {

constexpr double kSqrt4Pi = 3.5449077018110318;  // √(4π)

std::string format_number(double x) {
  char buf[64];
  const auto res = std::to_chars(buf, buf + sizeof buf, x);  // shortest round-trip form
  return std::string(buf, res.ptr);
}

[[noreturn]] void bad_spec(const std::string& spec, const std::string& problem) {
  fail("brdf '" + spec + "': " + problem + " (expected " + brdf_syntax() + ")");
}

// A whole-string real number (locale independent); Error naming `what` otherwise.
double parse_number(const std::string& spec, std::string_view text, const char* what) {
  if (text.empty()) bad_spec(spec, std::string("missing ") + what);
  double x = 0;
  const char* b = text.data();
  const char* e = b + text.size();
  if (*b == '+') ++b;  // from_chars refuses a leading '+'
  const auto res = std::from_chars(b, e, x);
  if (res.ec == std::errc::result_out_of_range) bad_spec(spec, std::string(what) + " is out of range");
  if (res.ec != std::errc() || res.ptr != e)
    bad_spec(spec, std::string(what) + " is not a number: '" + std::string(text) + "'");
  if (!std::isfinite(x)) bad_spec(spec, std::string(what) + " is not finite");
  return x;
}

}  // namespace

const char* brdf_syntax() {
  return "phong:ALPHA (ALPHA >= 0), diffuse, translucency[:TAU] (TAU in [0,1], default 0.5), or "
         "kernel:FILE[:normal]";
}

Brdf phong_brdf(double alpha) {
  if (!std::isfinite(alpha) || alpha < 0)
    fail("brdf: Phong exponent must be finite and >= 0 (got " + format_number(alpha) + ")");
  Brdf b;
  b.mode = BrdfMode::kPhong;
  b.axis = BrdfAxis::kReflection;
  b.alpha = alpha;
  b.op = phong_operator(alpha);  // M_α, §5 step 4
  b.spec = "phong:" + format_number(alpha);
  return b;
}

Brdf diffuse_brdf() {
  Brdf b;
  b.mode = BrdfMode::kDiffuse;
  b.axis = BrdfAxis::kNormal;
  b.alpha = 1;
  b.op = phong_operator(1.0);  // M_1: clamped cosine / π
  b.spec = "diffuse";
  return b;
}

Brdf translucency_brdf(double tau) {
  if (!std::isfinite(tau) || tau < 0 || tau > 1)
    fail("brdf: translucency weight must be in [0, 1] (got " + format_number(tau) + ")");
  Brdf b;
  b.mode = BrdfMode::kTranslucency;
  b.axis = BrdfAxis::kNormal;
  b.alpha = 1;
  b.tau = tau;
  b.op = phong_operator(1.0);
  // §6: the unshadowed diffuse lobe about the back axis, M_1 (√(4π) e_0), tabulated once.
  ShVector full = ShVector::Zero();
  full(0) = kSqrt4Pi;
  b.back = b.op.apply(full);
  b.spec = "translucency:" + format_number(tau);
  return b;
}

Brdf kernel_brdf(const BrdfOperator& op, BrdfAxis axis, const std::string& name, double kernel_integral) {
  for (double u : op.unique())
    if (!std::isfinite(u)) fail("brdf: kernel '" + name + "' has a non-finite operator entry");
  Brdf b;
  b.mode = BrdfMode::kKernel;
  b.axis = axis;
  b.alpha = 0;
  b.op = op;
  b.kernel_integral = kernel_integral;
  b.spec = "kernel:" + name + (axis == BrdfAxis::kNormal ? ":normal" : "");
  return b;
}

Brdf kernel_brdf(const KernelTable& table, BrdfAxis axis, const std::string& name) {
  validate_kernel_table(table, name);
  return kernel_brdf(kernel_operator(table), axis, name, kernel_integral(table));
}

Brdf parse_brdf(const std::string& spec) {
  const std::string_view s = spec;
  const auto colon = s.find(':');
  const std::string_view mode = s.substr(0, colon);
  const bool has_arg = colon != std::string_view::npos;
  const std::string_view arg = has_arg ? s.substr(colon + 1) : std::string_view();

  if (mode == "phong") {
    if (!has_arg) bad_spec(spec, "missing Phong exponent");
    const double alpha = parse_number(spec, arg, "Phong exponent");
    if (alpha < 0) bad_spec(spec, "Phong exponent must be >= 0");
    return phong_brdf(alpha);
  }
  if (mode == "diffuse") {
    if (has_arg) bad_spec(spec, "diffuse takes no parameter");
    return diffuse_brdf();
  }
  if (mode == "translucency") {
    if (!has_arg) return translucency_brdf(kDefaultTranslucency);
    const double tau = parse_number(spec, arg, "translucency weight");
    if (tau < 0 || tau > 1) bad_spec(spec, "translucency weight must be in [0, 1]");
    return translucency_brdf(tau);
  }
  if (mode == "kernel") {
    // FILE may itself contain ':'; only a trailing ":normal" / ":reflection" is an option.
    std::string_view file = arg;
    BrdfAxis axis = BrdfAxis::kReflection;
    constexpr std::string_view kNormal = ":normal", kReflection = ":reflection";
    if (file.ends_with(kNormal)) {
      axis = BrdfAxis::kNormal;
      file.remove_suffix(kNormal.size());
    } else if (file.ends_with(kReflection)) {
      file.remove_suffix(kReflection.size());
    }
    if (!has_arg || file.empty()) bad_spec(spec, "missing kernel file");
    const std::string path(file);
    return kernel_brdf(load_kernel_table(path), axis, path);
  }
  if (mode.empty()) bad_spec(spec, "empty shading mode");
  bad_spec(spec, "unknown shading mode '" + std::string(mode) + "'");
}

}  // namespace zhskin
