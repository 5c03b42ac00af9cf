// SPDX-License-Identifier: Apache-2.0

#include "eval/mdpm_figure.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_format.h"
#include "opencv2/imgproc.hpp"

namespace diverlink::eval {
namespace {

const cv::Scalar kWhite(255, 255, 255);
const cv::Scalar kBlack(0, 0, 0);
const cv::Scalar kGrey(150, 150, 150);
const cv::Scalar kLabel(0, 255, 0);        // Green: the diver's box.
const cv::Scalar kFins(0, 140, 255);       // Orange: the fins' box.
const cv::Scalar kDetection(255, 0, 255);  // Magenta: MDPM's box.

// Oldest blue, newest red.
cv::Scalar TimeColour(int t, int n) {
  const double a = n > 1 ? static_cast<double>(t) / (n - 1) : 1.0;
  return cv::Scalar(255 * (1 - a), 60, 255 * a);
}

void Text(cv::Mat& img, const std::string& s, cv::Point at, double scale = 0.45,
          const cv::Scalar& colour = kBlack, int thickness = 1) {
  cv::putText(img, s, at, cv::FONT_HERSHEY_SIMPLEX, scale, colour, thickness,
              cv::LINE_AA);
}

// The windows as MdpmTracker lays them out for a frame of `size`.
struct Grid {
  int window;
  cv::Size cells;
  cv::Point origin;
  cv::Rect Cell(int index) const {
    return cv::Rect(origin.x + (index % cells.width) * window,
                    origin.y + (index / cells.width) * window, window, window);
  }
};

Grid GridFor(cv::Size size, const perception::MdpmParams& p) {
  Grid g;
  g.window = std::max(
      4, static_cast<int>(std::lround(p.window_px * size.width / 640.0)));
  g.cells = cv::Size(std::max(1, size.width / g.window),
                     std::max(1, size.height / g.window));
  g.origin = cv::Point((size.width - g.cells.width * g.window) / 2,
                       (size.height - g.cells.height * g.window) / 2);
  return g;
}

// A plot area with axes; maps data to pixels.
struct Plot {
  cv::Rect area;
  double x0, x1, y0, y1;
  cv::Point At(double x, double y) const {
    const double u = (x - x0) / (x1 - x0), v = (y - y0) / (y1 - y0);
    return cv::Point(
        area.x + static_cast<int>(std::lround(u * area.width)),
        area.y + area.height - static_cast<int>(std::lround(v * area.height)));
  }
  // Ticks every x_step and y_step from the origin.
  void Axes(cv::Mat& img, const std::string& title, const std::string& xlabel,
            double x_step, double y_step, const char* xfmt) const {
    cv::rectangle(img, area, kBlack, 1);
    Text(img, title, cv::Point(area.x - 40, area.y - 8), 0.45);
    Text(img, xlabel,
         cv::Point(area.x + area.width / 2 - 50, area.y + area.height + 34));
    for (double x = x0; x <= x1 + 1e-9; x += x_step) {
      const cv::Point p = At(x, y0);
      cv::line(img, p, p + cv::Point(0, 4), kBlack, 1);
      Text(img, absl::StrFormat(xfmt, x), p + cv::Point(-10, 18), 0.4);
    }
    for (double y = y0; y <= y1 + 1e-9; y += y_step) {
      const cv::Point p = At(x0, y);
      cv::line(img, p, p - cv::Point(4, 0), kBlack, 1);
      Text(img, absl::StrFormat("%.0f", y), p + cv::Point(-38, 5), 0.4);
    }
  }
};

}  // namespace

cv::Mat TrajectoryFigure(const std::vector<cv::Mat>& slide,
                         const perception::MdpmDetection& d,
                         const FigureInfo& info) {
  const cv::Mat& last = slide.back();
  const Grid grid = GridFor(last.size(), info.params);
  const int n = static_cast<int>(d.windows.size());
  constexpr int kTop = 28, kPanel = 480, kStrip = 118;
  cv::Mat canvas(kTop + last.rows + kStrip, last.cols + kPanel, CV_8UC3,
                 kWhite);
  Text(canvas, info.title, cv::Point(8, 19), 0.55);

  // The frame with the trajectory.
  cv::Mat frame = last.clone();
  if (info.label.area() > 0) cv::rectangle(frame, info.label, kLabel, 2);
  if (info.flippers.area() > 0) cv::rectangle(frame, info.flippers, kFins, 1);
  for (int t = 0; t < n; ++t) {
    cv::rectangle(frame, grid.Cell(d.windows[t]), TimeColour(t, n), 1);
  }
  for (int t = 1; t < n; ++t) {
    const cv::Rect a = grid.Cell(d.windows[t - 1]), b = grid.Cell(d.windows[t]);
    cv::line(frame, (a.tl() + a.br()) / 2, (b.tl() + b.br()) / 2,
             TimeColour(t, n), 2, cv::LINE_AA);
  }
  cv::rectangle(frame, d.box, kDetection, 2);
  frame.copyTo(canvas(cv::Rect(0, kTop, last.cols, last.rows)));
  const int legend_y = kTop + last.rows - 10;
  cv::rectangle(canvas, cv::Rect(0, legend_y - 16, last.cols, 22),
                cv::Scalar(40, 40, 40), cv::FILLED);
  Text(canvas, "diver box", cv::Point(8, legend_y), 0.45, kLabel);
  Text(canvas, "fins", cv::Point(100, legend_y), 0.45, kFins);
  Text(canvas, "MDPM box", cv::Point(150, legend_y), 0.45, kDetection);
  Text(canvas, "windows: oldest", cv::Point(250, legend_y), 0.45,
       TimeColour(0, 2));
  Text(canvas, "newest", cv::Point(385, legend_y), 0.45, TimeColour(1, 2));

  // The strip of window crops, each from its own frame.
  const int strip_y = kTop + last.rows + 24;
  Text(canvas,
       absl::StrFormat("the trajectory's %d windows, frame by frame (%dx%d "
                       "px each), oldest left",
                       n, grid.window, grid.window),
       cv::Point(8, strip_y - 6), 0.45);
  const int cell = std::min(72, (canvas.cols - 16) / std::max(1, n) - 4);
  for (int t = 0; t < n && t < static_cast<int>(slide.size()); ++t) {
    cv::Mat crop;
    cv::resize(slide[t](grid.Cell(d.windows[t])), crop, cv::Size(cell, cell), 0,
               0, cv::INTER_NEAREST);
    const cv::Rect at(8 + t * (cell + 4), strip_y, cell, cell);
    crop.copyTo(canvas(at));
    cv::rectangle(canvas, at, TimeColour(t, n), 2);
    Text(canvas, absl::StrFormat("%.0f", d.values[t]),
         cv::Point(at.x + 4, at.y + cell + 16), 0.4);
  }

  // Values over time.
  const int px = last.cols + 60;
  const double span_s = d.bin_hz > 0 ? (n - 1) / (d.bin_hz * n) : n - 1;
  // Relative evidence's values are departures from the windows' running
  // means, up to about a hundred grey levels either way.
  Plot values{cv::Rect(px, kTop + 40, kPanel - 90, 150), 0, span_s,
              info.params.relative ? -100.0 : 0.0,
              info.params.relative ? 100.0 : 255.0};
  values.Axes(canvas, "values on the trajectory (" + info.feature + ")",
              "time in the slide (s)", span_s > 1.2 ? 0.2 : 0.1, 50, "%.1f");
  for (int t = 1; t < n; ++t) {
    const double dt = n > 1 ? span_s / (n - 1) : 0;
    cv::line(canvas, values.At((t - 1) * dt, d.values[t - 1]),
             values.At(t * dt, d.values[t]), kBlack, 2, cv::LINE_AA);
  }
  for (int t = 0; t < n; ++t) {
    const double dt = n > 1 ? span_s / (n - 1) : 0;
    cv::circle(canvas, values.At(t * dt, d.values[t]), 4, TimeColour(t, n),
               cv::FILLED, cv::LINE_AA);
  }

  // The amplitude spectrum with the band and delta.
  const int bins = static_cast<int>(d.spectrum.size());
  const double max_hz = std::max(1.0, (bins - 0.5) * d.bin_hz);
  double top = info.params.threshold * 1.3;
  for (float a : d.spectrum) top = std::max(top, static_cast<double>(a) * 1.1);
  double y_step = 25;
  for (double step : {25.0, 50.0, 100.0, 200.0, 250.0, 500.0, 1000.0}) {
    y_step = step;
    if (top / step <= 5) break;
  }
  top = std::ceil(top / y_step) * y_step;
  Plot spectrum{cv::Rect(px, kTop + 260, kPanel - 90, 190), 0, max_hz, 0, top};
  const cv::Point b0 = spectrum.At(info.params.band_low_hz, top);
  const cv::Point b1 =
      spectrum.At(std::min<double>(info.params.band_high_hz, max_hz), 0);
  cv::rectangle(canvas, cv::Rect(b0, b1), cv::Scalar(200, 240, 200),
                cv::FILLED);
  Text(canvas, "1-2 Hz", b0 + cv::Point(4, 16), 0.45, cv::Scalar(0, 120, 0));
  const int bar = std::max(
      3, static_cast<int>(0.35 * spectrum.area.width * d.bin_hz / max_hz));
  for (int k = 0; k < bins; ++k) {
    const double f = k * d.bin_hz;
    const cv::Point p0 = spectrum.At(f, 0), p1 = spectrum.At(f, d.spectrum[k]);
    const bool best = std::abs(f - d.frequency_hz) < 1e-3;
    cv::rectangle(canvas, cv::Point(p0.x - bar / 2, p0.y),
                  cv::Point(p1.x + bar / 2, p1.y),
                  best ? cv::Scalar(0, 0, 220) : kGrey, cv::FILLED);
  }
  const int dy = spectrum.At(0, info.params.threshold).y;
  for (int x = spectrum.area.x; x < spectrum.area.x + spectrum.area.width;
       x += 10) {
    cv::line(canvas, cv::Point(x, dy), cv::Point(x + 5, dy),
             cv::Scalar(0, 0, 220), 1);
  }
  Text(canvas, absl::StrFormat("delta = %.0f", info.params.threshold),
       cv::Point(spectrum.area.x + spectrum.area.width - 90, dy - 6), 0.4,
       cv::Scalar(0, 0, 220));
  spectrum.Axes(canvas,
                absl::StrFormat("amplitude |X(f)| (detrended); peak %.0f at "
                                "%.2f Hz",
                                d.score, d.frequency_hz),
                "frequency (Hz)", 1.0, y_step, "%.0f");
  return canvas;
}

}  // namespace diverlink::eval
