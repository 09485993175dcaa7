// Captions for the tools' pictures: text rasterised by FreeType (docs: pprt_tools.h, pprtDrawImageText).
#pragma once
#include <cstdint>
#include <string>

namespace pprt {

// The font file captions use: $PPRT_FONT, else PPRT_TOOLS_FONT.
std::string captionFontPath();
// Draws UTF-8 text in the caption font, pixelSize pixels per em, (x, y) the top-left corner of its box
// (lines of the font's line height), blended by glyph coverage in color, clipped to the image.
// image null: only measures. textWidth, textHeight: null or the box's size in pixels.
void drawText(uint8_t* image, int width, int height, int x, int y, int pixelSize, const std::string& text,
              const uint8_t color[3], int* textWidth, int* textHeight);

}  // namespace pprt
