// SPDX-License-Identifier: Apache-2.0

#include "client/pilot/closed_loop.h"

#include <algorithm>
#include <cmath>
#include <deque>
#include <filesystem>
#include <fstream>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/proto_time.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"

namespace diverlink::pilot {
namespace {

bool InCentralThird(double offset) { return std::abs(offset) <= 1.0 / 3.0; }

// The least share of the diver's light reaching the camera for the diver
// to count as in view: about 6 m in clear reef water, 2-3 m in murky.
constexpr float kMinTransmission = 0.1f;

struct Series {
  std::string name;
  cv::Scalar colour;
  std::vector<cv::Point2d> points;  // (time s, value).
};

// One panel of a plot: the series over time within [y_min, y_max], with a
// zero line, a title and a legend.
void DrawPanel(cv::Mat& canvas, const cv::Rect& area, const std::string& title,
               const std::vector<Series>& series, double t_max, double y_min,
               double y_max) {
  cv::rectangle(canvas, area, cv::Scalar(200, 200, 200));
  auto to_px = [&](const cv::Point2d& p) {
    const double x = area.x + area.width * std::clamp(p.x / t_max, 0.0, 1.0);
    const double v = std::clamp(p.y, y_min, y_max);
    const double y = area.y + area.height * (y_max - v) / (y_max - y_min);
    return cv::Point(static_cast<int>(x), static_cast<int>(y));
  };
  if (y_min < 0 && y_max > 0) {
    cv::line(canvas, to_px({0, 0}), to_px({t_max, 0}),
             cv::Scalar(170, 170, 170));
  }
  for (double t = 0; t <= t_max; t += 10) {
    const cv::Point p = to_px({t, y_min});
    cv::line(canvas, p, p - cv::Point(0, 4), cv::Scalar(120, 120, 120));
    if (static_cast<int>(t) % 30 == 0) {
      cv::putText(canvas, absl::StrCat(static_cast<int>(t), "s"),
                  p + cv::Point(-8, 14), cv::FONT_HERSHEY_PLAIN, 0.9,
                  cv::Scalar(80, 80, 80));
    }
  }
  cv::putText(canvas, absl::StrFormat("%s [%.2f, %.2f]", title, y_min, y_max),
              cv::Point(area.x + 4, area.y + 14), cv::FONT_HERSHEY_PLAIN, 1.0,
              cv::Scalar(0, 0, 0));
  int legend_x = area.x + area.width - 10;
  for (auto it = series.rbegin(); it != series.rend(); ++it) {
    if (it->name.empty()) continue;
    int baseline;
    const cv::Size size =
        cv::getTextSize(it->name, cv::FONT_HERSHEY_PLAIN, 1.0, 1, &baseline);
    legend_x -= size.width + 30;
    cv::line(canvas, cv::Point(legend_x, area.y + 10),
             cv::Point(legend_x + 20, area.y + 10), it->colour, 2);
    cv::putText(canvas, it->name, cv::Point(legend_x + 24, area.y + 14),
                cv::FONT_HERSHEY_PLAIN, 1.0, it->colour);
  }
  for (const Series& s : series) {
    for (size_t i = 1; i < s.points.size(); ++i) {
      // Gaps (NaN: not detected) break the line.
      if (std::isnan(s.points[i].y) || std::isnan(s.points[i - 1].y)) continue;
      cv::line(canvas, to_px(s.points[i - 1]), to_px(s.points[i]), s.colour, 1,
               cv::LINE_AA);
    }
  }
}

absl::Status WritePlot(const std::string& path, const std::string& heading,
                       const std::vector<std::vector<Series>>& panels,
                       const std::vector<std::pair<double, double>>& ranges,
                       const std::vector<std::string>& titles, double t_max) {
  constexpr int kWidth = 1400, kPanel = 180, kMargin = 30;
  cv::Mat canvas(kMargin + static_cast<int>(panels.size()) * (kPanel + kMargin),
                 kWidth, CV_8UC3, cv::Scalar(255, 255, 255));
  cv::putText(canvas, heading, cv::Point(10, 20), cv::FONT_HERSHEY_PLAIN, 0.95,
              cv::Scalar(0, 0, 0));
  for (size_t i = 0; i < panels.size(); ++i) {
    const cv::Rect area(50, kMargin + static_cast<int>(i) * (kPanel + kMargin),
                        kWidth - 70, kPanel);
    DrawPanel(canvas, area, titles[i], panels[i], t_max, ranges[i].first,
              ranges[i].second);
  }
  if (!cv::imwrite(path, canvas)) {
    return absl::UnavailableError(absl::StrCat("cannot write ", path));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<ClosedLoopReport> RunClosedLoop(const PilotConfig& config,
                                               const ClosedLoopOptions& options,
                                               SimWorld& world,
                                               SessionLink& session,
                                               Controller& controller,
                                               PilotLog* log) {
  ClosedLoopReport report;
  const double tick_s = 1.0 / config.control_rate_hz();
  const absl::Time epoch = world.epoch();
  auto at = [epoch](double s) { return epoch + absl::Seconds(s); };
  struct Pending {
    double arrival_s;
    v1::FrameResult result;
  };
  std::deque<Pending> pending;
  Snapshotter snapshots(config.snapshots().directory(), log);
  std::vector<unsigned char> scratch;
  v1::Frame frame;
  double next_tick_s = 0;
  int unreachable = 0;
  double server_ms = 0;
  int results = 0;

  // Control ticks (and the results due by then) up to `until_s`.
  auto run_ticks = [&](double until_s) {
    while (next_tick_s <= until_s) {
      while (!pending.empty() && pending.front().arrival_s <= next_tick_s) {
        const v1::FrameResult& result = pending.front().result;
        controller.OnResult(result, at(pending.front().arrival_s));
        server_ms +=
            absl::ToDoubleMilliseconds(FromProto(result.timings().total()));
        ++results;
        const uint64_t seq = result.sequence();
        if (seq >= 1 && seq <= report.records.size()) {
          FrameRecord& r = report.records[seq - 1];
          r.detected = controller.followed().has_value();
          if (r.detected) {
            const ServoErrors e = MeasureBox(*controller.followed());
            r.horizontal = e.horizontal;
            r.vertical = e.vertical;
            r.size = e.size;
          }
        }
        if (result.has_instruction()) {
          report.instructions.push_back(result.instruction());
        }
        pending.pop_front();
      }
      const AquaCommand command = controller.Tick(at(next_tick_s));
      world.Send(command).IgnoreError();
      world.Advance(tick_s);
      report.ticks.push_back({next_tick_s, command, controller.activity().task,
                              controller.activity().instruction_id});
      next_tick_s += tick_s;
    }
  };

  for (int i = 0; i < world.frames(); ++i) {
    const double t = i / world.fps();
    run_ticks(t);
    sim::FrameTruth truth;
    const client::CapturedFrame captured = world.Capture(i, &truth);
    EncodeFrame(captured.bgr, config.camera(), static_cast<uint64_t>(i) + 1,
                captured.time, scratch, frame);
    absl::StatusOr<v1::FrameResult> result = session.Send(frame);
    FrameRecord rec{};
    rec.time_s = t;
    const Eigen::Vector3d& p = world.aqua().state().position;
    rec.robot_x = p.x();
    rec.robot_y = p.y();
    rec.robot_z = p.z();
    // A diver the water hides (left far behind) is not framed, however
    // central its box.
    if (!truth.divers.empty() && !truth.divers[0].box.empty() &&
        truth.divers[0].transmission >= kMinTransmission) {
      const cv::Rect& b = truth.divers[0].box;
      const double w = captured.bgr.cols, h = captured.bgr.rows;
      const ServoErrors e = MeasureBox(
          {b.x / w, b.y / h, (b.x + b.width) / w, (b.y + b.height) / h});
      rec.diver_visible = true;
      rec.true_horizontal = e.horizontal;
      rec.true_vertical = e.vertical;
      rec.true_size = e.size;
      rec.true_width = b.width / w;
      rec.true_height = b.height / h;
    }
    if (result.ok()) {
      unreachable = 0;
      if (options.results != nullptr) {
        if (absl::Status s =
                options.results->Write(options.recording, i, *result);
            !s.ok()) {
          return s;
        }
      }
      pending.push_back({t + absl::ToDoubleSeconds(options.latency), *result});
    } else if (++unreachable > 50 && !session.connected()) {
      return absl::UnavailableError(
          absl::StrCat("closed loop: the server stayed unreachable: ",
                       result.status().message()));
    }
    snapshots.Offer(controller.activity(),
                    controller.parameters().Get("snapshot_interval_s"),
                    captured.time, frame.sequence(), frame.image().data());
    report.records.push_back(rec);
  }
  run_ticks(world.frames() / world.fps());

  int centred = 0, sized = 0, kept_up = 0, detected = 0, counted = 0;
  const double target = config.servo().target_size();
  for (const FrameRecord& r : report.records) {
    if (options.follow_until_s > 0 && r.time_s >= options.follow_until_s) {
      continue;
    }
    ++counted;
    if (r.detected) ++detected;
    if (!r.diver_visible) continue;
    if (InCentralThird(r.true_horizontal) && InCentralThird(r.true_vertical)) {
      ++centred;
      if (r.true_size >= 0.5 * target) ++kept_up;
    }
    if (std::abs(r.true_size / target - 1.0) <= 0.3) ++sized;
  }
  report.frames = static_cast<int>(report.records.size());
  report.mean_server_ms = results ? server_ms / results : 0;
  report.follow_frames = counted;
  report.centred_share = counted ? static_cast<double>(centred) / counted : 0;
  report.size_share = counted ? static_cast<double>(sized) / counted : 0;
  report.kept_up_share = counted ? static_cast<double>(kept_up) / counted : 0;
  report.detected_share = counted ? static_cast<double>(detected) / counted : 0;

  // The first instruction's hover.
  if (!report.instructions.empty()) {
    const uint64_t id = report.instructions.front().instruction_id();
    const TickRecord* start = nullptr;
    for (const TickRecord& tick : report.ticks) {
      const bool hovering = tick.instruction_id == id && tick.task == HOVER;
      if (!start && hovering) start = &tick;
      if (start && !hovering) {
        report.hover_s = tick.time_s - start->time_s;
        break;
      }
    }
    if (start) {
      report.hover_start_s = start->time_s;
      if (report.hover_s == 0) {
        report.hover_s = report.ticks.back().time_s - start->time_s;
      }
      // Drift: the farthest the robot got from where it began hovering
      // (after slowing down: from 3 s in).
      const FrameRecord* origin = nullptr;
      for (const FrameRecord& r : report.records) {
        if (r.time_s < start->time_s + 3) continue;
        if (r.time_s > start->time_s + report.hover_s) break;
        if (!origin) origin = &r;
        report.hover_drift_m = std::max(
            report.hover_drift_m,
            std::hypot(r.robot_x - origin->robot_x, r.robot_y - origin->robot_y,
                       r.robot_z - origin->robot_z));
      }
    }
  }
  return report;
}

absl::Status WriteClosedLoopPlots(const ClosedLoopReport& report,
                                  double target_size, const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  const double t_max = report.ticks.empty() ? 1 : report.ticks.back().time_s;
  const double nan = std::nan("");
  Series h_true{"true", cv::Scalar(200, 80, 0), {}};
  Series v_true{"true", cv::Scalar(200, 80, 0), {}};
  Series s_true{"true", cv::Scalar(200, 80, 0), {}};
  Series h_seen{"detected", cv::Scalar(0, 0, 220), {}};
  Series v_seen{"detected", cv::Scalar(0, 0, 220), {}};
  Series s_seen{"detected", cv::Scalar(0, 0, 220), {}};
  for (const FrameRecord& r : report.records) {
    h_seen.points.emplace_back(r.time_s, r.detected ? r.horizontal : nan);
    v_seen.points.emplace_back(r.time_s, r.detected ? r.vertical : nan);
    s_seen.points.emplace_back(r.time_s,
                               r.detected ? r.size / target_size - 1.0 : nan);
    h_true.points.emplace_back(r.time_s,
                               r.diver_visible ? r.true_horizontal : nan);
    v_true.points.emplace_back(r.time_s,
                               r.diver_visible ? r.true_vertical : nan);
    s_true.points.emplace_back(
        r.time_s, r.diver_visible ? r.true_size / target_size - 1.0 : nan);
  }
  Series third_hi{
      "central third", cv::Scalar(0, 160, 0), {{0, 1.0 / 3}, {t_max, 1.0 / 3}}};
  Series third_lo{
      "", cv::Scalar(0, 160, 0), {{0, -1.0 / 3}, {t_max, -1.0 / 3}}};
  Series size_hi{"+-30 %", cv::Scalar(0, 160, 0), {{0, 0.3}, {t_max, 0.3}}};
  Series size_lo{"", cv::Scalar(0, 160, 0), {{0, -0.3}, {t_max, -0.3}}};
  const std::string heading = ClosedLoopSummary(report);
  if (absl::Status s =
          WritePlot(dir + "/errors.png", heading,
                    {{third_hi, third_lo, h_seen, h_true},
                     {third_hi, third_lo, v_seen, v_true},
                     {size_hi, size_lo, s_seen, s_true}},
                    {{-1, 1}, {-1, 1}, {-1, 1.5}},
                    {"horizontal offset of the diver's box (right > 0)",
                     "vertical offset (up > 0)", "apparent size / target - 1"},
                    t_max);
      !s.ok()) {
    return s;
  }
  Series yaw{"yaw", cv::Scalar(200, 0, 0), {}},
      pitch{"pitch", cv::Scalar(0, 0, 200), {}};
  Series heave{"heave", cv::Scalar(0, 140, 0), {}},
      speed{"speed", cv::Scalar(0, 0, 0), {}};
  Series hover{"hover (instruction)", cv::Scalar(0, 150, 230), {}};
  for (const TickRecord& t : report.ticks) {
    yaw.points.emplace_back(t.time_s, t.command.yaw);
    pitch.points.emplace_back(t.time_s, t.command.pitch);
    heave.points.emplace_back(t.time_s, t.command.heave);
    speed.points.emplace_back(t.time_s, t.command.speed);
    hover.points.emplace_back(
        t.time_s, t.instruction_id != 0 && t.task == HOVER ? -0.9 : nan);
  }
  if (absl::Status s = WritePlot(
          dir + "/commands.png", heading,
          {{yaw, hover}, {pitch, heave}, {speed}},
          {{-1, 1}, {-1, 1}, {-0.3, 1}},
          {"yaw command", "pitch and heave commands", "speed command"}, t_max);
      !s.ok()) {
    return s;
  }
  std::ofstream frames(dir + "/frames.csv");
  frames << "time_s,diver_visible,true_horizontal,true_vertical,true_size,"
            "true_width,true_height,detected,horizontal,vertical,size,"
            "robot_x,robot_y,robot_z\n";
  for (const FrameRecord& r : report.records) {
    frames << absl::StrFormat(
        "%.2f,%d,%.4f,%.4f,%.4f,%.4f,%.4f,%d,%.4f,%.4f,%.4f,%.3f,%.3f,%.3f\n",
        r.time_s, r.diver_visible, r.true_horizontal, r.true_vertical,
        r.true_size, r.true_width, r.true_height, r.detected, r.horizontal,
        r.vertical, r.size, r.robot_x, r.robot_y, r.robot_z);
  }
  std::ofstream ticks(dir + "/ticks.csv");
  ticks << "time_s,roll,pitch,yaw,heave,speed,task,instruction\n";
  for (const TickRecord& t : report.ticks) {
    ticks << absl::StrFormat("%.2f,%.4f,%.4f,%.4f,%.4f,%.4f,%s,%d\n", t.time_s,
                             t.command.roll, t.command.pitch, t.command.yaw,
                             t.command.heave, t.command.speed,
                             Task_Name(t.task), t.instruction_id);
  }
  if (!frames || !ticks) {
    return absl::UnavailableError(
        absl::StrCat("cannot write the CSVs in ", dir));
  }
  return absl::OkStatus();
}

std::string ClosedLoopSummary(const ClosedLoopReport& r) {
  std::string instructions;
  for (const v1::Instruction& in : r.instructions) {
    absl::StrAppend(&instructions, instructions.empty() ? "" : ", ", in.text());
  }
  return absl::StrFormat(
      "%d follow frames: centred %.1f %%, size within 30 %% %.1f %%, "
      "kept up %.1f %%, detected %.1f %%; server %.1f ms/frame; "
      "instructions [%s]; hover %.1f s from %.1f s, drift %.3f m",
      r.follow_frames, 100 * r.centred_share, 100 * r.size_share,
      100 * r.kept_up_share, 100 * r.detected_share, r.mean_server_ms,
      instructions, r.hover_s, r.hover_start_s, r.hover_drift_m);
}

}  // namespace diverlink::pilot
