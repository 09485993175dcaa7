// Pictures: a convex sphere under a constant sky renders as rho * L0 on the object and L0 behind it
// (linear, tone-mapped, EXR and PNG read back); lat-long previews use OpenEXR's pixel directions;
// renders are deterministic; back faces are black; errors leave no files.
#include <catch2/catch.hpp>

#include <ImathBox.h>
#include <ImfChannelList.h>
#include <ImfEnvmap.h>
#include <ImfFrameBuffer.h>
#include <ImfInputFile.h>
#include <ImfRgbaFile.h>
#include <ImfStandardAttributes.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include <stb/stb_image.h>

#include "envmap/envmap.h"
#include "pprt/pprt.h"
#include "sphere/cells.h"
#include "support.h"
#include "api_util.h"
#include "tools/image.h"
#include "tools/pprt_tools.h"
#include "tools/render.h"

namespace fs = std::filesystem;

namespace {

struct Device {
  PPRTDevice dev = nullptr;
  explicit Device(int64_t threads = 0) {
    REQUIRE(pprtNewDevice(&dev) == PPRT_ERROR_NONE);
    REQUIRE(pprtSetDeviceInt(dev, "threads", threads) == PPRT_ERROR_NONE);
    REQUIRE(pprtCommitDevice(dev) == PPRT_ERROR_NONE);
  }
  ~Device() { pprtReleaseDevice(dev); }
};

PPRTTransport bakeMesh(PPRTDevice dev, const pprt_test::Mesh& m, int level, float albedo) {
  PPRTScene s = nullptr;
  REQUIRE(pprtNewSceneFromArrays(dev, m.positions.data(), m.positions.size() / 3, m.triangles.data(),
                                 m.triangles.size() / 3, nullptr, &s) == PPRT_ERROR_NONE);
  REQUIRE(pprtSetSceneAlbedo(s, albedo, albedo, albedo) == PPRT_ERROR_NONE);
  PPRTBake b = nullptr;
  REQUIRE(pprtNewBake(s, &b) == PPRT_ERROR_NONE);
  REQUIRE(pprtSetBakeInt(b, "level", level) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitBake(b) == PPRT_ERROR_NONE);
  PPRTTransport t = nullptr;
  REQUIRE(pprtExecuteBake(b, &t) == PPRT_ERROR_NONE);
  pprtReleaseBake(b);
  pprtReleaseScene(s);
  return t;
}

PPRTEnvironment environment(PPRTDevice dev, const std::string& spec) {
  PPRTEnvironment e = nullptr;
  REQUIRE(pprtNewEnvironment(dev, spec.c_str(), &e) == PPRT_ERROR_NONE);
  REQUIRE(pprtCommitEnvironment(e) == PPRT_ERROR_NONE);
  return e;
}

std::vector<float> relight(PPRTTransport t, PPRTEnvironment e) {
  int64_t nv = 0;
  REQUIRE(pprtGetTransportInt(t, "vertices", &nv) == PPRT_ERROR_NONE);
  std::vector<float> rgb(size_t(3 * nv));
  REQUIRE(pprtRelight(t, e, rgb.data(), rgb.size()) == PPRT_ERROR_NONE);
  return rgb;
}

std::vector<float> readExr(const std::string& path, int* w, int* h) {
  Imf::InputFile file(path.c_str());
  Imath::Box2i dw = file.header().dataWindow();
  *w = dw.max.x - dw.min.x + 1;
  *h = dw.max.y - dw.min.y + 1;
  std::vector<float> rgb(size_t(3) * *w * *h);
  Imf::FrameBuffer fb;
  const char* names[3] = {"R", "G", "B"};
  for (int c = 0; c < 3; ++c)
    fb.insert(names[c], Imf::Slice(Imf::FLOAT, (char*)(rgb.data() + c), 3 * sizeof(float), size_t(3) * *w * sizeof(float)));
  file.setFrameBuffer(fb);
  file.readPixels(dw.min.y, dw.max.y);
  return rgb;
}

size_t filesIn(const std::string& dir) {
  size_t n = 0;
  for (auto& e : fs::directory_iterator(dir)) (void)e, ++n;
  return n;
}

}  // namespace

TEST_CASE("a convex sphere under constant:L0 renders rho*L0 on the object and L0 behind it", "[render]") {
  Device d;
  const float rho = 0.8f, L0[3] = {0.3f, 0.6f, 1.2f};
  PPRTTransport t = bakeMesh(d.dev, pprt_test::icosphere(3), 2, rho);
  PPRTEnvironment env = environment(d.dev, "constant:0.3,0.6,1.2");
  std::vector<float> radiance = relight(t, env);

  const int W = 96, H = 80;
  PPRTCamera cam;
  REQUIRE(pprtRenderDefaultCamera(t, 30, 20, 0, 30, double(W) / H, &cam) == PPRT_ERROR_NONE);
  std::vector<float> rgb(size_t(3) * W * H), cov(size_t(W) * H);
  REQUIRE(pprtRenderImage(t, radiance.data(), radiance.size(), env, &cam, W, H, 2, rgb.data(), cov.data()) == PPRT_ERROR_NONE);

  const double ev = -1.0;  // fixed: object 0.8 * L0 / 2, background L0 / 2, nothing clipped
  std::vector<uint8_t> toned(rgb.size());
  REQUIRE(pprtToneMapImage(rgb.data(), W, H, ev, toned.data()) == PPRT_ERROR_NONE);
  int object = 0, background = 0, minX = W, maxX = -1, minY = H, maxY = -1;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const size_t i = size_t(y) * W + x;
      if (cov[i] > 0) {
        minX = std::min(minX, x), maxX = std::max(maxX, x), minY = std::min(minY, y), maxY = std::max(maxY, y);
      }
      if (cov[i] != 1.0f && cov[i] != 0.0f) continue;  // silhouette pixels mix the two
      const bool obj = cov[i] == 1.0f;
      (obj ? object : background)++;
      for (int c = 0; c < 3; ++c) {
        const double expect = obj ? double(rho) * L0[c] : L0[c];
        INFO("pixel " << x << "," << y << " channel " << c);
        REQUIRE(std::fabs(rgb[3 * i + c] - expect) <= 1e-4 * expect);
        REQUIRE(std::abs(int(toned[3 * i + c]) - int(pprt::linearToSrgb8(expect * 0.5))) <= 1);
      }
    }
  CHECK(object > W * H / 8);
  CHECK(background > W * H / 4);
  // The default camera frames the mesh: it fills most of the frame without touching the border.
  CHECK(minX > 0);
  CHECK(minY > 0);
  CHECK(maxX < W - 1);
  CHECK(maxY < H - 1);
  CHECK(maxY - minY + 1 > H / 2);  // the box (not the sphere) fits the frame, seen obliquely

  std::string dir = pprt_test::tempDir();
  SECTION("the linear EXR holds the float image") {
    std::string path = dir + "/sphere.exr";
    REQUIRE(pprtWriteImageEXR(path.c_str(), rgb.data(), W, H) == PPRT_ERROR_NONE);
    int w = 0, h = 0;
    std::vector<float> back = readExr(path, &w, &h);
    REQUIRE(w == W);
    REQUIRE(h == H);
    CHECK(std::memcmp(back.data(), rgb.data(), rgb.size() * sizeof(float)) == 0);
  }
  SECTION("the PNG is valid and reads back with the right size and content") {
    std::string path = dir + "/sphere.png";
    REQUIRE(pprtWriteImagePNG(path.c_str(), toned.data(), W, H) == PPRT_ERROR_NONE);
    int w = 0, h = 0, n = 0;
    unsigned char* px = stbi_load(path.c_str(), &w, &h, &n, 3);
    REQUIRE(px != nullptr);
    CHECK(w == W);
    CHECK(h == H);
    CHECK(n == 3);
    CHECK(std::memcmp(px, toned.data(), toned.size()) == 0);
    stbi_image_free(px);
    CHECK(filesIn(dir) == 1);  // no temporary left behind
  }
  pprtReleaseEnvironment(env);
  pprtReleaseTransport(t);
}

TEST_CASE("renders are deterministic: bit-identical across runs and thread counts", "[render]") {
  Device d, d1(1);
  // A sphere on a plane: shadows and interreflection, under a non-constant sky.
  pprt_test::Mesh m = pprt_test::merge(pprt_test::translate(pprt_test::icosphere(2), 0, 1.0, 0), pprt_test::plane(3, 4));
  PPRTTransport t = bakeMesh(d.dev, m, 1, 0.7f);
  PPRTEnvironment env = environment(d.dev, "sky");
  std::vector<float> radiance = relight(t, env);
  const int W = 64, H = 48;
  PPRTCamera cam;
  REQUIRE(pprtRenderDefaultCamera(t, -40, 25, 0, 40, double(W) / H, &cam) == PPRT_ERROR_NONE);
  auto render = [&](PPRTTransport tt, PPRTEnvironment ee) {
    std::vector<float> rgb(size_t(3) * W * H);
    REQUIRE(pprtRenderImage(tt, radiance.data(), radiance.size(), ee, &cam, W, H, 3, rgb.data(), nullptr) == PPRT_ERROR_NONE);
    return rgb;
  };
  std::vector<float> a = render(t, env), b = render(t, env);
  CHECK(std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0);
  // The same transport on a one-thread device.
  std::string path = pprt_test::tempDir() + "/t.pprt";
  REQUIRE(pprtSaveTransport(t, path.c_str()) == PPRT_ERROR_NONE);
  PPRTTransport t1 = nullptr;
  REQUIRE(pprtLoadTransport(d1.dev, path.c_str(), &t1) == PPRT_ERROR_NONE);
  PPRTEnvironment env1 = environment(d1.dev, "sky");
  std::vector<float> c = render(t1, env1);
  CHECK(std::memcmp(a.data(), c.data(), a.size() * sizeof(float)) == 0);
  // The picture is not trivially constant.
  float lo = a[0], hi = a[0];
  for (float v : a) lo = std::min(lo, v), hi = std::max(hi, v);
  CHECK(hi > 2 * lo);
  pprtReleaseEnvironment(env1);
  pprtReleaseTransport(t1);
  pprtReleaseEnvironment(env);
  pprtReleaseTransport(t);
}

TEST_CASE("back faces are black; coverage counts rays that hit", "[render]") {
  Device d;
  PPRTTransport t = bakeMesh(d.dev, pprt_test::plane(1, 2), 0, 0.8f);  // normal +Y
  PPRTEnvironment env = environment(d.dev, "constant:1,1,1");
  std::vector<float> radiance = relight(t, env);
  const int W = 32, H = 32;
  for (double elevation : {40.0, -40.0}) {
    PPRTCamera cam;
    REQUIRE(pprtRenderDefaultCamera(t, 0, elevation, 0, 30, 1.0, &cam) == PPRT_ERROR_NONE);
    std::vector<float> rgb(size_t(3) * W * H), cov(size_t(W) * H);
    REQUIRE(pprtRenderImage(t, radiance.data(), radiance.size(), env, &cam, W, H, 1, rgb.data(), cov.data()) == PPRT_ERROR_NONE);
    int hits = 0;
    for (size_t i = 0; i < cov.size(); ++i) {
      if (cov[i] != 1.0f) {
        CHECK(rgb[3 * i] == 1.0f);
        continue;
      }
      ++hits;
      // From above the lit side (0.8 under a unit sky, half a hemisphere: rho * L0 = 0.8), from below nothing.
      CHECK(rgb[3 * i] == Approx(elevation > 0 ? 0.8 : 0.0).margin(1e-4));
    }
    CHECK(hits > W * H / 4);
  }
  pprtReleaseEnvironment(env);
  pprtReleaseTransport(t);
}

TEST_CASE("lat-long preview pixels map to the directions OpenEXR's LatLongMap gives", "[render][env]") {
  const int W = 16, H = 8;
  const Imath::Box2i window(Imath::V2i(0, 0), Imath::V2i(W - 1, H - 1));
  for (auto p : {std::pair<int, int>{0, 0}, {W - 1, H - 1}, {5, 3}, {W / 2, H / 2}}) {
    const Imath::V3f e = Imf::LatLongMap::direction(window, Imath::V2f(float(p.first), float(p.second)));
    const pprt::Vec3 ours = pprt::latLongPixelDirection(W, H, p.first, p.second);
    const double l = std::sqrt(double(e.x) * e.x + double(e.y) * e.y + double(e.z) * e.z);
    INFO("pixel " << p.first << "," << p.second);
    CHECK(ours.x == Approx(e.x / l).margin(1e-6));
    CHECK(ours.y == Approx(e.y / l).margin(1e-6));
    CHECK(ours.z == Approx(e.z / l).margin(1e-6));
  }
  // Pixel (0, 0): latitude +pi/2, the +Y pole.
  CHECK(pprt::latLongPixelDirection(W, H, 0, 0).y == Approx(1.0).margin(1e-6));

  // End to end: a lat-long map previewed at its own size shows its own texels (interior columns and
  // rows: OpenEXR's first and last columns are the same meridian, the rows 0 and H-1 the poles).
  Device d;
  std::string path = pprt_test::tempDir() + "/ll.exr";
  {
    std::vector<Imf::Rgba> px(size_t(W) * H);
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) px[size_t(y) * W + x] = Imf::Rgba(half(1 + x), half(1 + y), half(0.5f), half(1));
    Imf::Header header(W, H);
    Imf::addEnvmap(header, Imf::ENVMAP_LATLONG);
    Imf::RgbaOutputFile out(path.c_str(), header, Imf::WRITE_RGBA);
    out.setFrameBuffer(px.data(), 1, W);
    out.writePixels(H);
  }
  PPRTEnvironment env = environment(d.dev, path);
  std::vector<float> map(size_t(3) * W * H);
  REQUIRE(pprtRenderEnvironmentImage(env, -1, W, H, map.data()) == PPRT_ERROR_NONE);
  for (int y = 1; y < H - 1; ++y)
    for (int x = 1; x < W - 1; ++x) {
      INFO("pixel " << x << "," << y);
      CHECK(map[3 * (size_t(y) * W + x)] == Approx(1 + x).margin(1e-3));
      CHECK(map[3 * (size_t(y) * W + x) + 1] == Approx(1 + y).margin(1e-3));
    }
  // The level-r preview shows the mean of the cell containing each pixel's OpenEXR direction.
  const int level = 1;
  std::vector<float> cells(size_t(3) * pprt::cellCount(level)), proj(size_t(3) * 64 * 32);
  REQUIRE(pprtProjectEnvironment(env, level, cells.data(), cells.size()) == PPRT_ERROR_NONE);
  REQUIRE(pprtRenderEnvironmentImage(env, level, 64, 32, proj.data()) == PPRT_ERROR_NONE);
  const Imath::Box2i big(Imath::V2i(0, 0), Imath::V2i(63, 31));
  for (int y = 0; y < 32; y += 3)
    for (int x = 0; x < 64; x += 5) {
      const Imath::V3f e = Imf::LatLongMap::direction(big, Imath::V2f(float(x), float(y)));
      const int64_t cell = pprt::directionToCell(level, pprt::normalize(pprt::Vec3(e.x, e.y, e.z)));
      for (int c = 0; c < 3; ++c) CHECK(proj[3 * (size_t(y) * 64 + x) + c] == cells[3 * size_t(cell) + c]);
    }
  pprtReleaseEnvironment(env);
}

TEST_CASE("auto-exposure, text and argument errors", "[render][api]") {
  // Auto-exposure maps the 93rd percentile of object luminance to 0.55, ignoring the background.
  std::vector<float> rgb(3 * 100), cov(100, 0.0f);
  for (int i = 0; i < 100; ++i) {
    float v = i < 50 ? 1000.0f : float(i - 49);  // bright background, object 1..50
    rgb[3 * i] = rgb[3 * i + 1] = rgb[3 * i + 2] = v;
    cov[i] = i < 50 ? 0.0f : 1.0f;
  }
  double ev = 0;
  REQUIRE(pprtImageAutoExposure(rgb.data(), cov.data(), 10, 10, &ev) == PPRT_ERROR_NONE);
  CHECK(ev == Approx(std::log2(0.55 / 46.0)));  // index floor(0.93 * 49) = 45 -> value 46

  // Text (FreeType, DejaVu Sans): the measured box holds what is drawn, clipped to the image.
  int tw = 0, th = 0;
  REQUIRE(pprtDrawImageText(nullptr, 0, 0, 0, 0, 16, "24 directions, 0.35 s", 0, 0, 0, &tw, &th) == PPRT_ERROR_NONE);
  CHECK(tw > 100);
  CHECK(tw < 200);
  CHECK(th >= 16);
  int tw2 = 0, th2 = 0;
  REQUIRE(pprtDrawImageText(nullptr, 0, 0, 0, 0, 16, "two\nlines", 0, 0, 0, &tw2, &th2) == PPRT_ERROR_NONE);
  CHECK(th2 > th + 10);
  std::vector<uint8_t> img(3 * 200 * 40, 255);
  REQUIRE(pprtDrawImageText(img.data(), 200, 40, 4, 4, 16, "24 directions, 0.35 s", 0, 0, 0, nullptr, nullptr) ==
          PPRT_ERROR_NONE);
  int dark = 0, minX = 200, minY = 40, maxX = 0, maxY = 0;
  for (int y = 0; y < 40; ++y)
    for (int x = 0; x < 200; ++x)
      if (img[3 * (size_t(y) * 200 + x)] < 128)
        ++dark, minX = std::min(minX, x), minY = std::min(minY, y), maxX = std::max(maxX, x), maxY = std::max(maxY, y);
  CHECK(dark > 100);
  CHECK(minX >= 4);
  CHECK(minY >= 4);
  CHECK(maxX < 4 + tw);
  CHECK(maxY < 4 + th);
  CHECK(pprtDrawImageText(img.data(), 200, 40, 150, 30, 24, "clipped", 0, 0, 0, nullptr, nullptr) == PPRT_ERROR_NONE);
  CHECK(pprtDrawImageText(img.data(), 200, 40, 0, 0, 16, "tab\there", 0, 0, 0, nullptr, nullptr) ==
        PPRT_ERROR_INVALID_ARGUMENT);
  pprt_test::errorMessage(nullptr);  // the query returns the first pending error: take the tab's
  CHECK(pprtDrawImageText(img.data(), 200, 40, 0, 0, 16, "bad \xff byte", 0, 0, 0, nullptr, nullptr) ==
        PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprt_test::errorMessage(nullptr).find("UTF-8") != std::string::npos);
  CHECK(pprtDrawImageText(img.data(), 200, 40, 0, 0, 2, "tiny", 0, 0, 0, nullptr, nullptr) == PPRT_ERROR_INVALID_ARGUMENT);
  {
    // A missing font is an I/O error naming the file, not a caption silently left out.
    const std::string font = pprt_test::tempDir() + "/no-such-font.ttf";
    pprt_test::errorMessage(nullptr);  // the too-small size's error is pending
    setenv("PPRT_FONT", font.c_str(), 1);
    const PPRTError e = pprtDrawImageText(nullptr, 0, 0, 0, 0, 16, "x", 0, 0, 0, &tw, &th);
    const std::string message = pprt_test::errorMessage(nullptr);
    unsetenv("PPRT_FONT");
    CHECK(e == PPRT_ERROR_IO);
    CHECK(message.find(font) != std::string::npos);
  }

  // Bad sizes, NULLs, a missing folder: errors with messages, no files.
  std::vector<uint8_t> px(3 * 4 * 4, 7);
  pprt_test::errorMessage(nullptr);  // take what earlier calls left: a query returns the first error since the last
  CHECK(pprtWriteImagePNG(nullptr, px.data(), 4, 4) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprt_test::errorMessage(nullptr).find("path is NULL") != std::string::npos);
  CHECK(pprtWriteImagePNG("x.png", px.data(), 0, 4) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprt_test::errorMessage(nullptr).find("image size") != std::string::npos);
  std::string dir = pprt_test::tempDir();
  std::string missing = dir + "/no/such/folder/x.png";
  CHECK(pprtWriteImagePNG(missing.c_str(), px.data(), 4, 4) == PPRT_ERROR_IO);
  std::vector<float> f(3 * 16, 1.0f);
  CHECK(pprtWriteImageEXR((dir + "/no/x.exr").c_str(), f.data(), 4, 4) == PPRT_ERROR_IO);
  CHECK(filesIn(dir) == 0);
  CHECK(pprtToneMapImage(f.data(), 4, 4, NAN, px.data()) == PPRT_ERROR_INVALID_ARGUMENT);

  Device d;
  PPRTTransport t = bakeMesh(d.dev, pprt_test::icosphere(1), 0, 0.8f);
  PPRTEnvironment env = nullptr;
  REQUIRE(pprtNewEnvironment(d.dev, "constant:1,1,1", &env) == PPRT_ERROR_NONE);
  std::vector<float> radiance(3 * 42, 0.5f), out(3 * 8 * 8, -1.0f);
  PPRTCamera cam;
  REQUIRE(pprtRenderDefaultCamera(t, 0, 0, 0, 30, 1.0, &cam) == PPRT_ERROR_NONE);
  CHECK(pprtRenderDefaultCamera(t, 0, 0, 0, 0, 1.0, &cam) == PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(pprtRenderImage(t, radiance.data(), 3 * 41, nullptr, &cam, 8, 8, 1, out.data(), nullptr) == PPRT_ERROR_INVALID_ARGUMENT);
  pprt_test::errorMessage(d.dev);  // a query returns the first error since the previous one
  CHECK(pprtRenderImage(t, radiance.data(), radiance.size(), env, &cam, 8, 8, 1, out.data(), nullptr) ==
        PPRT_ERROR_INVALID_OPERATION);  // environment not committed
  CHECK(pprt_test::errorMessage(d.dev).find("pprtCommitEnvironment") != std::string::npos);
  CHECK(pprtRenderImage(t, radiance.data(), radiance.size(), nullptr, &cam, 8, 8, 9, out.data(), nullptr) ==
        PPRT_ERROR_INVALID_ARGUMENT);
  CHECK(out[0] == -1.0f);  // untouched on failure
  REQUIRE(pprtRenderImage(t, radiance.data(), radiance.size(), nullptr, &cam, 8, 8, 1, out.data(), nullptr) == PPRT_ERROR_NONE);
  CHECK(out[3 * (4 * 8 + 4)] == Approx(0.5f));  // the centre is on the sphere
  CHECK(out[0] == 0.0f);                        // no background: black
  const char* json = nullptr;
  REQUIRE(pprtGetTransportReport(t, &json) == PPRT_ERROR_NONE);
  CHECK(std::string(json).find("published_ms") != std::string::npos);
  CHECK(pprtRenderEnvironmentImage(env, 0, 8, 4, out.data()) == PPRT_ERROR_INVALID_OPERATION);
  pprtReleaseEnvironment(env);
  pprtReleaseTransport(t);
}
