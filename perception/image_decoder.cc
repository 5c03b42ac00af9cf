// SPDX-License-Identifier: Apache-2.0

#include "perception/image_decoder.h"

#include <cstddef>
#include <cstdint>
#include <exception>
#include <limits>
#include <new>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "opencv2/core.hpp"
#include "opencv2/imgcodecs.hpp"

namespace diverlink::perception {
namespace {

// The 8-byte signature every PNG file starts with.
constexpr std::string_view kPngSignature("\x89PNG\r\n\x1a\n", 8);
// Signature + IHDR chunk (length, type, 13 data bytes, CRC).
constexpr size_t kPngHeaderSize = 8 + 4 + 4 + 13 + 4;

// A C string: Debian's abseil has its own absl::string_view, which StrCat
// does not accept a std::string_view for.
const char* EncodingName(ImageEncoding encoding) {
  switch (encoding) {
    case ImageEncoding::kJpeg:
      return "JPEG";
    case ImageEncoding::kPng:
      return "PNG";
    case ImageEncoding::kBgr8:
      return "BGR8";
    case ImageEncoding::kGray8:
      return "GRAY8";
  }
  return "unknown encoding";
}

uint8_t ByteAt(std::string_view data, size_t pos) {
  return static_cast<uint8_t>(data[pos]);
}

uint32_t Be16At(std::string_view data, size_t pos) {
  return (uint32_t{ByteAt(data, pos)} << 8) | ByteAt(data, pos + 1);
}

uint32_t Be32At(std::string_view data, size_t pos) {
  return (Be16At(data, pos) << 16) | Be16At(data, pos + 2);
}

bool LooksLikeJpeg(std::string_view data) {
  return data.size() >= 3 && ByteAt(data, 0) == 0xFF &&
         ByteAt(data, 1) == 0xD8 && ByteAt(data, 2) == 0xFF;
}

bool LooksLikePng(std::string_view data) {
  return data.substr(0, kPngSignature.size()) == kPngSignature;
}

std::string MarkerName(uint8_t marker) {
  return absl::StrCat("0xff", absl::Hex(marker, absl::kZeroPad2));
}

// Markers with no length field after them: TEM and RST0..RST7.
bool IsStandaloneJpegMarker(uint8_t marker) {
  return marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7);
}

// SOF0..SOF15, except DHT (C4), JPG (C8) and DAC (CC), which share the range.
bool IsJpegSofMarker(uint8_t marker) {
  return marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 &&
         marker != 0xCC;
}

absl::Status MismatchError(ImageEncoding declared, ImageEncoding actual) {
  return absl::InvalidArgumentError(absl::StrCat(
      "encoding mismatch: the data is ", EncodingName(actual),
      " (by its signature) but was declared ", EncodingName(declared)));
}

absl::StatusOr<cv::Size> PeekJpegSize(std::string_view data) {
  if (data.size() < 2 || ByteAt(data, 0) != 0xFF || ByteAt(data, 1) != 0xD8) {
    if (LooksLikePng(data)) {
      return MismatchError(ImageEncoding::kJpeg, ImageEncoding::kPng);
    }
    return absl::InvalidArgumentError(
        "not a JPEG: the data does not start with the SOI marker 0xffd8");
  }
  const size_t size = data.size();
  size_t pos = 2;
  while (true) {
    if (pos >= size) {
      return absl::InvalidArgumentError(
          absl::StrCat("truncated JPEG header: the data ends after ", size,
                       " bytes, before any SOF marker"));
    }
    if (ByteAt(data, pos) != 0xFF) {
      return absl::InvalidArgumentError(absl::StrCat(
          "malformed JPEG header: expected a marker at byte ", pos,
          ", found 0x", absl::Hex(ByteAt(data, pos), absl::kZeroPad2)));
    }
    while (pos < size && ByteAt(data, pos) == 0xFF) ++pos;  // Fill bytes.
    if (pos >= size) {
      return absl::InvalidArgumentError(
          absl::StrCat("truncated JPEG header: the data ends after ", size,
                       " bytes, before any SOF marker"));
    }
    const uint8_t marker = ByteAt(data, pos);
    const size_t marker_pos = pos - 1;
    ++pos;
    if (IsStandaloneJpegMarker(marker)) continue;
    if (marker == 0x00 || marker == 0xD8 || marker == 0xD9 || marker == 0xDA) {
      // Stuffed zero, second SOI, EOI or start of scan: no SOF came first.
      return absl::InvalidArgumentError(
          absl::StrCat("malformed JPEG header: marker ", MarkerName(marker),
                       " at byte ", marker_pos, " before any SOF marker"));
    }
    if (pos + 2 > size) {
      return absl::InvalidArgumentError(absl::StrCat(
          "truncated JPEG header: the data ends inside the length of segment ",
          MarkerName(marker), " at byte ", marker_pos));
    }
    const size_t length = Be16At(data, pos);
    if (length < 2) {
      return absl::InvalidArgumentError(
          absl::StrCat("malformed JPEG header: segment ", MarkerName(marker),
                       " at byte ", marker_pos, " has length ", length));
    }
    if (IsJpegSofMarker(marker)) {
      // Length (2), sample precision (1), height (2), width (2), components.
      if (length < 8) {
        return absl::InvalidArgumentError(absl::StrCat(
            "malformed JPEG header: SOF segment ", MarkerName(marker),
            " at byte ", marker_pos, " has length ", length, " < 8"));
      }
      if (pos + 7 > size) {
        return absl::InvalidArgumentError(absl::StrCat(
            "truncated JPEG header: the data ends inside SOF segment ",
            MarkerName(marker), " at byte ", marker_pos));
      }
      const int height = static_cast<int>(Be16At(data, pos + 3));
      const int width = static_cast<int>(Be16At(data, pos + 5));
      if (width == 0 || height == 0) {
        // Height 0 means "given later by a DNL marker", which is unsupported.
        return absl::InvalidArgumentError(
            absl::StrCat("malformed JPEG header: SOF segment declares size ",
                         width, "x", height));
      }
      return cv::Size(width, height);
    }
    pos += length;
  }
}

// Walks the JPEG's segments and entropy-coded scans up to the EOI marker.
// libjpeg pads a file that is cut short with grey and only warns, so without
// this check a truncated JPEG would "decode" successfully.
absl::Status CheckJpegComplete(std::string_view data) {
  const size_t size = data.size();
  const auto truncated = [size]() {
    return absl::InvalidArgumentError(
        absl::StrCat("data is not a decodable JPEG: it is truncated (", size,
                     " bytes, no end-of-image marker)"));
  };
  size_t pos = 2;  // After SOI, checked by PeekJpegSize.
  while (true) {
    if (pos >= size) return truncated();
    if (ByteAt(data, pos) != 0xFF) {
      return absl::InvalidArgumentError(absl::StrCat(
          "data is not a decodable JPEG: expected a marker at byte ", pos));
    }
    while (pos < size && ByteAt(data, pos) == 0xFF) ++pos;
    if (pos >= size) return truncated();
    const uint8_t marker = ByteAt(data, pos++);
    if (marker == 0xD9) return absl::OkStatus();  // EOI.
    if (IsStandaloneJpegMarker(marker)) continue;
    if (marker == 0x00 || marker == 0xD8) {
      return absl::InvalidArgumentError(
          absl::StrCat("data is not a decodable JPEG: unexpected marker ",
                       MarkerName(marker), " at byte ", pos - 2));
    }
    if (pos + 2 > size) return truncated();
    const size_t length = Be16At(data, pos);
    if (length < 2) {
      return absl::InvalidArgumentError(absl::StrCat(
          "data is not a decodable JPEG: segment ", MarkerName(marker),
          " at byte ", pos - 2, " has length ", length));
    }
    pos += length;
    if (pos > size) return truncated();
    if (marker != 0xDA) continue;
    // Entropy-coded data after SOS: it ends at the first 0xff that is not
    // followed by a stuffed zero, a restart marker or another fill byte.
    while (true) {
      pos = data.find('\xFF', pos);
      if (pos == std::string_view::npos || pos + 1 >= size) return truncated();
      const uint8_t next = ByteAt(data, pos + 1);
      if (next == 0x00 || (next >= 0xD0 && next <= 0xD7)) {
        pos += 2;
      } else if (next == 0xFF) {
        ++pos;
      } else {
        break;  // A marker: back to the segment loop.
      }
    }
  }
}

absl::StatusOr<cv::Size> PeekPngSize(std::string_view data) {
  if (!LooksLikePng(data)) {
    if (LooksLikeJpeg(data)) {
      return MismatchError(ImageEncoding::kPng, ImageEncoding::kJpeg);
    }
    return absl::InvalidArgumentError(
        "not a PNG: the data does not start with the PNG signature");
  }
  if (data.size() < kPngHeaderSize) {
    return absl::InvalidArgumentError(
        absl::StrCat("truncated PNG header: ", data.size(),
                     " bytes, the signature and the "
                     "IHDR chunk need ",
                     kPngHeaderSize));
  }
  if (Be32At(data, 8) != 13 || data.substr(12, 4) != "IHDR") {
    return absl::InvalidArgumentError(
        "malformed PNG header: the first chunk is not a 13-byte IHDR chunk");
  }
  const uint32_t width = Be32At(data, 16);
  const uint32_t height = Be32At(data, 20);
  constexpr uint32_t kMax = std::numeric_limits<int32_t>::max();
  if (width == 0 || height == 0 || width > kMax || height > kMax) {
    return absl::InvalidArgumentError(absl::StrCat(
        "malformed PNG header: IHDR declares size ", width, "x", height));
  }
  return cv::Size(static_cast<int>(width), static_cast<int>(height));
}

absl::Status CheckLimits(int width, int height, const ImageLimits& limits) {
  if (width > limits.max_width || height > limits.max_height) {
    return absl::InvalidArgumentError(
        absl::StrCat("image ", width, "x", height, " exceeds the limit ",
                     limits.max_width, "x", limits.max_height));
  }
  return absl::OkStatus();
}

absl::StatusOr<cv::Mat> WrapRaw(const EncodedImage& image, int type,
                                int channels, const ImageLimits& limits) {
  const char* const name = EncodingName(image.encoding);
  if (image.width <= 0 || image.height <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("raw ", name, " image has invalid size ", image.width, "x",
                     image.height, ": width and height must be positive"));
  }
  if (absl::Status status = CheckLimits(image.width, image.height, limits);
      !status.ok()) {
    return status;
  }
  const int64_t row_bytes = int64_t{image.width} * channels;
  const int64_t stride = image.stride == 0 ? row_bytes : image.stride;
  if (stride < row_bytes) {
    return absl::InvalidArgumentError(
        absl::StrCat("raw ", name, " image has stride ", image.stride,
                     " bytes, less than width * channels = ", row_bytes));
  }
  const int64_t needed = stride * (image.height - 1) + row_bytes;
  if (static_cast<uint64_t>(needed) > image.data.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("raw ", name, " image ", image.width, "x", image.height,
                     " with stride ", stride, " needs at least ", needed,
                     " bytes, got ", image.data.size()));
  }
  // The Mat aliases the caller's bytes; it is documented as read-only.
  return cv::Mat(image.height, image.width, type,
                 const_cast<char*>(image.data.data()),
                 static_cast<size_t>(stride));
}

absl::StatusOr<cv::Mat> DecodeCompressed(const EncodedImage& image,
                                         const ImageLimits& limits) {
  const char* const name = EncodingName(image.encoding);
  const std::string_view data = image.data;
  absl::StatusOr<cv::Size> size = PeekEncodedSize(image.encoding, data);
  if (!size.ok()) return size.status();
  if (absl::Status status = CheckLimits(size->width, size->height, limits);
      !status.ok()) {
    return status;
  }
  if (image.encoding == ImageEncoding::kJpeg) {
    if (absl::Status status = CheckJpegComplete(data); !status.ok()) {
      return status;
    }
  }
  if (data.size() > static_cast<size_t>(std::numeric_limits<int>::max())) {
    return absl::InvalidArgumentError(absl::StrCat(
        name, " data of ", data.size(), " bytes is too large to decode"));
  }
  cv::Mat decoded;
  try {
    // A header over the caller's bytes: imdecode only reads them.
    const cv::Mat buffer(1, static_cast<int>(data.size()), CV_8UC1,
                         const_cast<char*>(data.data()));
    // ANYCOLOR: grey stays 1 channel, colour and alpha become BGR; without
    // ANYDEPTH 16-bit samples become 8-bit.
    decoded = cv::imdecode(buffer,
                           cv::IMREAD_ANYCOLOR | cv::IMREAD_IGNORE_ORIENTATION);
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("data is not a decodable ", name, ": OpenCV: ", e.what()));
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError(
        absl::StrCat("out of memory decoding a ", size->width, "x",
                     size->height, " ", name, " image"));
  } catch (const std::exception& e) {
    return absl::InternalError(
        absl::StrCat("decoding ", name, " failed: ", e.what()));
  }
  if (decoded.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("data is not a decodable ", name, " (", data.size(),
                     " bytes, header says ", size->width, "x", size->height,
                     "): it is corrupt or truncated"));
  }
  if (decoded.size() != *size) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, " decoded to ", decoded.cols, "x", decoded.rows,
                     " but its header says ", size->width, "x", size->height));
  }
  if (decoded.type() != CV_8UC3 && decoded.type() != CV_8UC1) {
    return absl::InternalError(absl::StrCat(
        name, " decoded to unexpected OpenCV type ", decoded.type()));
  }
  return decoded;
}

}  // namespace

absl::StatusOr<cv::Mat> DecodeImage(const EncodedImage& image,
                                    const ImageLimits& limits) {
  if (limits.max_width <= 0 || limits.max_height <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("invalid image limits ", limits.max_width, "x",
                     limits.max_height, ": both must be positive"));
  }
  if (image.data.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("empty ", EncodingName(image.encoding), " image data"));
  }
  switch (image.encoding) {
    case ImageEncoding::kBgr8:
      return WrapRaw(image, CV_8UC3, 3, limits);
    case ImageEncoding::kGray8:
      return WrapRaw(image, CV_8UC1, 1, limits);
    case ImageEncoding::kJpeg:
    case ImageEncoding::kPng:
      return DecodeCompressed(image, limits);
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "unknown image encoding ", static_cast<int>(image.encoding)));
}

absl::StatusOr<cv::Size> PeekEncodedSize(ImageEncoding encoding,
                                         std::string_view data) {
  switch (encoding) {
    case ImageEncoding::kJpeg:
      if (data.empty()) return absl::InvalidArgumentError("empty JPEG data");
      return PeekJpegSize(data);
    case ImageEncoding::kPng:
      if (data.empty()) return absl::InvalidArgumentError("empty PNG data");
      return PeekPngSize(data);
    case ImageEncoding::kBgr8:
    case ImageEncoding::kGray8:
      return absl::InvalidArgumentError(absl::StrCat(
          "raw ", EncodingName(encoding),
          " data has no header: its size is given by width and height"));
  }
  return absl::InvalidArgumentError(
      absl::StrCat("unknown image encoding ", static_cast<int>(encoding)));
}

}  // namespace diverlink::perception
