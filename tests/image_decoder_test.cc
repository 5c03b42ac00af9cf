// SPDX-License-Identifier: Apache-2.0

#include "perception/image_decoder.h"

#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <optional>
#include <random>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/match.h"
#include "gtest/gtest.h"
#include "opencv2/core.hpp"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"

namespace diverlink::perception {
namespace {

// --- Helpers ---------------------------------------------------------------

// Smooth colour gradient: every channel varies, none is constant.
cv::Mat GradientBgr(int width, int height) {
  cv::Mat image(height, width, CV_8UC3);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      image.at<cv::Vec3b>(y, x) = cv::Vec3b(
          cv::saturate_cast<uchar>(x * 255 / (width - 1)),
          cv::saturate_cast<uchar>(y * 255 / (height - 1)),
          cv::saturate_cast<uchar>((x + y) * 255 / (width + height - 2)));
    }
  }
  return image;
}

cv::Mat GradientGray(int width, int height) {
  cv::Mat image(height, width, CV_8UC1);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      image.at<uchar>(y, x) = cv::saturate_cast<uchar>(
          (x + 2 * y) * 255 / (width - 1 + 2 * (height - 1)));
    }
  }
  return image;
}

std::string Encode(const cv::Mat& image, const std::string& ext,
                   const std::vector<int>& params = {}) {
  std::vector<uchar> bytes;
  EXPECT_TRUE(cv::imencode(ext, image, bytes, params)) << ext;
  return std::string(bytes.begin(), bytes.end());
}

std::string Be16(uint32_t v) {
  return {static_cast<char>((v >> 8) & 0xFF), static_cast<char>(v & 0xFF)};
}

std::string Be32(uint32_t v) { return Be16(v >> 16) + Be16(v & 0xFFFF); }

// The CRC-32 that PNG chunks end with (over chunk type and data).
uint32_t PngCrc(std::string_view bytes) {
  uint32_t crc = 0xFFFFFFFFu;
  for (char c : bytes) {
    crc ^= static_cast<uint8_t>(c);
    for (int bit = 0; bit < 8; ++bit) {
      crc = (crc & 1) != 0 ? (crc >> 1) ^ 0xEDB88320u : crc >> 1;
    }
  }
  return crc ^ 0xFFFFFFFFu;
}

// A PNG signature and a valid IHDR chunk (8-bit RGB) followed by `trailer`:
// enough for PeekEncodedSize, and for a decoder to get past the header.
std::string PngHeader(uint32_t width, uint32_t height,
                      const std::string& trailer) {
  const std::string ihdr = "IHDR" + Be32(width) + Be32(height) +
                           std::string("\x08\x02\x00\x00\x00", 5);
  return std::string("\x89PNG\r\n\x1a\n", 8) + Be32(13) + ihdr +
         Be32(PngCrc(ihdr)) + trailer;
}

std::string PngChunk(const std::string& type, const std::string& data) {
  return Be32(data.size()) + type + data + Be32(PngCrc(type + data));
}

// A complete 8-bit PNG of `colour_type` (e.g. 4 = grey + alpha, which
// cv::imencode cannot write) whose scanlines are `pixels` (filter type 0
// is prepended), zlib-wrapped in one uncompressed deflate block.
std::string MakePng(int width, int height, int colour_type,
                    const std::string& pixels) {
  const size_t row_bytes = pixels.size() / height;
  std::string scanlines;
  for (int y = 0; y < height; ++y) {
    scanlines += '\0';
    scanlines += pixels.substr(y * row_bytes, row_bytes);
  }
  uint32_t a = 1, b = 0;  // Adler-32.
  for (char c : scanlines) {
    a = (a + static_cast<uint8_t>(c)) % 65521;
    b = (b + a) % 65521;
  }
  const auto len = static_cast<uint32_t>(scanlines.size());
  std::string zlib = std::string("\x78\x01\x01", 3);
  zlib +=
      {static_cast<char>(len & 0xFF), static_cast<char>(len >> 8),
       static_cast<char>(~len & 0xFF), static_cast<char>((~len >> 8) & 0xFF)};
  zlib += scanlines + Be32((b << 16) | a);
  const std::string ihdr = Be32(width) + Be32(height) + "\x08" +
                           static_cast<char>(colour_type) +
                           std::string(3, '\0');
  return std::string("\x89PNG\r\n\x1a\n", 8) + PngChunk("IHDR", ihdr) +
         PngChunk("IDAT", zlib) + PngChunk("IEND", "");
}

// SOI and a baseline SOF0 segment for a 3-component image, then `trailer`.
std::string JpegHeader(uint32_t width, uint32_t height,
                       const std::string& trailer) {
  return std::string("\xff\xd8\xff\xc0", 4) + Be16(17) + "\x08" + Be16(height) +
         Be16(width) +
         std::string("\x03\x01\x22\x00\x02\x11\x01\x03\x11\x01", 10) + trailer;
}

std::string RandomBytes(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> byte(0, 255);
  std::string bytes(n, '\0');
  for (char& c : bytes) c = static_cast<char>(byte(rng));
  bytes[0] = 'x';  // Never a JPEG or PNG signature by chance.
  return bytes;
}

struct JpegSegment {
  uint8_t marker;
  size_t offset;  // Of the 0xff byte.
  size_t size;    // Marker + length field + payload.
};

// The segments of `jpeg` from after SOI up to and including SOS.
std::vector<JpegSegment> JpegSegments(std::string_view jpeg) {
  std::vector<JpegSegment> segments;
  size_t pos = 2;
  while (pos + 4 <= jpeg.size()) {
    const auto marker = static_cast<uint8_t>(jpeg[pos + 1]);
    const size_t length = (static_cast<uint8_t>(jpeg[pos + 2]) << 8) |
                          static_cast<uint8_t>(jpeg[pos + 3]);
    segments.push_back({marker, pos, 2 + length});
    if (marker == 0xDA) break;
    pos += 2 + length;
  }
  return segments;
}

std::optional<JpegSegment> FindSegment(const std::vector<JpegSegment>& segments,
                                       uint8_t marker) {
  for (const JpegSegment& segment : segments) {
    if (segment.marker == marker) return segment;
  }
  return std::nullopt;
}

testing::AssertionResult IsInvalidArgumentWith(
    const absl::Status& status, std::initializer_list<const char*> parts) {
  if (!absl::IsInvalidArgument(status)) {
    return testing::AssertionFailure()
           << "expected INVALID_ARGUMENT, got " << status.ToString();
  }
  for (const char* part : parts) {
    if (!absl::StrContains(status.message(), part)) {
      return testing::AssertionFailure() << "message \"" << status.message()
                                         << "\" lacks \"" << part << "\"";
    }
  }
  return testing::AssertionSuccess() << status.ToString();
}

double MaxAbsDiff(const cv::Mat& a, const cv::Mat& b) {
  return cv::norm(a, b, cv::NORM_INF);
}

double MeanAbsDiff(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat diff;
  cv::absdiff(a, b, diff);
  const cv::Scalar mean = cv::mean(diff);
  double sum = 0;
  for (int c = 0; c < a.channels(); ++c) sum += mean[c];
  return sum / a.channels();
}

const ImageLimits kDefaultLimits;

// --- JPEG / PNG decoding ---------------------------------------------------

// Encodes `original` as a quality-95 JPEG and checks that it decodes back
// close to it, with `type`.
void ExpectJpegRoundTrip(const cv::Mat& original, int type) {
  const std::string jpeg =
      Encode(original, ".jpg", {cv::IMWRITE_JPEG_QUALITY, 95});
  absl::StatusOr<cv::Mat> decoded =
      DecodeImage({ImageEncoding::kJpeg, jpeg}, kDefaultLimits);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->type(), type);
  EXPECT_EQ(decoded->size(), original.size());
  EXPECT_GT(cv::PSNR(*decoded, original), 35.0);
  EXPECT_LT(MeanAbsDiff(*decoded, original), 2.0);
}

TEST(DecodeImageTest, ColourJpegDecodesToBgr8CloseToTheOriginal) {
  ExpectJpegRoundTrip(GradientBgr(64, 48), CV_8UC3);
}

TEST(DecodeImageTest, GreyscaleJpegStaysOneChannel) {
  ExpectJpegRoundTrip(GradientGray(40, 30), CV_8UC1);
}

TEST(DecodeImageTest, ProgressiveJpegDecodes) {
  const cv::Mat original = GradientBgr(50, 70);
  const std::string jpeg =
      Encode(original, ".jpg",
             {cv::IMWRITE_JPEG_QUALITY, 95, cv::IMWRITE_JPEG_PROGRESSIVE, 1});
  ASSERT_TRUE((FindSegment(JpegSegments(jpeg), 0xC2)).has_value())
      << "encoder did not write a progressive (SOF2) JPEG";
  absl::StatusOr<cv::Mat> decoded =
      DecodeImage({ImageEncoding::kJpeg, jpeg}, kDefaultLimits);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->type(), CV_8UC3);
  EXPECT_EQ(decoded->size(), original.size());
  EXPECT_GT(cv::PSNR(*decoded, original), 35.0);
}

TEST(DecodeImageTest, ColourPngRoundTripsExactly) {
  const cv::Mat original = GradientBgr(33, 17);
  const std::string png = Encode(original, ".png");
  absl::StatusOr<cv::Mat> decoded =
      DecodeImage({ImageEncoding::kPng, png}, kDefaultLimits);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->type(), CV_8UC3);
  EXPECT_EQ(decoded->size(), original.size());
  EXPECT_EQ(MaxAbsDiff(*decoded, original), 0);
}

TEST(DecodeImageTest, GreyPngStaysOneChannelAndRoundTripsExactly) {
  const cv::Mat original = GradientGray(21, 13);
  const std::string png = Encode(original, ".png");
  absl::StatusOr<cv::Mat> decoded =
      DecodeImage({ImageEncoding::kPng, png}, kDefaultLimits);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->type(), CV_8UC1);
  EXPECT_EQ(MaxAbsDiff(*decoded, original), 0);
}

TEST(DecodeImageTest, PngWithAlphaDecodesToBgr8WithoutAlpha) {
  const cv::Mat bgr = GradientBgr(24, 20);
  cv::Mat bgra;
  cv::cvtColor(bgr, bgra, cv::COLOR_BGR2BGRA);
  // A non-trivial alpha channel: it must be dropped, not blended in.
  for (int y = 0; y < bgra.rows; ++y) {
    for (int x = 0; x < bgra.cols; ++x) {
      bgra.at<cv::Vec4b>(y, x)[3] = static_cast<uchar>((x * 10 + y) % 256);
    }
  }
  const std::string png = Encode(bgra, ".png");
  absl::StatusOr<cv::Mat> decoded =
      DecodeImage({ImageEncoding::kPng, png}, kDefaultLimits);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->type(), CV_8UC3);
  EXPECT_EQ(MaxAbsDiff(*decoded, bgr), 0);
}

TEST(DecodeImageTest, GreyWithAlphaPngDecodesToBgr8WithoutAlpha) {
  constexpr int kWidth = 6, kHeight = 4;
  std::string pixels;
  cv::Mat expected(kHeight, kWidth, CV_8UC3);
  for (int y = 0; y < kHeight; ++y) {
    for (int x = 0; x < kWidth; ++x) {
      const auto grey = static_cast<uchar>(x * 40 + y * 5);
      pixels += static_cast<char>(grey);
      pixels += static_cast<char>(255 - x * 30);  // Alpha.
      expected.at<cv::Vec3b>(y, x) = cv::Vec3b(grey, grey, grey);
    }
  }
  const std::string png = MakePng(kWidth, kHeight, /*colour_type=*/4, pixels);
  absl::StatusOr<cv::Mat> decoded =
      DecodeImage({ImageEncoding::kPng, png}, kDefaultLimits);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->type(), CV_8UC3);
  EXPECT_EQ(MaxAbsDiff(*decoded, expected), 0);
}

TEST(DecodeImageTest, SixteenBitColourPngDecodesToBgr8) {
  const cv::Mat bgr = GradientBgr(19, 23);
  cv::Mat wide;
  bgr.convertTo(wide, CV_16UC3, 257.0);  // v -> v * 257: high byte is v.
  const std::string png = Encode(wide, ".png");
  absl::StatusOr<cv::Mat> decoded =
      DecodeImage({ImageEncoding::kPng, png}, kDefaultLimits);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->type(), CV_8UC3);
  EXPECT_EQ(MaxAbsDiff(*decoded, bgr), 0);
}

TEST(DecodeImageTest, SixteenBitGreyPngDecodesToGray8) {
  const cv::Mat gray = GradientGray(19, 23);
  cv::Mat wide;
  gray.convertTo(wide, CV_16UC1, 257.0);
  const std::string png = Encode(wide, ".png");
  absl::StatusOr<cv::Mat> decoded =
      DecodeImage({ImageEncoding::kPng, png}, kDefaultLimits);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->type(), CV_8UC1);
  EXPECT_EQ(MaxAbsDiff(*decoded, gray), 0);
}

TEST(DecodeImageTest, IgnoresRawGeometryFieldsForCompressedImages) {
  const cv::Mat original = GradientBgr(16, 8);
  const std::string png = Encode(original, ".png");
  absl::StatusOr<cv::Mat> decoded = DecodeImage(
      {ImageEncoding::kPng, png, /*width=*/-1, /*height=*/0, /*stride=*/-5},
      kDefaultLimits);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->size(), original.size());
}

// --- Raw frames ------------------------------------------------------------

TEST(DecodeImageTest, RawBgr8WithPaddedStrideIsAViewOverTheInput) {
  constexpr int kWidth = 5, kHeight = 4, kStride = 20;  // 15 bytes + 5 pad.
  // The last row needs no padding: exactly stride * (h - 1) + w * 3 bytes.
  std::string bytes(kStride * (kHeight - 1) + kWidth * 3, '\x7f');
  for (int y = 0; y < kHeight; ++y) {
    for (int x = 0; x < kWidth; ++x) {
      for (int c = 0; c < 3; ++c) {
        bytes[y * kStride + x * 3 + c] = static_cast<char>(y * 50 + x * 7 + c);
      }
    }
  }
  absl::StatusOr<cv::Mat> view = DecodeImage(
      {ImageEncoding::kBgr8, bytes, kWidth, kHeight, kStride}, kDefaultLimits);
  ASSERT_TRUE(view.ok()) << view.status();
  EXPECT_EQ(view->type(), CV_8UC3);
  EXPECT_EQ(view->size(), cv::Size(kWidth, kHeight));
  EXPECT_EQ(view->step[0], static_cast<size_t>(kStride));
  EXPECT_EQ(static_cast<const void*>(view->data),
            static_cast<const void*>(bytes.data()));
  for (int y = 0; y < kHeight; ++y) {
    for (int x = 0; x < kWidth; ++x) {
      const cv::Vec3b pixel = view->at<cv::Vec3b>(y, x);
      for (int c = 0; c < 3; ++c) {
        EXPECT_EQ(pixel[c], y * 50 + x * 7 + c) << y << "," << x << "," << c;
      }
    }
  }
}

TEST(DecodeImageTest, RawGray8WithPaddedStrideIsAViewOverTheInput) {
  constexpr int kWidth = 7, kHeight = 3, kStride = 16;
  std::string bytes(kStride * kHeight, '\xee');  // Full padding on every row.
  for (int y = 0; y < kHeight; ++y) {
    for (int x = 0; x < kWidth; ++x) {
      bytes[y * kStride + x] = static_cast<char>(y * 30 + x);
    }
  }
  absl::StatusOr<cv::Mat> view = DecodeImage(
      {ImageEncoding::kGray8, bytes, kWidth, kHeight, kStride}, kDefaultLimits);
  ASSERT_TRUE(view.ok()) << view.status();
  EXPECT_EQ(view->type(), CV_8UC1);
  EXPECT_EQ(view->size(), cv::Size(kWidth, kHeight));
  EXPECT_EQ(view->step[0], static_cast<size_t>(kStride));
  EXPECT_EQ(static_cast<const void*>(view->data),
            static_cast<const void*>(bytes.data()));
  for (int y = 0; y < kHeight; ++y) {
    for (int x = 0; x < kWidth; ++x) {
      EXPECT_EQ(view->at<uchar>(y, x), y * 30 + x) << y << "," << x;
    }
  }
}

TEST(DecodeImageTest, RawStrideZeroMeansTightlyPacked) {
  const cv::Mat original = GradientBgr(6, 5);
  const std::string bytes(original.ptr<char>(), original.total() * 3);
  absl::StatusOr<cv::Mat> view =
      DecodeImage({ImageEncoding::kBgr8, bytes, 6, 5}, kDefaultLimits);
  ASSERT_TRUE(view.ok()) << view.status();
  EXPECT_EQ(view->step[0], 18u);
  EXPECT_EQ(static_cast<const void*>(view->data),
            static_cast<const void*>(bytes.data()));
  EXPECT_EQ(MaxAbsDiff(*view, original), 0);
}

// --- PeekEncodedSize -------------------------------------------------------

TEST(PeekEncodedSizeTest, ReadsBaselineJpegSize) {
  const std::string jpeg = Encode(GradientBgr(123, 45), ".jpg");
  absl::StatusOr<cv::Size> size = PeekEncodedSize(ImageEncoding::kJpeg, jpeg);
  ASSERT_TRUE(size.ok()) << size.status();
  EXPECT_EQ(*size, cv::Size(123, 45));
}

TEST(PeekEncodedSizeTest, ReadsProgressiveJpegSize) {
  const std::string jpeg =
      Encode(GradientBgr(77, 130), ".jpg", {cv::IMWRITE_JPEG_PROGRESSIVE, 1});
  ASSERT_TRUE((FindSegment(JpegSegments(jpeg), 0xC2)).has_value());
  absl::StatusOr<cv::Size> size = PeekEncodedSize(ImageEncoding::kJpeg, jpeg);
  ASSERT_TRUE(size.ok()) << size.status();
  EXPECT_EQ(*size, cv::Size(77, 130));
}

TEST(PeekEncodedSizeTest, ReadsPngSize) {
  const std::string png = Encode(GradientGray(321, 7), ".png");
  absl::StatusOr<cv::Size> size = PeekEncodedSize(ImageEncoding::kPng, png);
  ASSERT_TRUE(size.ok()) << size.status();
  EXPECT_EQ(*size, cv::Size(321, 7));
}

TEST(PeekEncodedSizeTest, NeedsOnlyTheHeaderNotThePixels) {
  const std::string jpeg = Encode(GradientBgr(90, 60), ".jpg");
  const std::optional<JpegSegment> sof = FindSegment(JpegSegments(jpeg), 0xC0);
  ASSERT_TRUE(sof.has_value());
  absl::StatusOr<cv::Size> jpeg_size = PeekEncodedSize(
      ImageEncoding::kJpeg, std::string_view(jpeg).substr(0, sof->offset + 9));
  ASSERT_TRUE(jpeg_size.ok()) << jpeg_size.status();
  EXPECT_EQ(*jpeg_size, cv::Size(90, 60));

  const std::string png = Encode(GradientBgr(90, 60), ".png");
  absl::StatusOr<cv::Size> png_size =
      PeekEncodedSize(ImageEncoding::kPng, std::string_view(png).substr(0, 33));
  ASSERT_TRUE(png_size.ok()) << png_size.status();
  EXPECT_EQ(*png_size, cv::Size(90, 60));
}

// APP1 (EXIF) and COM segments before SOF, a DHT (0xffc4, in the SOF range
// but not a SOF) before SOF, fill bytes, and a fake SOF inside the EXIF
// payload: segments must be skipped by their length, not scanned.
TEST(PeekEncodedSizeTest, SkipsExifCommentAndDhtSegmentsBeforeSof) {
  const cv::Mat original = GradientBgr(57, 31);
  const std::string plain =
      Encode(original, ".jpg", {cv::IMWRITE_JPEG_QUALITY, 95});
  const std::vector<JpegSegment> segments = JpegSegments(plain);
  const std::optional<JpegSegment> dht = FindSegment(segments, 0xC4);
  const std::optional<JpegSegment> sof = FindSegment(segments, 0xC0);
  ASSERT_TRUE(dht.has_value());
  ASSERT_TRUE(sof.has_value());
  ASSERT_LT(sof->offset, dht->offset)
      << "expected the encoder to write DHT after SOF";

  const std::string fake_sof = std::string("\xff\xc0", 2) + Be16(17) + "\x08" +
                               Be16(16) + Be16(16) + std::string(10, '\x01');
  const std::string exif_payload =
      std::string("Exif\0\0", 6) + fake_sof + "MM\x00\x2a";
  const std::string app1 =
      std::string("\xff\xe1", 2) + Be16(2 + exif_payload.size()) + exif_payload;
  const std::string comment = "taken by a diver";
  const std::string com = std::string("\xff\xff\xff\xfe", 4) +  // Fill bytes.
                          Be16(2 + comment.size()) + comment;
  const std::string jpeg = plain.substr(0, 2) + app1 + com +
                           plain.substr(dht->offset, dht->size) +
                           plain.substr(2);

  absl::StatusOr<cv::Size> size = PeekEncodedSize(ImageEncoding::kJpeg, jpeg);
  ASSERT_TRUE(size.ok()) << size.status();
  EXPECT_EQ(*size, cv::Size(57, 31));

  absl::StatusOr<cv::Mat> decoded =
      DecodeImage({ImageEncoding::kJpeg, jpeg}, kDefaultLimits);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  absl::StatusOr<cv::Mat> expected =
      DecodeImage({ImageEncoding::kJpeg, plain}, kDefaultLimits);
  ASSERT_TRUE(expected.ok()) << expected.status();
  EXPECT_EQ(MaxAbsDiff(*decoded, *expected), 0);
}

TEST(PeekEncodedSizeTest, RejectsRawEncodingsWhichHaveNoHeader) {
  EXPECT_TRUE(IsInvalidArgumentWith(
      PeekEncodedSize(ImageEncoding::kBgr8, "abc").status(), {"no header"}));
  EXPECT_TRUE(IsInvalidArgumentWith(
      PeekEncodedSize(ImageEncoding::kGray8, "abc").status(), {"no header"}));
}

TEST(PeekEncodedSizeTest, RejectsJpegWithoutSofBeforeEoi) {
  const std::string jpeg("\xff\xd8\xff\xfe\x00\x04hi\xff\xd9", 10);
  EXPECT_TRUE(IsInvalidArgumentWith(
      PeekEncodedSize(ImageEncoding::kJpeg, jpeg).status(),
      {"malformed JPEG header", "0xffd9", "before any SOF"}));
}

TEST(PeekEncodedSizeTest, RejectsJpegSegmentWithLengthBelowTwo) {
  const std::string jpeg("\xff\xd8\xff\xe0\x00\x01", 6);
  EXPECT_TRUE(IsInvalidArgumentWith(
      PeekEncodedSize(ImageEncoding::kJpeg, jpeg).status(),
      {"malformed JPEG header", "length 1"}));
}

TEST(PeekEncodedSizeTest, RejectsJpegWithGarbageWhereAMarkerShouldBe) {
  const std::string jpeg("\xff\xd8\xff\xe0\x00\x02zzzz", 10);
  EXPECT_TRUE(IsInvalidArgumentWith(
      PeekEncodedSize(ImageEncoding::kJpeg, jpeg).status(),
      {"malformed JPEG header", "expected a marker at byte 6"}));
}

TEST(PeekEncodedSizeTest, RejectsJpegSofWithZeroSize) {
  EXPECT_TRUE(IsInvalidArgumentWith(
      PeekEncodedSize(ImageEncoding::kJpeg, JpegHeader(0, 10, "")).status(),
      {"malformed JPEG header", "0x10"}));
  EXPECT_TRUE(IsInvalidArgumentWith(
      PeekEncodedSize(ImageEncoding::kJpeg, JpegHeader(10, 0, "")).status(),
      {"malformed JPEG header", "10x0"}));
}

TEST(PeekEncodedSizeTest, RejectsPngWhoseFirstChunkIsNotIhdr) {
  std::string png = PngHeader(10, 10, "");
  png.replace(12, 4, "IDAT");
  EXPECT_TRUE(
      IsInvalidArgumentWith(PeekEncodedSize(ImageEncoding::kPng, png).status(),
                            {"malformed PNG header", "IHDR"}));
}

TEST(PeekEncodedSizeTest, RejectsPngIhdrWithZeroOrHugeSize) {
  EXPECT_TRUE(IsInvalidArgumentWith(
      PeekEncodedSize(ImageEncoding::kPng, PngHeader(0, 5, "")).status(),
      {"malformed PNG header", "0x5"}));
  EXPECT_TRUE(IsInvalidArgumentWith(
      PeekEncodedSize(ImageEncoding::kPng, PngHeader(5, 0x80000000u, ""))
          .status(),
      {"malformed PNG header", "5x2147483648"}));
}

// --- Bad input -------------------------------------------------------------

TEST(DecodeImageErrorTest, EmptyDataIsRejectedForEveryEncoding) {
  for (ImageEncoding encoding : {ImageEncoding::kJpeg, ImageEncoding::kPng,
                                 ImageEncoding::kBgr8, ImageEncoding::kGray8}) {
    EXPECT_TRUE(IsInvalidArgumentWith(
        DecodeImage({encoding, "", 4, 4}, kDefaultLimits).status(), {"empty"}));
  }
  EXPECT_TRUE(IsInvalidArgumentWith(
      PeekEncodedSize(ImageEncoding::kJpeg, "").status(), {"empty"}));
  EXPECT_TRUE(IsInvalidArgumentWith(
      PeekEncodedSize(ImageEncoding::kPng, "").status(), {"empty"}));
}

TEST(DecodeImageErrorTest, JpegWithIntactHeaderButCutDataFailsToDecode) {
  const std::string jpeg = Encode(GradientBgr(64, 64), ".jpg");
  const std::string cut = jpeg.substr(0, jpeg.size() * 2 / 3);
  const std::optional<JpegSegment> sos = FindSegment(JpegSegments(jpeg), 0xDA);
  ASSERT_TRUE(sos.has_value());
  ASSERT_GT(cut.size(), sos->offset + sos->size + 20);
  // The header is intact, so the size can still be read...
  absl::StatusOr<cv::Size> size = PeekEncodedSize(ImageEncoding::kJpeg, cut);
  ASSERT_TRUE(size.ok()) << size.status();
  EXPECT_EQ(*size, cv::Size(64, 64));
  // ...but the pixels cannot be decoded.
  EXPECT_TRUE(IsInvalidArgumentWith(
      DecodeImage({ImageEncoding::kJpeg, cut}, kDefaultLimits).status(),
      {"not a decodable JPEG", "truncated"}));
}

TEST(DecodeImageErrorTest, JpegCutInsideTheHeaderFailsToPeek) {
  const std::string jpeg = Encode(GradientBgr(64, 64), ".jpg");
  const std::optional<JpegSegment> sof = FindSegment(JpegSegments(jpeg), 0xC0);
  ASSERT_TRUE(sof.has_value());
  for (size_t length : {size_t{2}, size_t{3}, sof->offset + 3, sof->offset + 6,
                        sof->offset + 8}) {
    const std::string cut = jpeg.substr(0, length);
    EXPECT_TRUE(IsInvalidArgumentWith(
        PeekEncodedSize(ImageEncoding::kJpeg, cut).status(),
        {"truncated JPEG header"}))
        << "cut at " << length;
    EXPECT_TRUE(IsInvalidArgumentWith(
        DecodeImage({ImageEncoding::kJpeg, cut}, kDefaultLimits).status(),
        {"truncated JPEG header"}))
        << "cut at " << length;
  }
}

TEST(DecodeImageErrorTest, PngWithIntactHeaderButCutDataFailsToDecode) {
  const std::string png = Encode(GradientBgr(64, 64), ".png");
  const std::string cut = png.substr(0, png.size() * 2 / 3);
  absl::StatusOr<cv::Size> size = PeekEncodedSize(ImageEncoding::kPng, cut);
  ASSERT_TRUE(size.ok()) << size.status();
  EXPECT_TRUE(IsInvalidArgumentWith(
      DecodeImage({ImageEncoding::kPng, cut}, kDefaultLimits).status(),
      {"not a decodable PNG"}));
}

TEST(DecodeImageErrorTest, PngCutInsideTheHeaderFailsToPeek) {
  const std::string png = Encode(GradientBgr(64, 64), ".png");
  for (size_t length : {size_t{8}, size_t{20}, size_t{32}}) {
    EXPECT_TRUE(IsInvalidArgumentWith(
        DecodeImage({ImageEncoding::kPng, png.substr(0, length)},
                    kDefaultLimits)
            .status(),
        {"truncated PNG header"}))
        << "cut at " << length;
  }
}

TEST(DecodeImageErrorTest, PngWithValidHeaderAndGarbageBodyFailsToDecode) {
  const std::string png = PngHeader(16, 16, RandomBytes(200, 3));
  EXPECT_TRUE(IsInvalidArgumentWith(
      DecodeImage({ImageEncoding::kPng, png}, kDefaultLimits).status(),
      {"not a decodable PNG", "16x16"}));
}

TEST(DecodeImageErrorTest, JpegWithValidHeaderAndGarbageBodyFailsToDecode) {
  const std::string jpeg =
      JpegHeader(16, 16, RandomBytes(200, 5) + std::string("\xff\xd9", 2));
  EXPECT_TRUE(IsInvalidArgumentWith(
      DecodeImage({ImageEncoding::kJpeg, jpeg}, kDefaultLimits).status(),
      {"not a decodable JPEG"}));
}

// Cutting a JPEG anywhere must give an error, never a grey-padded image,
// a crash or a read past the end.
TEST(DecodeImageErrorTest, EveryTruncationOfAJpegIsRejected) {
  const std::string jpeg = Encode(GradientBgr(24, 16), ".jpg");
  ASSERT_TRUE(DecodeImage({ImageEncoding::kJpeg, jpeg}, kDefaultLimits).ok());
  for (size_t length = 1; length < jpeg.size(); ++length) {
    const absl::Status status =
        DecodeImage({ImageEncoding::kJpeg, jpeg.substr(0, length)},
                    kDefaultLimits)
            .status();
    ASSERT_TRUE(absl::IsInvalidArgument(status))
        << "cut at " << length << ": " << status;
  }
}

TEST(DecodeImageErrorTest, RandomBytesAreNeitherJpegNorPng) {
  const std::string bytes = RandomBytes(1000, 42);
  EXPECT_TRUE(IsInvalidArgumentWith(
      DecodeImage({ImageEncoding::kJpeg, bytes}, kDefaultLimits).status(),
      {"not a JPEG"}));
  EXPECT_TRUE(IsInvalidArgumentWith(
      DecodeImage({ImageEncoding::kPng, bytes}, kDefaultLimits).status(),
      {"not a PNG"}));
}

TEST(DecodeImageErrorTest, PngDeclaredAsJpegIsAnEncodingMismatch) {
  const std::string png = Encode(GradientBgr(8, 8), ".png");
  EXPECT_TRUE(IsInvalidArgumentWith(
      DecodeImage({ImageEncoding::kJpeg, png}, kDefaultLimits).status(),
      {"encoding mismatch", "data is PNG", "declared JPEG"}));
}

TEST(DecodeImageErrorTest, JpegDeclaredAsPngIsAnEncodingMismatch) {
  const std::string jpeg = Encode(GradientBgr(8, 8), ".jpg");
  EXPECT_TRUE(IsInvalidArgumentWith(
      DecodeImage({ImageEncoding::kPng, jpeg}, kDefaultLimits).status(),
      {"encoding mismatch", "data is JPEG", "declared PNG"}));
}

TEST(DecodeImageErrorTest, OversizedPngIsRejectedNamingBothSizes) {
  const std::string png = Encode(GradientGray(5000, 10), ".png");
  EXPECT_TRUE(IsInvalidArgumentWith(
      DecodeImage({ImageEncoding::kPng, png}, kDefaultLimits).status(),
      {"image 5000x10 exceeds the limit 4096x4096"}));
}

TEST(DecodeImageErrorTest, TooTallJpegIsRejectedByCustomLimits) {
  const std::string jpeg = Encode(GradientBgr(16, 64), ".jpg");
  EXPECT_TRUE(IsInvalidArgumentWith(
      DecodeImage({ImageEncoding::kJpeg, jpeg},
                  ImageLimits{.max_width = 32, .max_height = 32})
          .status(),
      {"image 16x64 exceeds the limit 32x32"}));
  EXPECT_TRUE(DecodeImage({ImageEncoding::kJpeg, jpeg},
                          ImageLimits{.max_width = 16, .max_height = 64})
                  .ok());
}

// The size check must come from the header, before any decoding: a header
// claiming a huge image followed by garbage is "too large", not "corrupt".
TEST(DecodeImageErrorTest, HugePngHeaderIsRejectedByPeekBeforeDecoding) {
  const std::string png = PngHeader(100000, 100000, RandomBytes(64, 7));
  const absl::Status status =
      DecodeImage({ImageEncoding::kPng, png}, kDefaultLimits).status();
  EXPECT_TRUE(IsInvalidArgumentWith(
      status, {"image 100000x100000 exceeds the limit 4096x4096"}));
  EXPECT_FALSE(absl::StrContains(status.message(), "decodable")) << status;
}

TEST(DecodeImageErrorTest, HugeJpegHeaderIsRejectedByPeekBeforeDecoding) {
  const std::string jpeg = JpegHeader(65000, 30000, RandomBytes(64, 9));
  const absl::Status status =
      DecodeImage({ImageEncoding::kJpeg, jpeg}, kDefaultLimits).status();
  EXPECT_TRUE(IsInvalidArgumentWith(
      status, {"image 65000x30000 exceeds the limit 4096x4096"}));
  EXPECT_FALSE(absl::StrContains(status.message(), "decodable")) << status;
}

TEST(DecodeImageErrorTest, RawDataShorterThanGeometryIsRejected) {
  // 4x3 BGR8 with stride 16 needs 16 * 2 + 12 = 44 bytes.
  const std::string bytes(43, '\0');
  EXPECT_TRUE(IsInvalidArgumentWith(
      DecodeImage({ImageEncoding::kBgr8, bytes, 4, 3, 16}, kDefaultLimits)
          .status(),
      {"needs at least 44 bytes, got 43"}));
  EXPECT_TRUE(IsInvalidArgumentWith(
      DecodeImage({ImageEncoding::kGray8, bytes, 10, 5}, kDefaultLimits)
          .status(),
      {"needs at least 50 bytes, got 43"}));
}

TEST(DecodeImageErrorTest, RawStrideBelowRowSizeIsRejected) {
  const std::string bytes(1000, '\0');
  EXPECT_TRUE(IsInvalidArgumentWith(
      DecodeImage({ImageEncoding::kBgr8, bytes, 10, 5, 29}, kDefaultLimits)
          .status(),
      {"stride 29", "width * channels = 30"}));
  EXPECT_TRUE(IsInvalidArgumentWith(
      DecodeImage({ImageEncoding::kGray8, bytes, 10, 5, -10}, kDefaultLimits)
          .status(),
      {"stride -10"}));
}

TEST(DecodeImageErrorTest, RawZeroOrNegativeSizeIsRejected) {
  const std::string bytes(100, '\0');
  EXPECT_TRUE(IsInvalidArgumentWith(
      DecodeImage({ImageEncoding::kGray8, bytes, 0, 5}, kDefaultLimits)
          .status(),
      {"invalid size 0x5"}));
  EXPECT_TRUE(IsInvalidArgumentWith(
      DecodeImage({ImageEncoding::kBgr8, bytes, 5, 0}, kDefaultLimits).status(),
      {"invalid size 5x0"}));
  EXPECT_TRUE(IsInvalidArgumentWith(
      DecodeImage({ImageEncoding::kBgr8, bytes, -3, 2}, kDefaultLimits)
          .status(),
      {"invalid size -3x2"}));
}

TEST(DecodeImageErrorTest, OversizedRawFrameIsRejected) {
  const std::string bytes(5000, '\0');
  EXPECT_TRUE(IsInvalidArgumentWith(
      DecodeImage({ImageEncoding::kGray8, bytes, 5000, 1}, kDefaultLimits)
          .status(),
      {"image 5000x1 exceeds the limit 4096x4096"}));
}

TEST(DecodeImageErrorTest, NonPositiveLimitsAreRejected) {
  const std::string png = Encode(GradientBgr(8, 8), ".png");
  EXPECT_TRUE(IsInvalidArgumentWith(
      DecodeImage({ImageEncoding::kPng, png},
                  ImageLimits{.max_width = 0, .max_height = 100})
          .status(),
      {"invalid image limits 0x100"}));
}

}  // namespace
}  // namespace diverlink::perception
