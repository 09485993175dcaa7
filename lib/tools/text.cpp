#include "tools/text.h"

#include <ft2build.h>
#include FT_FREETYPE_H

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <vector>

#include "api/entry.h"
#include "tools/image.h"
#include "tools/pprt_tools.h"

namespace pprt {

namespace {

// One FreeType library and face per call: captions are few, and nothing is shared between threads.
struct Font {
  FT_Library library = nullptr;
  FT_Face face = nullptr;

  Font(const std::string& path, int pixelSize) {
    if (!std::ifstream(path))
      fail(PPRT_ERROR_IO, path + ": caption font not found (install Debian's fonts-dejavu-core, or set PPRT_FONT "
                                 "to a TrueType font)");
    if (FT_Init_FreeType(&library)) fail(PPRT_ERROR_UNKNOWN, "FreeType failed to initialise");
    if (FT_New_Face(library, path.c_str(), 0, &face))
      fail(PPRT_ERROR_IO, path + ": not a font FreeType can read (set PPRT_FONT to a TrueType font)");
    if (FT_Set_Pixel_Sizes(face, 0, FT_UInt(pixelSize)))
      fail(PPRT_ERROR_IO, path + ": the font has no size of " + std::to_string(pixelSize) + " pixels");
  }
  ~Font() {
    if (face) FT_Done_Face(face);
    if (library) FT_Done_FreeType(library);
  }
  Font(const Font&) = delete;
  Font& operator=(const Font&) = delete;
};

// Code points of UTF-8 text; malformed sequences are an error rather than boxes in a caption.
std::vector<char32_t> decodeUtf8(const std::string& text) {
  std::vector<char32_t> out;
  for (size_t i = 0; i < text.size();) {
    const unsigned char c = static_cast<unsigned char>(text[i]);
    const int extra = c < 0x80 ? 0 : (c >> 5) == 6 ? 1 : (c >> 4) == 14 ? 2 : (c >> 3) == 30 ? 3 : -1;
    if (extra < 0 || i + size_t(extra) >= text.size())
      fail(PPRT_ERROR_INVALID_ARGUMENT, "text is not valid UTF-8 (byte " + std::to_string(i) + ")");
    char32_t cp = extra == 0 ? c : char32_t(c & (0x3f >> extra));
    for (int k = 1; k <= extra; ++k) {
      const unsigned char d = static_cast<unsigned char>(text[i + size_t(k)]);
      if ((d >> 6) != 2) fail(PPRT_ERROR_INVALID_ARGUMENT, "text is not valid UTF-8 (byte " + std::to_string(i) + ")");
      cp = (cp << 6) | (d & 0x3f);
    }
    if (cp < 32 && cp != '\n') fail(PPRT_ERROR_INVALID_ARGUMENT, "text contains a control character");
    out.push_back(cp);
    i += size_t(extra) + 1;
  }
  return out;
}

int ceilPixels(FT_Pos v) { return int((v + 63) >> 6); }  // 26.6 fixed point

}  // namespace

std::string captionFontPath() {
  const char* env = std::getenv("PPRT_FONT");
  return env && *env ? env : PPRT_TOOLS_FONT;
}

void drawText(uint8_t* image, int width, int height, int x, int y, int pixelSize, const std::string& text,
              const uint8_t color[3], int* textWidth, int* textHeight) {
  if (pixelSize < 4 || pixelSize > 512) fail(PPRT_ERROR_INVALID_ARGUMENT, "text size must be in 4..512 pixels");
  const std::vector<char32_t> codes = decodeUtf8(text);
  const std::string path = captionFontPath();
  Font font(path, pixelSize);
  const FT_Size_Metrics& m = font.face->size->metrics;
  const int ascender = ceilPixels(m.ascender), descender = ceilPixels(-m.descender), lineHeight = ceilPixels(m.height);
  int lines = 1, widest = 0;
  FT_Pos pen = 0;  // 26.6
  for (char32_t cp : codes) {
    if (cp == '\n') {
      widest = std::max(widest, ceilPixels(pen));
      pen = 0;
      ++lines;
      continue;
    }
    if (FT_Load_Char(font.face, cp, image ? FT_LOAD_RENDER : FT_LOAD_DEFAULT))
      fail(PPRT_ERROR_IO, path + ": FreeType cannot load the glyph of U+" + std::to_string(uint32_t(cp)));
    const FT_GlyphSlot g = font.face->glyph;
    if (image) {
      const FT_Bitmap& b = g->bitmap;
      const int left = x + ceilPixels(pen) + g->bitmap_left;
      const int top = y + (lines - 1) * lineHeight + ascender - g->bitmap_top;
      for (int row = 0; row < int(b.rows); ++row)
        for (int col = 0; col < int(b.width); ++col) {
          const int px = left + col, py = top + row;
          if (px < 0 || py < 0 || px >= width || py >= height) continue;
          const int a = b.buffer[row * b.pitch + col];
          uint8_t* o = &image[3 * (size_t(py) * width + px)];
          for (int c = 0; c < 3; ++c) o[c] = uint8_t((o[c] * (255 - a) + color[c] * a + 127) / 255);
        }
    }
    pen += g->advance.x;
  }
  widest = std::max(widest, ceilPixels(pen));
  if (textWidth) *textWidth = widest;
  if (textHeight) *textHeight = (lines - 1) * lineHeight + ascender + descender;
}

}  // namespace pprt

using namespace pprt;
using pprt::api::guard;
using pprt::api::requireNonNull;

extern "C" {

PPRTError pprtDrawImageText(uint8_t* srgb, int width, int height, int x, int y, int pixelSize, const char* text,
                            uint8_t r, uint8_t g, uint8_t b, int* textWidth, int* textHeight) {
  return guard(nullptr, [&] {
    requireNonNull(text, "text");
    if (srgb) checkImageSize(width, height);
    const uint8_t colour[3] = {r, g, b};
    drawText(srgb, width, height, x, y, pixelSize, text, colour, textWidth, textHeight);
  });
}

}  // extern "C"
