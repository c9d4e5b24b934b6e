#include "zhskin/runtime/image.hpp"

#include <stb/stb_image_write.h>

#include <algorithm>
#include <cmath>

#include "zhskin/runtime/io.hpp"

namespace zhskin {

void ImageRGB8::paste(const ImageRGB8& src, int x0, int y0) {
  for (int y = 0; y < src.height; ++y) {
    const int ty = y0 + y;
    if (ty < 0 || ty >= height) continue;
    for (int x = 0; x < src.width; ++x) {
      const int tx = x0 + x;
      if (tx < 0 || tx >= width) continue;
      const std::uint8_t* p = &src.rgb[(std::size_t(y) * src.width + x) * 3];
      set(tx, ty, p[0], p[1], p[2]);
    }
  }
}

void write_png(const std::string& path, const ImageRGB8& image) {
  if (image.width <= 0 || image.height <= 0 || image.rgb.size() != std::size_t(image.width) * image.height * 3)
    fail(path, "cannot write an empty or inconsistent image");
  std::vector<std::uint8_t> bytes;
  auto sink = [](void* ctx, void* data, int size) {
    auto* out = static_cast<std::vector<std::uint8_t>*>(ctx);
    const auto* p = static_cast<const std::uint8_t*>(data);
    out->insert(out->end(), p, p + size);
  };
  if (!stbi_write_png_to_func(sink, &bytes, image.width, image.height, 3, image.rgb.data(), image.width * 3))
    fail(path, "PNG encoding failed");
  write_file_atomic(path, bytes);
}

std::uint8_t linear_to_srgb8(float v) {
  v = std::clamp(v, 0.0f, 1.0f);
  const float s = v <= 0.0031308f ? 12.92f * v : 1.055f * std::pow(v, 1.0f / 2.4f) - 0.055f;
  return static_cast<std::uint8_t>(std::lround(s * 255.0f));
}

Eigen::Matrix<std::uint8_t, 3, 1> tonemap_rgb(const Eigen::Vector3f& radiance, float exposure) {
  Eigen::Matrix<std::uint8_t, 3, 1> out;
  for (int c = 0; c < 3; ++c) {
    const float x = std::max(0.0f, radiance[c] * exposure);
    out[c] = linear_to_srgb8(x / (1.0f + x));
  }
  return out;
}

}  // namespace zhskin
