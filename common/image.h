/** @file image.h
 *  @brief Plain float images (HWC) and image batches (NCHW) shared by all processes. */
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace pb {

/// Interleaved float image, row 0 at the top; values nominally in [0, 1].
struct Image {
  int width = 0, height = 0, channels = 0;
  std::vector<float> data;  // size height * width * channels

  Image() = default;
  Image(int w, int h, int c, float fill = 0.f)
      : width(w), height(h), channels(c), data(size_t(w) * h * c, fill) {}
  bool empty() const { return data.empty(); }
  float& at(int x, int y, int c) { return data[(size_t(y) * width + x) * channels + c]; }
  float at(int x, int y, int c) const { return data[(size_t(y) * width + x) * channels + c]; }
};

/// A batch of images in NCHW layout: the wire format of renders, residuals and gradients.
struct ImageBatch {
  int batch = 0, channels = 0, height = 0, width = 0;
  std::vector<float> data;  // size batch * channels * height * width

  ImageBatch() = default;
  ImageBatch(int b, int c, int h, int w, float fill = 0.f)
      : batch(b), channels(c), height(h), width(w), data(size_t(b) * c * h * w, fill) {}
  size_t image_size() const { return size_t(channels) * height * width; }
  float* image(int b) { return data.data() + b * image_size(); }
  const float* image(int b) const { return data.data() + b * image_size(); }
  bool SameShape(const ImageBatch& o) const {
    return batch == o.batch && channels == o.channels && height == o.height && width == o.width;
  }
};

}  // namespace pb
