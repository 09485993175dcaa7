// A small raster plotter for the time-error benchmark: log-log panels with lines, markers, text
// (stb_easy_font's segment font, scaled) and a legend, written as PNG by stb_image_write. No
// dependencies beyond stb, so the benchmark draws its own figure on any machine.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-function"
#pragma GCC diagnostic ignored "-Wmissing-field-initializers"
#pragma GCC diagnostic ignored "-Wsign-compare"
#define STB_IMAGE_WRITE_STATIC
#define STB_IMAGE_WRITE_IMPLEMENTATION
#include <stb_image_write.h>
#include <stb_easy_font.h>
#pragma GCC diagnostic pop

namespace tve {

struct Rgb {
  uint8_t r, g, b;
};

class Canvas {
public:
  Canvas(int w, int h) : w_(w), h_(h), px_(size_t(w) * h * 3, 255) {}
  int width() const { return w_; }
  int height() const { return h_; }

  void dot(int x, int y, Rgb c) {
    if (x < 0 || y < 0 || x >= w_ || y >= h_) return;
    uint8_t* p = &px_[(size_t(y) * w_ + x) * 3];
    p[0] = c.r;
    p[1] = c.g;
    p[2] = c.b;
  }
  void rect(double x0, double y0, double x1, double y1, Rgb c) {
    int a = int(std::floor(std::min(x0, x1))), b = int(std::ceil(std::max(x0, x1)));
    int d = int(std::floor(std::min(y0, y1))), e = int(std::ceil(std::max(y0, y1)));
    for (int y = d; y < e; ++y)
      for (int x = a; x < b; ++x) dot(x, y, c);
  }
  // A line of the given width (square pen), optionally dashed (dash length in pixels).
  void line(double x0, double y0, double x1, double y1, Rgb c, double width = 1.5, double dash = 0) {
    double len = std::hypot(x1 - x0, y1 - y0);
    int steps = std::max(1, int(len * 2));
    for (int i = 0; i <= steps; ++i) {
      double t = double(i) / steps;
      if (dash > 0 && std::fmod(t * len, 2 * dash) > dash) continue;
      double x = x0 + (x1 - x0) * t, y = y0 + (y1 - y0) * t;
      rect(x - width / 2, y - width / 2, x + width / 2, y + width / 2, c);
    }
  }
  void marker(double x, double y, Rgb c, int shape, double r = 3.5) {
    if (shape == 0) rect(x - r, y - r, x + r, y + r, c);
    else {
      for (int dy = -int(r) - 1; dy <= int(r) + 1; ++dy)
        for (int dx = -int(r) - 1; dx <= int(r) + 1; ++dx) {
          bool in = shape == 1 ? dx * dx + dy * dy <= r * r : std::abs(dx) + std::abs(dy) <= r + 0.5;
          if (in) dot(int(std::lround(x)) + dx, int(std::lround(y)) + dy, c);
        }
    }
  }
  // Text with its top-left corner at (x, y); scale multiplies the ~7-pixel-high font.
  void text(double x, double y, const std::string& s, Rgb c, double scale = 1.5) {
    static char buffer[200000];
    int quads = stb_easy_font_print(0, 0, const_cast<char*>(s.c_str()), nullptr, buffer, sizeof buffer);
    for (int q = 0; q < quads; ++q) {
      const float* v = reinterpret_cast<const float*>(buffer + q * 4 * 16);
      float qx0 = v[0], qy0 = v[1], qx1 = v[0], qy1 = v[1];
      for (int k = 1; k < 4; ++k) {
        const float* p = reinterpret_cast<const float*>(buffer + (q * 4 + k) * 16);
        qx0 = std::min(qx0, p[0]);
        qx1 = std::max(qx1, p[0]);
        qy0 = std::min(qy0, p[1]);
        qy1 = std::max(qy1, p[1]);
      }
      rect(x + qx0 * scale, y + qy0 * scale, x + qx1 * scale, y + qy1 * scale, c);
    }
  }
  static double textWidth(const std::string& s, double scale = 1.5) {
    return stb_easy_font_width(const_cast<char*>(s.c_str())) * scale;
  }
  bool writePng(const std::string& path) const {
    return stbi_write_png(path.c_str(), w_, h_, 3, px_.data(), w_ * 3) != 0;
  }

private:
  int w_, h_;
  std::vector<uint8_t> px_;
};

// A log-log panel: data coordinates (x, y > 0) to pixels.
struct LogPanel {
  double left, top, width, height;  // the plot area in pixels
  double x0, x1, y0, y1;            // data range (decades are drawn at powers of ten)
  double px(double x) const { return left + (std::log10(x) - std::log10(x0)) / (std::log10(x1) - std::log10(x0)) * width; }
  double py(double y) const {
    return top + height - (std::log10(y) - std::log10(y0)) / (std::log10(y1) - std::log10(y0)) * height;
  }
  bool inside(double x, double y) const { return x >= x0 && x <= x1 && y >= y0 && y <= y1; }

  static std::string label(double v) {
    char b[32];
    if (v >= 1) std::snprintf(b, sizeof b, "%g", v);
    else std::snprintf(b, sizeof b, "%g", v);
    return b;
  }
  void axes(Canvas& c, const std::string& title, const std::string& xTitle, const std::string& yTitle) const {
    const Rgb grid{225, 225, 225}, minor{242, 242, 242}, ink{40, 40, 40};
    for (double d = std::pow(10.0, std::floor(std::log10(x0))); d <= x1; d *= 10)
      for (int k = 1; k <= 9; ++k) {
        double x = d * k;
        if (x < x0 || x > x1) continue;
        c.line(px(x), top, px(x), top + height, k == 1 ? grid : minor, 1.0);
        if (k == 1) c.text(px(x) - Canvas::textWidth(label(x)) / 2, top + height + 6, label(x), ink);
      }
    for (double d = std::pow(10.0, std::floor(std::log10(y0))); d <= y1; d *= 10)
      for (int k = 1; k <= 9; ++k) {
        double y = d * k;
        if (y < y0 || y > y1) continue;
        c.line(left, py(y), left + width, py(y), k == 1 ? grid : minor, 1.0);
        if (k == 1) c.text(left - 6 - Canvas::textWidth(label(y)), py(y) - 5, label(y), ink);
      }
    c.line(left, top, left + width, top, ink, 1.0);
    c.line(left, top + height, left + width, top + height, ink, 1.0);
    c.line(left, top, left, top + height, ink, 1.0);
    c.line(left + width, top, left + width, top + height, ink, 1.0);
    c.text(left + width / 2 - Canvas::textWidth(title, 1.8) / 2, top - 20, title, ink, 1.8);
    c.text(left + width / 2 - Canvas::textWidth(xTitle) / 2, top + height + 22, xTitle, ink);
    c.text(left - 60, top - 40, yTitle, ink);
  }
  // A polyline through the points inside the range, with markers.
  void series(Canvas& c, const std::vector<std::pair<double, double>>& pts, Rgb col, int shape, double dash = 0) const {
    for (size_t i = 1; i < pts.size(); ++i)
      if (inside(pts[i - 1].first, pts[i - 1].second) && inside(pts[i].first, pts[i].second))
        c.line(px(pts[i - 1].first), py(pts[i - 1].second), px(pts[i].first), py(pts[i].second), col, 1.8, dash);
    for (auto& p : pts)
      if (inside(p.first, p.second)) c.marker(px(p.first), py(p.second), col, shape);
  }
};

}  // namespace tve
