// Environment maps and their SH projection (METHOD.md §1, DEVELOPERS.md lighting).
#include "zhskin/runtime/lighting.hpp"

#include <stb/stb_image.h>
#include <ImfRgbaFile.h>
#include <ImfArray.h>
#include <ImfHeader.h>
#include <ImfIO.h>
#include <ImfVersion.h>
#include <ImfXdr.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/io.hpp"

namespace zhskin {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::string lower_extension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext;
}

void check_dimensions(const std::string& path, long long w, long long h) {
  if (w <= 0 || h <= 0) fail(path, "environment map is empty (" + std::to_string(w) + "x" + std::to_string(h) + ")");
  if (w * h > kMaxEnvironmentTexels)
    fail(path, "environment map is absurdly large (" + std::to_string(w) + "x" + std::to_string(h) + " texels)");
}

EnvironmentMap from_rgba_or_rgb(const std::string& path, const float* data, int w, int h, int channels) {
  EnvironmentMap env;
  env.width = w;
  env.height = h;
  env.rgb.resize(static_cast<std::size_t>(w) * h * 3);
  for (std::size_t t = 0; t < static_cast<std::size_t>(w) * h; ++t) {
    for (int c = 0; c < 3; ++c) {
      const float v = data[t * channels + std::min(c, channels - 1)];
      if (!std::isfinite(v))
        fail(path, "environment map has a non-finite texel at (" + std::to_string(t % w) + ", " +
                       std::to_string(t / w) + ")");
      env.rgb[t * 3 + c] = std::max(v, 0.0f);
    }
  }
  return env;
}

// Walks the EXR header attributes (name, type, i32 size, value; an empty name ends a
// header, an empty header ends a multi-part file's list) as OpenEXR will read them, and
// refuses the header unless every attribute's stated size is what its type occupies and
// fits in the file: OpenEXR allocates (and clears) whatever an unknown type's size or a
// preview's width x height states, and reads typed values whatever the size says, so a
// size that disagrees with the type puts its reading out of step with ours.
void check_exr_attribute_sizes(const std::string& path, const std::vector<std::uint8_t>& b) {
  std::size_t at = 8;
  if (b.size() < at) fail(path, "not an OpenEXR image (file too short)");
  const bool multipart = (b[5] & 0x10) != 0;  // version flag bit 12
  auto bad = [&](const std::string& why) { fail(path, "corrupt OpenEXR header (" + why + ")"); };
  auto cstring = [&](const char* what) {
    const std::size_t start = at;
    while (at < b.size() && b[at] != 0) ++at;
    if (at >= b.size() || at - start > 255) bad(what);
    ++at;
    return std::string(reinterpret_cast<const char*>(&b[start]), at - start - 1);
  };
  auto i32 = [&](std::size_t where) {
    std::int32_t v;
    std::memcpy(&v, &b[where], 4);
    return v;
  };
  static const std::map<std::string, std::int64_t> kFixed = {
      {"box2i", 16}, {"box2f", 16}, {"compression", 1}, {"lineOrder", 1}, {"envmap", 1}, {"deepImageState", 1},
      {"float", 4}, {"double", 8}, {"int", 4}, {"v2i", 8}, {"v2f", 8}, {"v2d", 16}, {"v3i", 12}, {"v3f", 12},
      {"v3d", 24}, {"m33f", 36}, {"m33d", 72}, {"m44f", 64}, {"m44d", 128}, {"chromaticities", 32},
      {"keycode", 28}, {"timecode", 8}, {"rational", 8}, {"tiledesc", 9}};
  for (;;) {
    std::size_t attributes = 0;
    for (std::string name = cstring("attribute name"); !name.empty(); name = cstring("attribute name")) {
      const std::string type = cstring("attribute type");
      if (b.size() - at < 4) bad("truncated attribute '" + name + "'");
      const std::int64_t size = i32(at);
      at += 4;
      if (size < 0 || static_cast<std::uint64_t>(size) > b.size() - at)
        bad("attribute '" + name + "' of " + std::to_string(size) + " bytes in a file of " + std::to_string(b.size()));
      const std::size_t end = at + static_cast<std::size_t>(size);
      if (const auto f = kFixed.find(type); f != kFixed.end() && f->second != size)
        bad("attribute '" + name + "' of type " + type + " has size " + std::to_string(size));
      if (type == "chlist") {  // entries (name, 16 bytes) up to an empty name
        std::size_t c = at;
        for (;;) {
          const std::size_t n0 = c;
          while (c < end && b[c] != 0) ++c;
          if (c >= end) bad("channel list overruns its size");
          if (c++ == n0) break;
          c += 16;
        }
        if (c != end) bad("channel list disagrees with its size");
      } else if (type == "preview") {  // u32 width, height, then 4 bytes per pixel
        if (size < 8) bad("preview too short");
        const std::uint64_t w = static_cast<std::uint32_t>(i32(at)), h = static_cast<std::uint32_t>(i32(at + 4));
        if (w * h * 4 + 8 != static_cast<std::uint64_t>(size)) bad("preview size disagrees with its width x height");
      }
      at = end;
      ++attributes;
    }
    if (!multipart || attributes == 0) return;
  }
}

// OpenEXR reads the bytes read through InputFile (io.hpp), never the file by its name.
class MemoryIStream : public Imf::IStream {
 public:
  MemoryIStream(const std::vector<std::uint8_t>& bytes, const std::string& path)
      : Imf::IStream(path.c_str()), bytes_(bytes) {}
  bool read(char c[], int n) override {
    if (n < 0 || static_cast<std::uint64_t>(n) > bytes_.size() - at_)
      throw std::runtime_error("Early end of file (the image is truncated)");
    std::memcpy(c, bytes_.data() + at_, static_cast<std::size_t>(n));
    at_ += static_cast<std::uint64_t>(n);
    return at_ < bytes_.size();
  }
  std::uint64_t tellg() override { return at_; }
  void seekg(std::uint64_t pos) override { at_ = std::min<std::uint64_t>(pos, bytes_.size()); }

 private:
  const std::vector<std::uint8_t>& bytes_;
  std::uint64_t at_ = 0;
};

EnvironmentMap load_exr(const std::string& path, const std::vector<std::uint8_t>& bytes) {
  // OpenEXR (not tinyexr) reads EXR: Blender's maps are DWAB-compressed, which tinyexr
  // cannot decode. The header's data window is checked before any pixel is allocated.
  try {
    {
      // The header alone first: RgbaInputFile reads the chunk offset table, sized by the
      // data window, before we could refuse an absurd size.
      check_exr_attribute_sizes(path, bytes);
      MemoryIStream is(bytes, path);
      int magic = 0, version = 0;
      Imf::Xdr::read<Imf::StreamIO>(is, magic);
      Imf::Xdr::read<Imf::StreamIO>(is, version);
      if (magic != Imf::MAGIC) fail(path, "not an OpenEXR image (wrong magic)");
      Imf::Header header;
      header.readFrom(is, version);
      const Imath::Box2i hw = header.dataWindow();
      check_dimensions(path, static_cast<long long>(hw.max.x) - hw.min.x + 1,
                       static_cast<long long>(hw.max.y) - hw.min.y + 1);
    }
    MemoryIStream stream(bytes, path);
    Imf::RgbaInputFile file(stream);
    const Imath::Box2i dw = file.dataWindow();
    const long long w = static_cast<long long>(dw.max.x) - dw.min.x + 1;
    const long long h = static_cast<long long>(dw.max.y) - dw.min.y + 1;
    check_dimensions(path, w, h);
    std::vector<Imf::Rgba> px(static_cast<std::size_t>(w * h));
    file.setFrameBuffer(px.data() - dw.min.x - dw.min.y * w, 1, static_cast<std::size_t>(w));
    file.readPixels(dw.min.y, dw.max.y);
    std::vector<float> rgb(static_cast<std::size_t>(w * h) * 3);
    for (std::size_t t = 0; t < px.size(); ++t) {
      rgb[t * 3 + 0] = px[t].r;
      rgb[t * 3 + 1] = px[t].g;
      rgb[t * 3 + 2] = px[t].b;
    }
    return from_rgba_or_rgb(path, rgb.data(), static_cast<int>(w), static_cast<int>(h), 3);
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    std::string msg = e.what();
    std::replace(msg.begin(), msg.end(), '\n', ' ');
    fail(path, "cannot read OpenEXR image: " + msg);
  }
}

EnvironmentMap load_hdr(const std::string& path, const std::vector<std::uint8_t>& bytes) {
  if (bytes.size() > static_cast<std::size_t>(INT32_MAX)) fail(path, "Radiance image larger than 2 GB");
  const auto* b = bytes.data();
  const int n = static_cast<int>(bytes.size());
  if (!stbi_is_hdr_from_memory(b, n))
    fail(path, "not a floating-point (Radiance .hdr) image; environment maps must be HDR (.exr or .hdr)");
  int w = 0, h = 0, comp = 0;
  if (!stbi_info_from_memory(b, n, &w, &h, &comp))
    fail(path, std::string("cannot read Radiance header: ") + stbi_failure_reason());
  check_dimensions(path, w, h);
  float* data = stbi_loadf_from_memory(b, n, &w, &h, &comp, 3);
  if (!data) fail(path, std::string("cannot decode Radiance image: ") + stbi_failure_reason());
  try {
    EnvironmentMap env = from_rgba_or_rgb(path, data, w, h, 3);
    stbi_image_free(data);
    return env;
  } catch (...) {
    stbi_image_free(data);
    throw;
  }
}

// ∫_{c0}^{1} P_l(t) dt: 1 - c0 for l = 0, (P_{l-1}(c0) - P_{l+1}(c0)) / (2l+1) otherwise.
double legendre_tail_integral(int l, double c0) {
  if (l == 0) return 1.0 - c0;
  return (std::legendre(l - 1, c0) - std::legendre(l + 1, c0)) / (2.0 * l + 1.0);
}

}  // namespace

EnvironmentMap load_environment(const std::string& path) {
  // InputFile refuses a missing file, a directory, a named pipe, ... before reading.
  const std::vector<std::uint8_t> bytes = read_file(path);
  const std::string ext = lower_extension(path);
  if (ext == ".exr") return load_exr(path, bytes);
  if (ext == ".hdr" || ext == ".pic") return load_hdr(path, bytes);
  // Unknown extension: sniff the magic.
  if (bytes.size() >= 4 && bytes[0] == 0x76 && bytes[1] == 0x2f && bytes[2] == 0x31 && bytes[3] == 0x01)
    return load_exr(path, bytes);
  return load_hdr(path, bytes);
}

Vec3 equirect_direction(double u, double v) {
  const double theta = kPi * v, phi = 2.0 * kPi * (u - 0.5);
  return {std::sin(theta) * std::sin(phi), std::cos(theta), -std::sin(theta) * std::cos(phi)};
}

Eigen::Vector2d equirect_uv(const Vec3& s) {
  const Vec3 d = s.normalized();
  const double theta = std::acos(std::clamp(d.y(), -1.0, 1.0));
  const double phi = std::atan2(d.x(), -d.z());
  return {phi / (2.0 * kPi) + 0.5, theta / kPi};
}

double equirect_texel_solid_angle(int row, int width, int height) {
  return 2.0 * kPi / width * (std::cos(kPi * row / height) - std::cos(kPi * (row + 1) / height));
}

Eigen::Vector3f sample_environment(const EnvironmentMap& env, const Vec3& s) {
  const Eigen::Vector2d uv = equirect_uv(s);
  const double fx = uv.x() * env.width - 0.5, fy = std::clamp(uv.y() * env.height - 0.5, 0.0, env.height - 1.0);
  const int x0 = static_cast<int>(std::floor(fx)), y0 = static_cast<int>(std::floor(fy));
  const float ax = static_cast<float>(fx - x0), ay = static_cast<float>(fy - y0);
  auto wrap = [&](int x) { return ((x % env.width) + env.width) % env.width; };
  const int y1 = std::min(y0 + 1, env.height - 1);
  const Eigen::Vector3f top = (1 - ax) * env.texel(wrap(x0), y0) + ax * env.texel(wrap(x0 + 1), y0);
  const Eigen::Vector3f bot = (1 - ax) * env.texel(wrap(x0), y1) + ax * env.texel(wrap(x0 + 1), y1);
  return (1 - ay) * top + ay * bot;
}

ShLighting project_environment(const EnvironmentMap& env) {
  if (env.width <= 0 || env.height <= 0 || env.rgb.size() != static_cast<std::size_t>(env.width) * env.height * 3)
    throw Error("environment projection: empty or inconsistent map");
  ShLighting L = ShLighting::Zero();
  double y[kShCoeffs];
  for (int row = 0; row < env.height; ++row) {
    const double omega = equirect_texel_solid_angle(row, env.width, env.height);  // true texel solid angle
    ShLighting row_sum = ShLighting::Zero();
    for (int col = 0; col < env.width; ++col) {
      const Vec3 s = equirect_direction((col + 0.5) / env.width, (row + 0.5) / env.height);
      sh_eval_unit(s.x(), s.y(), s.z(), y);
      const Eigen::Vector3f c = env.texel(col, row);
      for (int i = 0; i < kShCoeffs; ++i)
        for (int k = 0; k < 3; ++k) row_sum(i, k) += y[i] * c[k];
    }
    L += omega * row_sum;
  }
  return L;
}

ShLighting rotate_lighting(const ShLighting& L, const Mat3& R) {
  const ShMatrix D = sh_rotation(R).dense();
  return D * L;
}

ShLighting directional_light(const Vec3& d, const Eigen::Vector3d& E) {
  const ShVector y = sh_eval(d);
  return y * E.transpose();
}

ShLighting disc_light(const Vec3& d, double radius, const Eigen::Vector3d& radiance) {
  if (!(radius > 0 && radius <= kPi)) throw Error("disc light: radius must be in (0, π]");
  // Zonal coefficients of the cap indicator about z: g_l = 2π sqrt((2l+1)/4π) ∫_{cos r}^1 P_l;
  // rotated to axis d: L_lm = sqrt(4π/(2l+1)) g_l y_lm(d) = 2π ∫ P_l · y_lm(d).
  const ShVector y = sh_eval(d);
  const double c0 = std::cos(radius);
  ShVector cap;
  for (int i = 0; i < kShCoeffs; ++i) cap(i) = 2.0 * kPi * legendre_tail_integral(sh_band(i), c0) * y(i);
  return cap * radiance.transpose();
}

ShLighting constant_lighting(const Eigen::Vector3d& c) {
  ShLighting L = ShLighting::Zero();
  L.row(0) = std::sqrt(4.0 * kPi) * c.transpose();
  return L;
}

Eigen::Vector3d eval_lighting(const ShLighting& L, const Vec3& s) { return L.transpose() * sh_eval(s); }

}  // namespace zhskin
