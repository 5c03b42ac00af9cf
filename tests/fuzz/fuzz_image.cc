// SPDX-License-Identifier: Apache-2.0
//
// libFuzzer target: image decoding as a frame request reaches it. The
// first byte picks the encoding (JPEG, PNG, BGR8, GRAY8), the next four the
// raw width and height and the fifth the stride padding; the rest is the
// data. DecodeImage must return an image within the limits or an error,
// never crash or allocate beyond the limits.

#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "perception/image_decoder.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using diverlink::perception::ImageEncoding;
  if (size < 6) return 0;
  constexpr ImageEncoding kEncodings[] = {
      ImageEncoding::kJpeg, ImageEncoding::kPng, ImageEncoding::kBgr8,
      ImageEncoding::kGray8};
  diverlink::perception::EncodedImage image;
  image.encoding = kEncodings[data[0] % 4];
  image.width = data[1] | (data[2] << 8);
  image.height = data[3] | (data[4] << 8);
  const int channels = image.encoding == ImageEncoding::kBgr8 ? 3 : 1;
  image.stride = data[5] == 0 ? 0 : image.width * channels + data[5] - 1;
  image.data =
      std::string_view(reinterpret_cast<const char*>(data) + 6, size - 6);
  diverlink::perception::ImageLimits limits;
  limits.max_width = 512;
  limits.max_height = 512;
  auto decoded = diverlink::perception::DecodeImage(image, limits);
  if (decoded.ok()) {
    if (decoded->empty() || decoded->cols > limits.max_width ||
        decoded->rows > limits.max_height) {
      std::abort();
    }
  } else if (decoded.status().message().empty()) {
    std::abort();
  }
  return 0;
}
