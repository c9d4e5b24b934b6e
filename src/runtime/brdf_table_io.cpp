// Kernel table text files (format in docs/brdf.md): '#' comments, an optional
// `domain hemisphere|sphere` directive, then one sample per line as `value` or
// `z value`, uniform in z. Every error names the file and the line.
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <vector>

#include "zhskin/runtime/brdf.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/io.hpp"

namespace zhskin {
namespace {

[[noreturn]] void fail_line(const std::string& name, std::size_t line, const std::string& problem) {
  fail(name, "line " + std::to_string(line) + ": " + problem);
}

// Parses a whole token as a double (inf / nan are parsed, then refused by the caller).
bool parse_double(const std::string& tok, double& out) {
  const char* begin = tok.c_str();
  char* end = nullptr;
  errno = 0;
  out = std::strtod(begin, &end);
  if (end == begin || *end != '\0') return false;
  if (errno == ERANGE && std::isinf(out)) return true;  // overflow: reported as not finite
  return true;
}

}  // namespace

KernelTable parse_kernel_table(std::istream& in, const std::string& name) {
  KernelTable table;
  bool have_domain = false;
  int columns = 0;                 // 1 or 2 once the first sample is read
  std::vector<double> zs;          // the z column, when given
  std::vector<std::size_t> lines;  // line number of each sample
  std::string raw;
  std::size_t line = 0;
  while (std::getline(in, raw)) {
    ++line;
    if (const auto hash = raw.find('#'); hash != std::string::npos) raw.erase(hash);
    std::istringstream ss(raw);
    std::vector<std::string> tok;
    for (std::string t; ss >> t;) tok.push_back(t);
    if (tok.empty()) continue;
    if (tok[0] == "domain") {
      if (have_domain) fail_line(name, line, "domain given twice");
      if (columns != 0) fail_line(name, line, "domain must come before the first sample");
      if (tok.size() != 2 || (tok[1] != "hemisphere" && tok[1] != "sphere"))
        fail_line(name, line, "expected 'domain hemisphere' or 'domain sphere'");
      table.domain = tok[1] == "sphere" ? KernelDomain::kSphere : KernelDomain::kHemisphere;
      have_domain = true;
      continue;
    }
    if (tok.size() > 2)
      fail_line(name, line, "expected 'value' or 'z value', got " + std::to_string(tok.size()) + " fields");
    const int cols = static_cast<int>(tok.size());
    if (columns == 0) columns = cols;
    if (cols != columns)
      fail_line(name, line, "every sample line must have the same number of fields (" +
                                std::to_string(columns) + ")");
    double num[2];
    for (int c = 0; c < cols; ++c) {
      if (!parse_double(tok[c], num[c])) fail_line(name, line, "not a number: '" + tok[c] + "'");
      if (!std::isfinite(num[c])) fail_line(name, line, "value is not finite: '" + tok[c] + "'");
    }
    const double value = num[cols - 1];
    if (value < 0) fail_line(name, line, "kernel value is negative (" + tok[cols - 1] + ")");
    if (cols == 2) zs.push_back(num[0]);
    table.values.push_back(value);
    lines.push_back(line);
  }
  if (in.bad()) fail(name, "read error");
  if (table.values.empty()) fail(name, "kernel table has no samples");
  if (table.values.size() < 2)
    fail_line(name, lines[0], "kernel table needs at least 2 samples");
  if (columns == 2) {
    // The z column must be the uniform grid; without a directive, its first z picks the domain.
    if (!have_domain) {
      if (std::abs(zs[0] - (-1.0)) <= 1e-6) table.domain = KernelDomain::kSphere;
      else if (std::abs(zs[0]) <= 1e-6) table.domain = KernelDomain::kHemisphere;
      else fail_line(name, lines[0], "first z must be 0 (hemisphere) or -1 (sphere)");
    }
    for (std::size_t k = 0; k < zs.size(); ++k) {
      const double expect = table.z_at(k);
      if (std::abs(zs[k] - expect) > 1e-6) {
        char buf[160];
        std::snprintf(buf, sizeof buf, "z = %.9g is not on the uniform grid (expected %.9g for sample %zu of %zu)",
                      zs[k], expect, k, zs.size());
        fail_line(name, lines[k], buf);
      }
    }
  }
  return table;
}

KernelTable load_kernel_table(const std::string& path) {
  const std::vector<std::uint8_t> bytes = read_file(path);
  std::istringstream in(std::string(bytes.begin(), bytes.end()));
  return parse_kernel_table(in, path);
}

std::string format_kernel_table(const KernelTable& table) {
  std::string s = "# zhskin kernel table: rho(z), z = cos(theta) to the lobe axis, uniform in z\n";
  s += table.domain == KernelDomain::kSphere ? "domain sphere\n" : "domain hemisphere\n";
  char buf[80];
  for (std::size_t k = 0; k < table.values.size(); ++k) {
    std::snprintf(buf, sizeof buf, "%.17g %.17g\n", table.z_at(k), table.values[k]);
    s += buf;
  }
  return s;
}

}  // namespace zhskin
