/** @file image_io.h
 *  @brief PNG/JPEG/EXR files. Every writer is atomic: a temporary file renamed into place,
 *  so a failed or interrupted write never leaves a half-written output. */
#pragma once

#include <string>
#include <vector>

#include "common/image.h"
#include "common/status.h"

namespace pb {

/// Reads PNG, JPEG, BMP, TGA (anything stb_image reads) into [0,1] floats.
absl::StatusOr<Image> ReadImage(const std::string& path);
/// Decodes an in-memory PNG/JPEG (embedded glTF images).
absl::StatusOr<Image> DecodeImage(const unsigned char* bytes, size_t size, const std::string& what);

/// 8-bit PNG with 1..4 channels; values are clamped to [0,1].
absl::Status WritePng(const std::string& path, const Image& image);
absl::StatusOr<std::vector<unsigned char>> EncodePng(const Image& image);

/// 32-bit float EXR. Channel names: 1 -> "Y", 3 -> "R","G","B", 4 -> RGBA; ZIP compressed.
absl::Status WriteExr(const std::string& path, const Image& image);
absl::StatusOr<Image> ReadExr(const std::string& path);

}  // namespace pb
