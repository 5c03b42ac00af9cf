// SPDX-License-Identifier: Apache-2.0
//
// Turns a camera frame as it arrives on the wire (JPEG, PNG, or raw BGR8 /
// GRAY8 pixels) into a cv::Mat that the perception algorithms can use, and
// rejects bad or oversized input with an absl::Status instead of crashing or
// allocating unbounded memory:
//   - JPEG/PNG sizes are read from the header (PeekEncodedSize) and checked
//     against ImageLimits before any pixel memory is allocated;
//   - raw frames are wrapped without a copy, after their geometry has been
//     checked against the size of the buffer.
// No exception leaves this module: OpenCV errors become absl::Status values.
//
// Thread-safety: these are free functions with no shared state; they are
// safe to call concurrently from any number of threads.

#ifndef DIVERLINK_PERCEPTION_IMAGE_DECODER_H_
#define DIVERLINK_PERCEPTION_IMAGE_DECODER_H_

#include <string_view>

#include "absl/status/statusor.h"
#include "opencv2/core.hpp"

namespace diverlink::perception {

enum class ImageEncoding {
  kJpeg,   // JFIF/EXIF JPEG, baseline or progressive.
  kPng,    // PNG, any bit depth and colour type.
  kBgr8,   // Raw pixels, 3 bytes per pixel in B, G, R order.
  kGray8,  // Raw pixels, 1 byte per pixel.
};

// One encoded frame. `data` is not owned: it must outlive the call, and for
// raw encodings it must also outlive the cv::Mat returned by DecodeImage.
struct EncodedImage {
  ImageEncoding encoding;
  std::string_view data;  // Not owned.
  int width = 0;          // Raw encodings only (ignored for JPEG/PNG).
  int height = 0;         // Raw encodings only (ignored for JPEG/PNG).
  int stride = 0;         // Raw only: bytes per row, 0 = tightly packed.
};

// The largest image DecodeImage accepts. Both must be positive.
struct ImageLimits {
  // Largest accepted width in pixels; wider images are rejected before any
  // pixel memory is allocated.
  int max_width = 4096;
  // Largest accepted height in pixels; taller images are rejected before any
  // pixel memory is allocated.
  int max_height = 4096;
};

// Returns a BGR8 (CV_8UC3) or GRAY8 (CV_8UC1) image.
//
// Raw inputs (kBgr8, kGray8) come back as a view over `image.data`: no copy
// is made, so the result is valid only while the bytes live, and it must be
// treated as read-only (clone() it to modify it). JPEG and PNG are decoded
// into new memory: colour becomes BGR8, greyscale stays GRAY8, alpha is
// dropped (BGRA -> BGR8, grey + alpha -> BGR8) and 16-bit samples are reduced
// to 8 bits (16-bit colour -> BGR8, 16-bit grey -> GRAY8). EXIF orientation
// is ignored, so the result always has the size written in the header.
//
// INVALID_ARGUMENT, with a message saying what is wrong, for:
//   - empty data, or non-positive limits;
//   - bad raw geometry: width or height <= 0, stride < width * channels, or
//     data shorter than stride * (height - 1) + width * channels;
//   - data of one encoding declared as the other (PNG bytes declared JPEG
//     and vice versa, detected by their signatures);
//   - a malformed or truncated header (see PeekEncodedSize);
//   - data that is not a decodable JPEG / PNG (e.g. cut short or corrupt).
//     A JPEG cut short is caught by walking its segments to the EOI marker
//     (libjpeg itself would pad it with grey and only warn); corrupt
//     entropy-coded data inside a structurally complete JPEG may still
//     decode, with artefacts;
//   - a width or height above `limits`: "image 5000x3000 exceeds the limit
//     4096x4096". For JPEG/PNG this is checked on the header, before
//     decoding.
// RESOURCE_EXHAUSTED if the memory for the decoded pixels cannot be
// allocated (the limits are meant to make that impossible).
absl::StatusOr<cv::Mat> DecodeImage(const EncodedImage& image,
                                    const ImageLimits& limits);

// Reads width and height from a JPEG header (the first SOF0..SOF15 marker,
// other segments skipped by their length; DHT C4, JPG C8 and DAC CC are not
// SOF markers) or a PNG header (the IHDR chunk) without decoding pixels, so
// oversized images can be rejected before any pixel memory is allocated.
// Only the header is read: a file whose header is intact but whose pixel
// data is cut short still succeeds here.
//
// INVALID_ARGUMENT when the header is malformed or truncated, when the data
// is of the other encoding (PNG declared JPEG and vice versa), and for raw
// encodings, which have no header.
absl::StatusOr<cv::Size> PeekEncodedSize(ImageEncoding encoding,
                                         std::string_view data);

}  // namespace diverlink::perception

#endif  // DIVERLINK_PERCEPTION_IMAGE_DECODER_H_
