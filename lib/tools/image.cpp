#include "tools/image.h"

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfOutputFile.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "api/entry.h"
#include "io/pprt_file.h"
#include "tools/pprt_tools.h"

#include <stb/stb_image_write.h>  // implementation in libstb (never define STB_IMAGE_WRITE_IMPLEMENTATION)

namespace pprt {

void checkImageSize(int width, int height) {
  if (width < 1 || height < 1 || width > 16384 || height > 16384 || int64_t(width) * height > (int64_t(1) << 28))
    fail(PPRT_ERROR_INVALID_ARGUMENT, "image size " + std::to_string(width) + " x " + std::to_string(height) +
                                          " is out of range (1..16384 a side, at most 2^28 pixels)");
}

void checkImageBuffer(const void* pixels, int width, int height, const char* what) {
  api::requireNonNull(pixels, what);
  checkImageSize(width, height);
}

// 0.8 washed out white (albedo 0.8) meshes under diffuse probes; 0.55 keeps their shading visible.
constexpr double kAutoExposureTarget = 0.55;

double autoExposure(const float* rgb, const float* coverage, size_t pixels) {
  std::vector<float> lum;
  for (int pass = 0; pass < 2 && lum.empty(); ++pass)
    for (size_t i = 0; i < pixels; ++i) {
      if (pass == 0 && (!coverage || !(coverage[i] >= 0.5f))) continue;
      const float* p = &rgb[3 * i];
      const float y = 0.2126f * p[0] + 0.7152f * p[1] + 0.0722f * p[2];
      if (std::isfinite(y)) lum.push_back(y);
    }
  if (lum.empty()) return 0;
  // The 93rd percentile, not the maximum: a few bright texels (a sun) must not darken the picture.
  const size_t k = size_t(0.93 * double(lum.size() - 1));
  std::nth_element(lum.begin(), lum.begin() + k, lum.end());
  const double p = lum[k];
  return p > 0 ? std::log2(kAutoExposureTarget / p) : 0.0;
}

uint8_t linearToSrgb8(double v) {
  if (!(v > 0)) return 0;  // also NaN
  if (v >= 1) return 255;
  const double s = v <= 0.0031308 ? 12.92 * v : 1.055 * std::pow(v, 1.0 / 2.4) - 0.055;
  return uint8_t(std::lround(255.0 * s));
}

void toneMapSrgb(const float* rgb, size_t pixels, double ev, uint8_t* out) {
  if (!std::isfinite(ev)) fail(PPRT_ERROR_INVALID_ARGUMENT, "exposure must be finite");
  const double m = std::exp2(ev);
  for (size_t i = 0; i < 3 * pixels; ++i) out[i] = linearToSrgb8(double(rgb[i]) * m);
}

void writePng(const std::string& path, const uint8_t* rgb, int width, int height) {
  checkImageSize(width, height);
  writeAtomically(path, [&](const std::string& tmp) {
    if (!stbi_write_png(tmp.c_str(), width, height, 3, rgb, 3 * width))
      fail(PPRT_ERROR_IO, path + ": cannot write PNG (stb_image_write failed; is the folder writable?)");
  });
}

void writeExr(const std::string& path, const float* rgb, int width, int height) {
  checkImageSize(width, height);
  writeAtomically(path, [&](const std::string& tmp) {
    try {
      Imf::Header header(width, height);
      header.compression() = Imf::ZIP_COMPRESSION;
      const char* names[3] = {"R", "G", "B"};
      Imf::FrameBuffer fb;
      for (int c = 0; c < 3; ++c) {
        header.channels().insert(names[c], Imf::Channel(Imf::FLOAT));
        fb.insert(names[c], Imf::Slice(Imf::FLOAT, (char*)(rgb + c), 3 * sizeof(float), size_t(3) * width * sizeof(float)));
      }
      Imf::OutputFile file(tmp.c_str(), header);
      file.setFrameBuffer(fb);
      file.writePixels(height);
    } catch (const Error&) {
      throw;
    } catch (const std::exception& e) {
      fail(PPRT_ERROR_IO, path + ": cannot write EXR: " + e.what());
    }
  });
}

}  // namespace pprt

using namespace pprt;
using pprt::api::guard;
using pprt::api::requireNonNull;

extern "C" {

PPRTError pprtImageAutoExposure(const float* rgb, const float* coverage, int width, int height, double* exposure) {
  return guard(nullptr, [&] {
    checkImageBuffer(rgb, width, height, "rgb");
    requireNonNull(exposure, "exposure (out)");
    *exposure = autoExposure(rgb, coverage, size_t(width) * height);
  });
}

PPRTError pprtToneMapImage(const float* rgb, int width, int height, double exposure, uint8_t* srgb) {
  return guard(nullptr, [&] {
    checkImageBuffer(rgb, width, height, "rgb");
    requireNonNull(srgb, "srgb (out)");
    toneMapSrgb(rgb, size_t(width) * height, exposure, srgb);
  });
}

PPRTError pprtWriteImagePNG(const char* path, const uint8_t* srgb, int width, int height) {
  return guard(nullptr, [&] {
    requireNonNull(path, "path");
    checkImageBuffer(srgb, width, height, "srgb");
    writePng(path, srgb, width, height);
  });
}

PPRTError pprtWriteImageEXR(const char* path, const float* rgb, int width, int height) {
  return guard(nullptr, [&] {
    requireNonNull(path, "path");
    checkImageBuffer(rgb, width, height, "rgb");
    writeExr(path, rgb, width, height);
  });
}

}  // extern "C"
