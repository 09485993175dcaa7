#include "cluster/timeline.h"

#include <stb/stb_easy_font.h>
#include <stb/stb_image_write.h>

#include <algorithm>
#include <cstdio>
#include <cstring>

#include "core/common.h"
#include "io/pprt_file.h"

namespace pprt::cluster {

void writeTimelineCsv(const std::string& path, const std::vector<Interval>& v) {
  writeAtomically(path, [&](const std::string& tmp) {
    FILE* f = std::fopen(tmp.c_str(), "w");
    if (!f) fail(PPRT_ERROR_IO, "cannot write " + path);
    std::fprintf(f, "rank,level,pass,bounce,start_ms,end_ms\n");
    for (const Interval& i : v)
      std::fprintf(f, "%d,%d,%s,%d,%.3f,%.3f\n", i.rank, i.level, i.pass.c_str(), i.bounce, i.startMs, i.endMs);
    if (std::fclose(f) != 0) fail(PPRT_ERROR_IO, "cannot write " + path);
  });
}

void writePublicationsCsv(const std::string& path, const std::vector<Publication>& pubs) {
  writeAtomically(path, [&](const std::string& tmp) {
    FILE* f = std::fopen(tmp.c_str(), "w");
    if (!f) fail(PPRT_ERROR_IO, "cannot write " + path);
    std::fprintf(f, "level,directions,mode,published_ms\n");
    for (const Publication& p : pubs) std::fprintf(f, "%d,%d,%s,%.3f\n", p.level, p.cells, p.mode.c_str(), p.ms);
    if (std::fclose(f) != 0) fail(PPRT_ERROR_IO, "cannot write " + path);
  });
}

namespace {

struct Image {
  int w, h;
  std::vector<unsigned char> px;
  Image(int w_, int h_) : w(w_), h(h_), px(size_t(w_) * h_ * 3, 255) {}
  void rect(int x0, int y0, int x1, int y1, const unsigned char c[3]) {
    x0 = std::max(0, x0), y0 = std::max(0, y0), x1 = std::min(w, x1), y1 = std::min(h, y1);
    for (int y = y0; y < y1; ++y)
      for (int x = x0; x < x1; ++x) std::memcpy(&px[(size_t(y) * w + x) * 3], c, 3);
  }
  // stb_easy_font emits quads; each is an axis-aligned rectangle, drawn scaled.
  void text(int x, int y, const std::string& s, int scale = 2) {
    static char buf[60000];
    std::string copy = s;
    unsigned char col[4] = {0, 0, 0, 255};
    int quads = stb_easy_font_print(0, 0, &copy[0], col, buf, sizeof buf);
    const unsigned char black[3] = {0, 0, 0};
    for (int q = 0; q < quads; ++q) {
      float* v = reinterpret_cast<float*>(buf + q * 64);
      float x0 = v[0], y0 = v[1], x1 = v[8], y1 = v[9];  // vertices 0 and 2 (16 bytes each)
      rect(x + int(x0 * scale), y + int(y0 * scale), x + int(x1 * scale), y + int(y1 * scale), black);
    }
  }
};

void colourOf(const std::string& pass, unsigned char c[3]) {
  auto set = [&](int r, int g, int b) { c[0] = (unsigned char)r, c[1] = (unsigned char)g, c[2] = (unsigned char)b; };
  if (pass == "trace") set(200, 200, 200);
  else if (pass == "ds") set(150, 150, 150);
  else if (pass == "master-ir") set(0, 0, 0);
  else if (pass == "ir") set(40, 60, 140);
  else if (pass == "bcast") set(230, 140, 30);
  else if (pass == "assemble") set(120, 170, 90);
  else if (pass == "publish") set(60, 140, 60);
  else set(180, 120, 200);
}

}  // namespace

void drawTimelinePng(const std::string& path, const std::vector<Interval>& v, const std::vector<Publication>& pubs,
                     int ranks, const std::string& title) {
  double tmax = 1;
  for (const Interval& i : v) tmax = std::max(tmax, i.endMs);
  for (const Publication& p : pubs) tmax = std::max(tmax, p.ms);
  const int left = 110, right = 30, top = 70, rowH = 34, gap = 10, legendH = 60;
  const int W = 1400, H = top + ranks * (rowH + gap) + 40 + legendH;
  Image img(W, H);
  const double sx = double(W - left - right) / tmax;
  img.text(10, 8, title, 2);
  // Time axis with ticks at a round step.
  double step = 1;
  while (tmax / step > 12) step *= (std::to_string(int(step))[0] == '2' ? 2.5 : 2);
  const unsigned char grid[3] = {225, 225, 235}, black[3] = {0, 0, 0}, red[3] = {210, 30, 30};
  const int axisY = top + ranks * (rowH + gap);
  for (double t = 0; t <= tmax + 1e-9; t += step) {
    int x = left + int(t * sx);
    img.rect(x, top - 4, x + 1, axisY, grid);
    char b[32];
    std::snprintf(b, sizeof b, "%g", t >= 1000 ? t / 1000 : t);
    img.text(x - 8, axisY + 4, b + std::string(t >= 1000 ? "s" : "ms"), 2);
  }
  for (int r = 0; r < ranks; ++r) {
    int y = top + r * (rowH + gap);
    img.text(8, y + 10, r == 0 ? "master" : "rank " + std::to_string(r), 2);
    img.rect(left, y + rowH, W - right, y + rowH + 1, grid);
  }
  for (const Interval& i : v) {
    if (i.rank < 0 || i.rank >= ranks) continue;
    unsigned char c[3];
    colourOf(i.pass, c);
    int y = top + i.rank * (rowH + gap);
    int x0 = left + int(i.startMs * sx), x1 = std::max(x0 + 1, left + int(i.endMs * sx));
    img.rect(x0, y, x1, y + rowH, c);
  }
  // Publications: a red tick across the master's row, labelled with level and time.
  for (size_t k = 0; k < pubs.size(); ++k) {
    const Publication& p = pubs[k];
    int x = left + int(p.ms * sx);
    img.rect(x - 1, top - 20, x + 2, top + rowH, red);
    char b[64];
    std::snprintf(b, sizeof b, "L%d %.0fms", p.level, p.ms);
    img.text(x + 3, top - 22 - int(k % 2) * 14, b, 2);
  }
  // Legend.
  const char* names[] = {"trace", "ds", "ir", "master-ir", "bcast", "assemble", "publish"};
  const char* labels[] = {"trace (workers)", "DS rows", "IR (workers)", "DS+IR (master)", "broadcast", "assemble",
                          "publish"};
  int lx = left, ly = H - legendH + 20;
  for (int k = 0; k < 7; ++k) {
    unsigned char c[3];
    colourOf(names[k], c);
    img.rect(lx, ly, lx + 18, ly + 14, c);
    img.rect(lx, ly, lx + 18, ly + 1, black);
    img.text(lx + 24, ly, labels[k], 2);
    lx += 24 + int(std::strlen(labels[k])) * 12 + 30;
  }
  writeAtomically(path, [&](const std::string& tmp) {
    if (!stbi_write_png(tmp.c_str(), W, H, 3, img.px.data(), W * 3)) fail(PPRT_ERROR_IO, "cannot write " + path);
  });
}

}  // namespace pprt::cluster
