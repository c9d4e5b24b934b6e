// Text drawing for the pictures (picture_text.hpp): stb_easy_font quads, filled as rectangles.
#include "picture_text.hpp"

#include <stb/stb_easy_font.h>

namespace zhskin::cli {

void draw_text(ImageRGB8& img, int x, int y, const std::string& text, int scale, std::uint8_t grey) {
  static char buffer[200000];
  std::string copy = text;
  const int quads = stb_easy_font_print(0, 0, copy.data(), nullptr, buffer, sizeof buffer);
  for (int q = 0; q < quads; ++q) {
    const float* v = reinterpret_cast<const float*>(buffer + q * 4 * 16);  // 4 vertices of 16 bytes
    const float x0 = v[0], y0 = v[1], x1 = v[2 * 4], y1 = v[2 * 4 + 1];  // corners 0 and 2
    for (int py = int(y0 * scale); py < int(y1 * scale); ++py)
      for (int px = int(x0 * scale); px < int(x1 * scale); ++px) {
        const int X = x + px, Y = y + py;
        if (X >= 0 && Y >= 0 && X < img.width && Y < img.height) img.set(X, Y, grey, grey, grey);
      }
  }
}

int text_width(const std::string& text, int scale) {
  std::string copy = text;
  return stb_easy_font_width(copy.data()) * scale;
}

}  // namespace zhskin::cli
