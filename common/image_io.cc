#include "common/image_io.h"

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfOutputFile.h>
#include <stb_image.h>
#include <stb_image_write.h>

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include "common/atomic_file.h"

namespace pb {
namespace {

Image FromBytes(const unsigned char* px, int w, int h, int c) {
  Image img(w, h, c);
  for (size_t i = 0; i < img.data.size(); ++i) img.data[i] = px[i] / 255.f;
  return img;
}

std::vector<unsigned char> ToBytes(const Image& image) {
  std::vector<unsigned char> bytes(image.data.size());
  for (size_t i = 0; i < bytes.size(); ++i) {
    const float v = std::isfinite(image.data[i]) ? std::clamp(image.data[i], 0.f, 1.f) : 0.f;
    bytes[i] = static_cast<unsigned char>(v * 255.f + 0.5f);
  }
  return bytes;
}

void AppendToVector(void* context, void* data, int size) {
  auto* out = static_cast<std::vector<unsigned char>*>(context);
  const auto* p = static_cast<const unsigned char*>(data);
  out->insert(out->end(), p, p + size);
}

// The shape must match the data, or the encoders would read past the end of it.
bool ValidShape(const Image& image) {
  return image.channels >= 1 && image.channels <= 4 && image.width > 0 && image.height > 0 &&
         image.data.size() == size_t(image.width) * image.height * image.channels;
}

// Larger EXR data windows come from corrupt headers; refuse them instead of allocating.
constexpr int64_t kMaxExrPixels = int64_t(1) << 28;

const char* kChannelNames[4][4] = {{"Y"}, {"Y", "A"}, {"R", "G", "B"}, {"R", "G", "B", "A"}};

}  // namespace

absl::StatusOr<Image> ReadImage(const std::string& path) {
  int w = 0, h = 0, c = 0;
  unsigned char* px = stbi_load(path.c_str(), &w, &h, &c, 0);
  if (!px)
    return absl::InvalidArgumentError(
        absl::StrCat("cannot read image ", path, ": ", stbi_failure_reason()));
  Image img = FromBytes(px, w, h, c);
  stbi_image_free(px);
  return img;
}

absl::StatusOr<Image> DecodeImage(const unsigned char* bytes, size_t size,
                                  const std::string& what) {
  if (size > size_t(INT_MAX))
    return absl::InvalidArgumentError(absl::StrCat("image ", what, " is too large"));
  int w = 0, h = 0, c = 0;
  unsigned char* px = stbi_load_from_memory(bytes, int(size), &w, &h, &c, 0);
  if (!px)
    return absl::InvalidArgumentError(
        absl::StrCat("cannot decode image ", what, ": ", stbi_failure_reason()));
  Image img = FromBytes(px, w, h, c);
  stbi_image_free(px);
  return img;
}

absl::StatusOr<std::vector<unsigned char>> EncodePng(const Image& image) {
  if (!ValidShape(image))
    return absl::InvalidArgumentError(
        "EncodePng: image must have 1..4 channels, a positive size and matching data");
  const std::vector<unsigned char> bytes = ToBytes(image);
  std::vector<unsigned char> png;
  if (!stbi_write_png_to_func(AppendToVector, &png, image.width, image.height, image.channels,
                              bytes.data(), image.width * image.channels))
    return absl::InternalError("PNG encoding failed");
  return png;
}

absl::Status WritePng(const std::string& path, const Image& image) {
  ASSIGN_OR_RETURN(const std::vector<unsigned char> png, EncodePng(image));
  return WriteFileAtomic(path,
                         std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
}

absl::Status WriteExr(const std::string& path, const Image& image) {
  if (!ValidShape(image))
    return absl::InvalidArgumentError(
        "WriteExr: image must have 1..4 channels, a positive size and matching data");
  const std::string tmp = TempPathFor(path);
  try {
    Imf::Header header(image.width, image.height);
    header.compression() = Imf::ZIP_COMPRESSION;
    Imf::FrameBuffer fb;
    const size_t xs = sizeof(float) * image.channels, ys = xs * image.width;
    for (int c = 0; c < image.channels; ++c) {
      const char* name = kChannelNames[image.channels - 1][c];
      header.channels().insert(name, Imf::Channel(Imf::FLOAT));
      fb.insert(name, Imf::Slice(Imf::FLOAT, (char*)(image.data.data() + c), xs, ys));
    }
    {
      Imf::OutputFile file(tmp.c_str(), header);
      file.setFrameBuffer(fb);
      file.writePixels(image.height);
    }
  } catch (const std::exception& e) {
    std::remove(tmp.c_str());
    return absl::InternalError(absl::StrCat("writing ", path, ": ", e.what()));
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::remove(tmp.c_str());
    return absl::PermissionDeniedError(absl::StrCat("cannot rename to ", path, ": ", ec.message()));
  }
  return absl::OkStatus();
}

absl::StatusOr<Image> ReadExr(const std::string& path) {
  try {
    Imf::InputFile file(path.c_str());
    const Imath::Box2i dw = file.header().dataWindow();
    const int64_t w = int64_t(dw.max.x) - dw.min.x + 1, h = int64_t(dw.max.y) - dw.min.y + 1;
    if (w <= 0 || h <= 0 || w * h > kMaxExrPixels)
      return absl::InvalidArgumentError(absl::StrCat(path, ": invalid data window ", w, "x", h));
    std::vector<std::string> names;
    for (auto it = file.header().channels().begin(); it != file.header().channels().end(); ++it)
      names.push_back(it.name());
    // Prefer the canonical order when present.
    for (int n = 4; n >= 1; --n) {
      bool all = true;
      for (int c = 0; c < n; ++c)
        all &= std::find(names.begin(), names.end(), kChannelNames[n - 1][c]) != names.end();
      if (all && int(names.size()) == n) {
        for (int c = 0; c < n; ++c) names[c] = kChannelNames[n - 1][c];
        break;
      }
    }
    if (names.empty() || names.size() > 4)
      return absl::InvalidArgumentError(absl::StrCat(path, ": unsupported channel count"));
    Image img(int(w), int(h), int(names.size()));
    Imf::FrameBuffer fb;
    const size_t xs = sizeof(float) * img.channels, ys = xs * w;
    char* base = (char*)img.data.data() - (dw.min.x * xs + dw.min.y * ys);
    for (int c = 0; c < img.channels; ++c)
      fb.insert(names[c].c_str(), Imf::Slice(Imf::FLOAT, base + c * sizeof(float), xs, ys));
    file.setFrameBuffer(fb);
    file.readPixels(dw.min.y, dw.max.y);
    return img;
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat("reading ", path, ": ", e.what()));
  }
}

}  // namespace pb
