// Image helpers of the tools library: size checks, auto exposure, sRGB tone mapping, PNG and EXR
// writers. Images are 3 floats (linear RGB) or 3 bytes (sRGB) per pixel, row 0 at the top.
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>

namespace pprt {

// Image sizes accepted everywhere: 1..16384 a side, at most 2^28 pixels.
void checkImageSize(int width, int height);
// The same, and pixels not null (what names the argument in the error).
void checkImageBuffer(const void* pixels, int width, int height, const char* what);

// EV mapping the 93rd percentile of luminance (Rec. 709) of pixels with coverage >= 0.5 (all pixels
// when coverage is null or none qualifies) to 0.55. 0 when that luminance is 0.
double autoExposure(const float* rgb, const float* coverage, size_t pixels);
// 8-bit sRGB of clamp(rgb * 2^ev, 0, 1), rounded to nearest.
void toneMapSrgb(const float* rgb, size_t pixels, double ev, uint8_t* out);
uint8_t linearToSrgb8(double v);

// Atomic writes (temporary name in the same folder, then rename). PNG: 8-bit RGB via
// stb_image_write. EXR: linear float R, G, B (ZIP compression) via OpenEXR.
void writePng(const std::string& path, const uint8_t* rgb, int width, int height);
void writeExr(const std::string& path, const float* rgb, int width, int height);

}  // namespace pprt
