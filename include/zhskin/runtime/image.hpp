// 8-bit RGB images for pictures and reports: PNG output (stb_image_write, written
// atomically), sRGB encoding and a simple tone map for HDR values.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace zhskin {

struct ImageRGB8 {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> rgb;  // row-major from the top, 3 bytes a pixel

  ImageRGB8() = default;
  ImageRGB8(int w, int h, std::uint8_t fill = 0) : width(w), height(h), rgb(std::size_t(w) * h * 3, fill) {}
  void set(int x, int y, std::uint8_t r, std::uint8_t g, std::uint8_t b) {
    std::uint8_t* p = &rgb[(std::size_t(y) * width + x) * 3];
    p[0] = r, p[1] = g, p[2] = b;
  }
  // Copies `src` into this image with its top-left corner at (x0, y0), clipped.
  void paste(const ImageRGB8& src, int x0, int y0);
};

// Writes a PNG atomically (temporary name, then rename). Throws Error naming path.
void write_png(const std::string& path, const ImageRGB8& image);

// Linear value in [0, 1] to an 8-bit sRGB code (clamped).
std::uint8_t linear_to_srgb8(float v);

// Tone map of linear radiance: exposure, then Reinhard x/(1+x), then sRGB.
Eigen::Matrix<std::uint8_t, 3, 1> tonemap_rgb(const Eigen::Vector3f& radiance, float exposure);

}  // namespace zhskin
