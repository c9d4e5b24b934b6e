// Text in `zhskin render`'s pictures (the captions under the --compare panels): stb_easy_font's
// bitmap font, its quads filled as rectangles, `scale` pixels per font unit.
#pragma once

#include <cstdint>
#include <string>

#include "zhskin/runtime/image.hpp"

namespace zhskin::cli {

// Draws `text` in grey level `grey` with its top left corner at (x, y), clipped to the image.
void draw_text(ImageRGB8& img, int x, int y, const std::string& text, int scale, std::uint8_t grey);

// The width in pixels that draw_text gives `text` at `scale`.
int text_width(const std::string& text, int scale);

}  // namespace zhskin::cli
