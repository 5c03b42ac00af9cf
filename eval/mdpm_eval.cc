// SPDX-License-Identifier: Apache-2.0

#include "eval/mdpm_eval.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "absl/time/time.h"
#include "eval/mdpm_figure.h"
#include "eval/mdpm_metrics.h"
#include "opencv2/imgcodecs.hpp"
#include "sim/renderer.h"
#include "sim/simulation.h"
#include "sim/world.h"

namespace diverlink::eval {
namespace {

constexpr double kDeg = M_PI / 180.0;
constexpr float kFovDeg = 70.0f;
// The real recording's rate is not known (README): assumed.
constexpr double kRealFps = 30.0;

void SetVec(sim::Vec3* v, double x, double y, double z) {
  v->set_x(static_cast<float>(x));
  v->set_y(static_cast<float>(y));
  v->set_z(static_cast<float>(z));
}

class Rng {
 public:
  explicit Rng(uint64_t seed) : rng_(seed * 0x9e3779b97f4a7c15ull + 0x5eed) {}
  double Uniform(double lo, double hi) {
    return std::uniform_real_distribution<double>(lo, hi)(rng_);
  }

 private:
  std::mt19937_64 rng_;
};

// Depths of the diver's hip and of the camera (below it, looking up at it
// as a robot following a diver does), kept inside the water.
struct Depths {
  double diver_z, camera_z;
};

Depths DrawDepths(const std::string& preset, double floor_depth, Rng& rng) {
  Depths d;
  if (preset == "pool") {
    d.diver_z = std::max(rng.Uniform(-1.2, -0.6), -floor_depth + 0.9);
  } else {
    d.diver_z = rng.Uniform(-3.0, -1.5);
  }
  d.camera_z = std::max(d.diver_z - rng.Uniform(0.3, 0.9), -floor_depth + 0.25);
  return d;
}

// Puts the scenario's camera at (cx, cy, cz), looking at (tx, ty, tz).
void AimCamera(sim::Scenario& s, double cx, double cy, double cz, double tx,
               double ty, double tz) {
  sim::CameraSpec* cam = s.mutable_camera();
  SetVec(cam->mutable_position(), cx, cy, cz);
  const double dx = tx - cx, dy = ty - cy, dz = tz - cz;
  cam->set_yaw_deg(static_cast<float>(std::atan2(-dx, dy) / kDeg));
  cam->set_pitch_deg(
      static_cast<float>(std::atan2(dz, std::hypot(dx, dy)) / kDeg));
  cam->set_horizontal_fov_deg(kFovDeg);
}

uint64_t SeedOf(sim::Split split, int group, int episode) {
  return sim::SeedsOf(split).first + 1000ull * static_cast<uint64_t>(group) +
         static_cast<uint64_t>(episode);
}

// One rendered sequence: frames, the diver label (nullopt: none in view)
// and the fins' box per frame.
struct Sequence {
  std::vector<cv::Mat> frames;
  std::vector<std::optional<cv::Rect>> labels;
  std::vector<cv::Rect> flippers;
  double fps = 10;
};

absl::StatusOr<Sequence> Render(const sim::Scenario& scenario) {
  auto sim = sim::Simulation::Create(scenario);
  if (!sim.ok()) return sim.status();
  sim::Renderer renderer(sim->intrinsics(), sim->environment());
  Sequence seq;
  seq.fps = sim->fps();
  for (int f = 0; f < sim->frames(); ++f) {
    sim::FrameTruth truth;
    seq.frames.push_back(renderer.Render(sim->At(f), f, &truth));
    std::optional<cv::Rect> label;
    cv::Rect fins;
    if (!truth.divers.empty() && truth.divers[0].box.area() > 0) {
      label = truth.divers[0].box;
      fins = truth.divers[0].flipper_box;
    }
    seq.labels.push_back(label);
    seq.flippers.push_back(fins);
  }
  return seq;
}

// Capture times in whole microseconds, as a camera driver stamps them.
absl::Time FrameTime(int frame, double fps) {
  return absl::FromUnixMicros(std::llround(frame * 1e6 / fps));
}

// The tracker's output for every frame of `frames` (fresh tracker).
std::vector<std::optional<perception::MdpmDetection>> Track(
    const std::vector<cv::Mat>& frames, double fps,
    const perception::MdpmParams& params) {
  perception::MdpmTracker tracker(params);
  std::vector<std::optional<perception::MdpmDetection>> out;
  out.reserve(frames.size());
  for (size_t f = 0; f < frames.size(); ++f) {
    out.push_back(
        tracker.Process(frames[f], FrameTime(static_cast<int>(f), fps)));
  }
  return out;
}

std::optional<cv::Rect> BoxOf(
    const std::optional<perception::MdpmDetection>& d) {
  if (!d) return std::nullopt;
  return d->box;
}

// "647 (91.7%)".
std::string CountPct(int64_t n, double pct) {
  return absl::StrFormat("%d (%.1f%%)", n, pct);
}

std::string Pad(const std::string& s, size_t width) {
  return s.size() >= width ? s + " " : s + std::string(width - s.size(), ' ');
}

constexpr size_t kRowHead = 24;
constexpr size_t kColumn = 17;

// The paper's layout: rows positive / missed / wrong, the four cases as
// columns, then mean IoU and the frame counts.
void PrintCaseTable(const std::array<DetectionCounts, 4>& c, std::FILE* out,
                    const std::string& indent = "") {
  std::string head1 = indent + Pad("", kRowHead);
  head1 += Pad("Closed water", 2 * kColumn) + "Open water";
  std::string head2 = indent + Pad("Cases", kRowHead);
  for (const MdpmCase& k : MdpmCases()) {
    std::string m = k.motion;
    m[0] = static_cast<char>(std::toupper(m[0]));
    head2 += Pad(m, kColumn);
  }
  std::fprintf(out, "%s\n%s\n", head1.c_str(), head2.c_str());
  auto row = [&](const char* name, auto cell) {
    std::string line = indent + Pad(name, kRowHead);
    for (const DetectionCounts& d : c) line += Pad(cell(d), kColumn);
    std::fprintf(out, "%s\n", line.c_str());
  };
  row("Positive detection", [](const DetectionCounts& d) {
    return CountPct(d.positive, d.positive_pct());
  });
  row("Missed detection", [](const DetectionCounts& d) {
    return CountPct(d.missed, d.missed_pct());
  });
  row("Wrong detection", [](const DetectionCounts& d) {
    return CountPct(d.wrong, d.wrong_pct());
  });
  row("Mean IoU (positive)", [](const DetectionCounts& d) {
    return absl::StrFormat("%.3f", d.mean_iou_positive());
  });
  row("Mean IoU (all)", [](const DetectionCounts& d) {
    return absl::StrFormat("%.3f", d.mean_iou_all());
  });
  row("Frames counted",
      [](const DetectionCounts& d) { return absl::StrCat(d.labelled()); });
}

// Rows "<group>: positive / missed / wrong" under the four case columns.
template <size_t N>
void PrintGroupedTable(const std::array<std::array<DetectionCounts, 4>, N>& t,
                       const std::array<const char*, N>& names,
                       std::FILE* out) {
  std::string head = Pad("", kRowHead);
  for (const MdpmCase& k : MdpmCases()) {
    head += Pad(absl::StrCat(k.preset, " ", k.motion), kColumn);
  }
  std::fprintf(out, "%s\n", head.c_str());
  for (size_t g = 0; g < N; ++g) {
    for (int what = 0; what < 3; ++what) {
      std::string line = Pad(absl::StrCat("  ", names[g], ": ",
                                          what == 0   ? "positive"
                                          : what == 1 ? "missed"
                                                      : "wrong"),
                             kRowHead);
      for (const DetectionCounts& d : t[g]) {
        line += Pad(what == 0   ? CountPct(d.positive, d.positive_pct())
                    : what == 1 ? CountPct(d.missed, d.missed_pct())
                                : CountPct(d.wrong, d.wrong_pct()),
                    kColumn);
      }
      std::fprintf(out, "%s\n", line.c_str());
    }
  }
}

void PrintTargets(const std::array<DetectionCounts, 4>& c,
                  const DetectionCounts& negatives, std::FILE* out) {
  std::string line = Pad("Target >=90% / <=2%", kRowHead);
  bool all = true;
  for (const DetectionCounts& d : c) {
    const bool met = d.positive_pct() >= 90.0 && d.wrong_pct() <= 2.0;
    all = all && met;
    line += Pad(met ? "met" : "NOT met", kColumn);
  }
  std::fprintf(out, "%s\n", line.c_str());
  const bool fa = negatives.false_alarm_pct() <= 2.0;
  std::fprintf(out,
               "Targets: >= 90 %% positive and <= 2 %% wrong in each case: "
               "%s; <= 2 %% false alarms on the negatives (%d of %d frames, "
               "%.1f %%): %s\n",
               all ? "met" : "NOT met",
               static_cast<int>(negatives.false_alarms),
               static_cast<int>(negatives.diver_free),
               negatives.false_alarm_pct(), fa ? "met" : "NOT met");
}

// Counts per case, per (case, fin colour) and per (case, fps).
struct PositiveTally {
  std::array<DetectionCounts, 4> by_case;
  std::array<std::array<DetectionCounts, 4>, 4> by_colour;  // [colour][case]
  std::array<std::array<DetectionCounts, 4>, 2> by_fps;     // [fps][case]
};

// One tracker configuration run on the negatives.
struct NegativeConfig {
  const FeatureRule* rule;
  std::string name;
  perception::MdpmParams params;
  std::vector<DetectionCounts> by_kind;
};

// The rule's name, after the preset's for a colour rule.
std::string RuleLabel(const FeatureRule& rule, const std::string& colour) {
  if (!rule.colour) return rule.name;
  return absl::StrCat(colour, ": ", rule.name);
}

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since)
      .count();
}

absl::Status WriteJpeg(const std::string& path, const cv::Mat& image) {
  if (!cv::imwrite(path, image, {cv::IMWRITE_JPEG_QUALITY, 88})) {
    return absl::UnavailableError(absl::StrCat("cannot write ", path));
  }
  return absl::OkStatus();
}

}  // namespace

const std::vector<FeatureRule>& CandidateRules() {
  // name, colour, range_low, range_high, min_share, relative,
  // min_departure, box_spread, threshold, window_px.
  static const std::vector<FeatureRule> rules = {
      {"intensity, R = 0-70 (paper)", false, 0, 70, 0.2f},
      {"colour, share >= 0.2 (before)", true, 0, 70, 0.2f},
      {"colour, share >= 0.2, spread 3", true, 0, 70, 0.2f, false, 3, 3},
      {"colour rel. 40, spread 3, d 400", true, 0, 70, 0.2f, true, 40, 3, 400},
      {"intensity rel. 3, no spread, d 100", false, 0, 70, 0.2f, true, 3, 0,
       100},
      {"intensity rel. 3, spread 3, d 60", false, 0, 70, 0.2f, true, 3, 3, 60},
      {"intensity rel. 3, spread 3, d 80", false, 0, 70, 0.2f, true, 3, 3, 80},
      {"intensity rel. 3, spread 3, d 90", false, 0, 70, 0.2f, true, 3, 3, 90},
      {"intensity rel. 3, spread 3, d 100", false, 0, 70, 0.2f, true, 3, 3,
       100},
      {"intensity rel. 3, spread 3, d 125", false, 0, 70, 0.2f, true, 3, 3,
       125},
      {"intensity rel. 3, spread 3, d 150", false, 0, 70, 0.2f, true, 3, 3,
       150},
      {"intensity rel. 5, spread 3, d 100", false, 0, 70, 0.2f, true, 5, 3,
       100},
      {"20 px, rel. 3, spread 4, d 100", false, 0, 70, 0.2f, true, 3, 4, 100,
       20},
      {"20 px, rel. 3, spread 4, d 125", false, 0, 70, 0.2f, true, 3, 4, 125,
       20},
      {"20 px, rel. 3, spread 4, d 150", false, 0, 70, 0.2f, true, 3, 4, 150,
       20},
      {"20 px, rel. 3, spread 4, d 200", false, 0, 70, 0.2f, true, 3, 4, 200,
       20},
      {"24 px, rel. 3, spread 4, d 100", false, 0, 70, 0.2f, true, 3, 4, 100,
       24},
      {"24 px, rel. 3, spread 4, d 125", false, 0, 70, 0.2f, true, 3, 4, 125,
       24},
      {"24 px, rel. 3, spread 4, d 150", false, 0, 70, 0.2f, true, 3, 4, 150,
       24},
  };
  return rules;
}

// By the rule docs/mdpm.md states: the highest mean positive on val among
// the candidates with at most 2 % false alarms there.
const FeatureRule& ChosenRule() { return CandidateRules()[8]; }

perception::MdpmParams ParamsFor(const FeatureRule& rule,
                                 const std::string& colour) {
  perception::MdpmParams p;
  p.range_low = rule.range_low;
  p.range_high = rule.range_high;
  p.min_share = rule.min_share;
  p.relative = rule.relative;
  p.min_departure = rule.min_departure;
  p.box_spread = rule.box_spread;
  p.threshold = rule.threshold;
  p.window_px = rule.window_px;
  if (rule.colour) {
    auto range = perception::FlipperColourPreset(colour);
    if (range.ok()) p.colour = *range;
  }
  return p;
}

const std::vector<MdpmCase>& MdpmCases() {
  static const std::vector<MdpmCase> cases = {
      {"pool", false, "Closed water", "straight-on"},
      {"pool", true, "Closed water", "sideways"},
      {"reef", false, "Open water", "straight-on"},
      {"reef", true, "Open water", "sideways"},
  };
  return cases;
}

const std::vector<const char*>& NegativeKinds() {
  static const std::vector<const char*> kinds = {
      "empty water", "robot and fish", "flickers 0.3-0.7 Hz",
      "flickers 2.6-4 Hz", "non-periodic blobs"};
  return kinds;
}

absl::StatusOr<sim::Scenario> SwimmerScenario(sim::Split split, int case_index,
                                              int episode, int frames) {
  if (case_index < 0 || case_index >= static_cast<int>(MdpmCases().size())) {
    return absl::InvalidArgumentError("no such case");
  }
  if (frames < 1 || episode < 0 || episode >= 1000) {
    return absl::InvalidArgumentError("frames >= 1 and episode 0-999");
  }
  const MdpmCase& c = MdpmCases()[case_index];
  const uint64_t seed = SeedOf(split, case_index, episode);
  Rng rng(seed);
  auto preset = sim::PresetFromName(c.preset);
  if (!preset.ok()) return preset.status();
  const sim::Environment env = sim::MakeEnvironment(*preset, seed);

  sim::Scenario s;
  s.set_name(absl::StrCat("mdpm-", c.preset,
                          c.sideways ? "-sideways" : "-straight", "-", seed));
  s.set_preset(c.preset);
  s.set_seed(seed);
  s.set_frames(frames);
  const double fps = (episode / 4) % 2 == 0 ? 10.0 : 15.0;
  s.set_fps(static_cast<float>(fps));
  const double duration = frames / fps;
  const Depths z = DrawDepths(c.preset, env.floor_depth_m, rng);

  sim::Swimmer* sw = s.add_swimmer();
  sw->set_fins(kFinColours[episode % 4]);
  sw->set_kick_hz(static_cast<float>(rng.Uniform(1.0, 2.0)));
  sw->set_path(sim::PATH_STRAIGHT);
  double heading, speed, x0, y0;
  double aim_x, aim_y;
  if (!c.sideways) {
    // Away from the camera: the hip from 2.5-3.5 m to at most 5 m.
    heading = rng.Uniform(-15, 15) * kDeg;
    const double d0 = rng.Uniform(2.5, 3.5);
    speed = std::min(rng.Uniform(0.2, 0.35), (5.0 - d0) / duration);
    x0 = rng.Uniform(-0.3, 0.3);
    y0 = d0;
    // Aim at the body's middle (0.35 m behind the hip) half way.
    const double along = 0.5 * speed * duration - 0.35;
    aim_x = x0 - std::sin(heading) * along;
    aim_y = y0 + std::cos(heading) * along;
  } else {
    // Across the view at 2.5-4 m: the body's middle passes the optical axis
    // half way, and travels no more than the view's width less 1.6 m.
    heading = ((rng.Uniform(0, 1) < 0.5) ? 90 : -90) * kDeg +
              rng.Uniform(-10, 10) * kDeg;
    const double d = rng.Uniform(2.5, 4.0);
    const double half_width = d * std::tan(0.5 * kFovDeg * kDeg);
    speed = std::clamp((2 * half_width - 1.6) / duration, 0.15, 0.45);
    const double fx = -std::sin(heading), fy = std::cos(heading);
    // Hip at mid-time: the body's middle at (0, d).
    const double mx = 0.35 * fx, my = d + 0.35 * fy;
    x0 = mx - 0.5 * speed * duration * fx;
    y0 = my - 0.5 * speed * duration * fy;
    aim_x = 0;
    aim_y = d;
  }
  sw->set_heading_deg(static_cast<float>(heading / kDeg));
  sw->set_speed_mps(static_cast<float>(speed));
  SetVec(sw->mutable_start(), x0, y0, z.diver_z);
  AimCamera(s, 0, 0, z.camera_z, aim_x, aim_y, z.diver_z);
  return s;
}

absl::StatusOr<sim::Scenario> NegativeScenario(sim::Split split, int kind,
                                               int episode, int frames) {
  if (kind < 0 || kind >= static_cast<int>(NegativeKinds().size())) {
    return absl::InvalidArgumentError("no such negative kind");
  }
  if (frames < 1 || episode < 0 || episode >= 1000) {
    return absl::InvalidArgumentError("frames >= 1 and episode 0-999");
  }
  const uint64_t seed = SeedOf(split, 4 + kind, episode);
  Rng rng(seed);
  const std::string preset = episode % 2 == 0 ? "pool" : "reef";
  auto p = sim::PresetFromName(preset);
  if (!p.ok()) return p.status();
  const sim::Environment env = sim::MakeEnvironment(*p, seed);
  sim::Scenario s;
  s.set_name(absl::StrCat("mdpm-negative-", kind, "-", seed));
  s.set_preset(preset);
  s.set_seed(seed);
  s.set_frames(frames);
  s.set_fps((episode / 2) % 2 == 0 ? 10.0f : 15.0f);
  // The same camera as for a diver: below a point 2.5-4 m ahead.
  const Depths z = DrawDepths(preset, env.floor_depth_m, rng);
  const double ahead = rng.Uniform(2.5, 4.0);
  AimCamera(s, 0, 0, z.camera_z, 0, ahead, z.diver_z);
  const double pitch = std::atan2(z.diver_z - z.camera_z, ahead);
  // A point in view at distance `d`, `u` and `v` in [-1, 1] across the
  // central 60 % of the width and height.
  auto in_view = [&](sim::Vec3* at, double d, double u, double v) {
    const double half_w = 0.6 * d * std::tan(0.5 * kFovDeg * kDeg);
    const double half_h = 0.75 * half_w;
    const double fy = std::cos(pitch), fz = std::sin(pitch);
    SetVec(at, u * half_w, d * fy - v * half_h * fz,
           z.camera_z + d * fz + v * half_h * fy);
  };
  switch (kind) {
    case 0:
      break;
    case 1: {
      sim::RobotSpec* r = s.add_robot();
      in_view(r->mutable_start(), rng.Uniform(2.0, 3.5), rng.Uniform(-0.6, 0.6),
              rng.Uniform(-0.5, 0.5));
      const double side = rng.Uniform(0, 1) < 0.5 ? 90 : -90;
      r->set_heading_deg(static_cast<float>(side + rng.Uniform(-30, 30)));
      r->set_speed_mps(static_cast<float>(rng.Uniform(0.1, 0.3)));
      s.set_fish(static_cast<int>(rng.Uniform(6, 13)));
      break;
    }
    case 2:
    case 3:
    case 4:
      for (int i = 0; i < 2; ++i) {
        sim::FlickerSpec* f = s.add_flicker();
        in_view(f->mutable_position(), rng.Uniform(2.0, 4.0),
                rng.Uniform(-1, 1), rng.Uniform(-1, 1));
        f->set_size_m(static_cast<float>(rng.Uniform(0.3, 0.6)));
        f->set_frequency_hz(
            kind == 2   ? static_cast<float>(rng.Uniform(0.3, 0.7))
            : kind == 3 ? static_cast<float>(rng.Uniform(2.6, 4.0))
                        : 0.0f);
      }
      break;
  }
  return s;
}

absl::Status RunSyntheticEval(const SyntheticEvalOptions& o, std::FILE* out) {
  const auto start = std::chrono::steady_clock::now();
  if (o.compare && o.split != sim::Split::kVal) {
    return absl::InvalidArgumentError(
        "--compare is for --split=val only: alternatives are never compared "
        "on the reserved test seeds");
  }
  const perception::MdpmParams defaults;
  const int bootstrap = defaults.slide_frames - 1;
  if (o.frames <= bootstrap) {
    return absl::InvalidArgumentError(
        absl::StrCat("--frames must exceed ", bootstrap));
  }
  if (o.episodes_per_case < 1 || o.episodes_per_case > 1000) {
    return absl::InvalidArgumentError("--episodes_per_case must be 1-1000");
  }
  if (!o.out_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(o.out_dir, ec);
    if (ec) {
      return absl::UnavailableError(
          absl::StrCat("cannot create ", o.out_dir, ": ", ec.message()));
    }
  }
  const char* split_name = o.split == sim::Split::kVal    ? "val"
                           : o.split == sim::Split::kTest ? "test"
                                                          : "train";
  const uint64_t first = sim::SeedsOf(o.split).first;

  std::vector<const FeatureRule*> rules;
  if (o.compare) {
    for (const FeatureRule& r : CandidateRules()) rules.push_back(&r);
  } else {
    rules.push_back(&ChosenRule());
  }
  const size_t chosen = [&] {
    for (size_t i = 0; i < rules.size(); ++i) {
      if (rules[i] == &ChosenRule()) return i;
    }
    return size_t{0};
  }();

  std::fprintf(out,
               "MDPM tracker on synthetic sequences, split %s (seeds %d + "
               "1000 * group + episode)\n",
               split_name, static_cast<int>(first));
  std::fprintf(out,
               "  %d episodes x %d frames per case and per negative kind; "
               "fins cycle black, blue, yellow, white; 10 fps (episodes 0-3 "
               "mod 8), 15 fps (4-7)\n",
               o.episodes_per_case, o.frames);
  std::fprintf(
      out,
      "  MDPM: T = %d, p = %d, %d px windows (at 640 px), epsilon %.2f, "
      "neighbourhood %d windows, band %.0f-%.0f Hz, delta = %.0f (chosen "
      "rule)\n",
      defaults.slide_frames, defaults.pool_size, defaults.window_px,
      defaults.epsilon, defaults.neighbourhood, defaults.band_low_hz,
      defaults.band_high_hz, ChosenRule().threshold);
  std::fprintf(out, "  Feature (chosen on val): %s%s\n", ChosenRule().name,
               ChosenRule().colour ? ", preset = the case's fin colour" : "");
  std::fprintf(out,
               "  Counted: every frame from the T-th (index %d) of each "
               "sequence on; the first %d frames are the bootstrap (no "
               "output possible). Positive: IoU >= %.1f with the whole-body "
               "diver box or the detection's centre inside it. Frame times: "
               "frame / fps in whole microseconds.\n\n",
               bootstrap, bootstrap, kMdpmMinIou);

  // Positives.
  std::vector<PositiveTally> tallies(rules.size());
  bool figure_done[4] = {false, false, false, false};
  for (int c = 0; c < 4; ++c) {
    for (int e = 0; e < o.episodes_per_case; ++e) {
      auto scenario = SwimmerScenario(o.split, c, e, o.frames);
      if (!scenario.ok()) return scenario.status();
      auto seq = Render(*scenario);
      if (!seq.ok()) return seq.status();
      const int colour = e % 4;
      const int fps_index = seq->fps > 12 ? 1 : 0;
      for (size_t r = 0; r < rules.size(); ++r) {
        const perception::MdpmParams params =
            ParamsFor(*rules[r], kFinColours[colour]);
        const auto detections = Track(seq->frames, seq->fps, params);
        const perception::MdpmDetection* best = nullptr;
        int best_frame = -1;
        for (int f = bootstrap; f < static_cast<int>(detections.size()); ++f) {
          DetectionCounts one;
          const Outcome outcome = one.Add(BoxOf(detections[f]), seq->labels[f]);
          tallies[r].by_case[c] += one;
          tallies[r].by_colour[colour][c] += one;
          tallies[r].by_fps[fps_index][c] += one;
          if (r == chosen && outcome == Outcome::kPositive &&
              f >= 2 * bootstrap &&
              (!best || detections[f]->score > best->score)) {
            best = &*detections[f];
            best_frame = f;
          }
        }
        if (r == chosen && best && !figure_done[c] && !o.out_dir.empty()) {
          figure_done[c] = true;
          const int t = params.slide_frames;
          std::vector<cv::Mat> slide(seq->frames.begin() + best_frame - t + 1,
                                     seq->frames.begin() + best_frame + 1);
          const MdpmCase& k = MdpmCases()[c];
          FigureInfo info;
          info.title =
              absl::StrFormat("%s %s, %s fins, %.0f fps, seed %d, frame %d",
                              k.water, k.motion, kFinColours[colour], seq->fps,
                              static_cast<int>(scenario->seed()), best_frame);
          info.feature = absl::StrCat(
              ChosenRule().colour
                  ? absl::StrCat(kFinColours[colour], " share x255")
                  : "mean intensity",
              ChosenRule().relative ? " less its running mean" : "");
          info.label = *seq->labels[best_frame];
          info.flippers = seq->flippers[best_frame];
          info.params = params;
          const cv::Mat fig = TrajectoryFigure(slide, *best, info);
          const std::string path =
              absl::StrCat(o.out_dir, "/mdpm-trajectory-", k.preset,
                           k.sideways ? "-sideways" : "-straight-on", ".jpg");
          if (absl::Status s = WriteJpeg(path, fig); !s.ok()) return s;
          std::fprintf(out, "  figure: %s\n", path.c_str());
        }
      }
    }
  }

  // Negatives: every colour preset (with each colour rule's range) and the
  // intensity feature.
  std::vector<NegativeConfig> negs;
  const size_t kinds = NegativeKinds().size();
  auto add_config = [&](const FeatureRule& rule) {
    if (!rule.colour) {
      negs.push_back({&rule, RuleLabel(rule, ""), ParamsFor(rule, ""),
                      std::vector<DetectionCounts>(kinds)});
      return;
    }
    for (const char* colour : kFinColours) {
      negs.push_back({&rule, RuleLabel(rule, colour), ParamsFor(rule, colour),
                      std::vector<DetectionCounts>(kinds)});
    }
  };
  if (o.compare) {
    for (const FeatureRule& r : CandidateRules()) add_config(r);
  } else {
    add_config(ChosenRule());
    if (ChosenRule().colour) add_config(CandidateRules()[0]);
  }
  for (size_t k = 0; k < kinds; ++k) {
    for (int e = 0; e < o.episodes_per_case; ++e) {
      auto scenario =
          NegativeScenario(o.split, static_cast<int>(k), e, o.frames);
      if (!scenario.ok()) return scenario.status();
      auto seq = Render(*scenario);
      if (!seq.ok()) return seq.status();
      for (NegativeConfig& n : negs) {
        const auto detections = Track(seq->frames, seq->fps, n.params);
        for (int f = bootstrap; f < static_cast<int>(detections.size()); ++f) {
          n.by_kind[k].Add(BoxOf(detections[f]), std::nullopt);
        }
      }
    }
  }

  struct Summary {
    double mean_positive = 0, mean_wrong = 0, min_positive = 100;
    DetectionCounts negatives;
  };
  std::vector<Summary> summaries(rules.size());
  for (size_t r = 0; r < rules.size(); ++r) {
    const PositiveTally& t = tallies[r];
    Summary& sum = summaries[r];
    DetectionCounts all;
    for (const DetectionCounts& d : t.by_case) {
      sum.mean_positive += d.positive_pct() / 4;
      sum.mean_wrong += d.wrong_pct() / 4;
      sum.min_positive = std::min(sum.min_positive, d.positive_pct());
      all += d;
    }
    // Negatives for this rule: the presets it uses, pooled.
    for (const NegativeConfig& n : negs) {
      if (n.rule != rules[r]) continue;
      for (const DetectionCounts& d : n.by_kind) sum.negatives += d;
    }
    std::fprintf(out, "== %s%s ==\n", rules[r]->name,
                 r == chosen ? "  [chosen on val]" : "");
    PrintCaseTable(t.by_case, out);
    PrintTargets(t.by_case, sum.negatives, out);
    std::fprintf(out,
                 "All four cases pooled: %d frames, positive %.1f %%, missed "
                 "%.1f %%, wrong %.1f %%, mean IoU %.3f (positive) / %.3f "
                 "(all)\n",
                 static_cast<int>(all.labelled()), all.positive_pct(),
                 all.missed_pct(), all.wrong_pct(), all.mean_iou_positive(),
                 all.mean_iou_all());
    std::fprintf(out, "\n  Per fin colour (%s):\n",
                 rules[r]->colour ? "each with its own preset" : "intensity");
    PrintGroupedTable(t.by_colour, {"black", "blue", "yellow", "white"}, out);
    std::fprintf(out, "\n  Per frame rate:\n");
    PrintGroupedTable(t.by_fps, {"10 fps", "15 fps"}, out);
    std::fprintf(out, "\n");
  }
  if (o.compare) {
    std::fprintf(out,
                 "== Candidates on val (the rule: the highest mean positive "
                 "%% among those with at most 2 %% false alarms, the issue's "
                 "target) ==\n");
    std::fprintf(out, "%s%s%s%s%s\n", Pad("Rule", 36).c_str(),
                 Pad("mean positive", 15).c_str(),
                 Pad("min positive", 14).c_str(), Pad("mean wrong", 12).c_str(),
                 "false alarms");
    for (size_t r = 0; r < rules.size(); ++r) {
      const Summary& sum = summaries[r];
      std::fprintf(
          out, "%s%s%s%s%.1f %%%s\n", Pad(rules[r]->name, 36).c_str(),
          Pad(absl::StrFormat("%.1f %%", sum.mean_positive), 15).c_str(),
          Pad(absl::StrFormat("%.1f %%", sum.min_positive), 14).c_str(),
          Pad(absl::StrFormat("%.1f %%", sum.mean_wrong), 12).c_str(),
          sum.negatives.false_alarm_pct(), r == chosen ? "   <- chosen" : "");
    }
    std::fprintf(out, "\n");
  }

  std::fprintf(out,
               "== Negatives (no diver): false alarms / frames counted ==\n");
  std::string head = Pad("Tracker", kRowHead);
  for (const char* k : NegativeKinds()) head += Pad(k, 22);
  head += "all";
  std::fprintf(out, "%s\n", head.c_str());
  for (const NegativeConfig& n : negs) {
    std::string line = Pad(n.name, kRowHead);
    DetectionCounts all;
    for (const DetectionCounts& d : n.by_kind) {
      line += Pad(absl::StrFormat("%d/%d (%.1f%%)", d.false_alarms,
                                  d.diver_free, d.false_alarm_pct()),
                  22);
      all += d;
    }
    line += absl::StrFormat("%d/%d (%.1f%%)", all.false_alarms, all.diver_free,
                            all.false_alarm_pct());
    std::fprintf(out, "%s\n", line.c_str());
  }
  std::fprintf(out, "\nTook %.1f s.\n", Seconds(start));
  return absl::OkStatus();
}

absl::StatusOr<std::vector<KeyBox>> ParseKeyBoxes(const std::string& text) {
  std::vector<KeyBox> keys;
  int line_no = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_no;
    line = absl::StripAsciiWhitespace(line);
    if (line.empty() || line[0] == '#' || absl::StartsWith(line, "frame")) {
      continue;
    }
    std::vector<absl::string_view> f = absl::StrSplit(line, ',');
    KeyBox k;
    if (f.size() != 5 || !absl::SimpleAtoi(f[0], &k.frame) ||
        !absl::SimpleAtod(f[1], &k.x0) || !absl::SimpleAtod(f[2], &k.y0) ||
        !absl::SimpleAtod(f[3], &k.x1) || !absl::SimpleAtod(f[4], &k.y1) ||
        !(k.x1 > k.x0) || !(k.y1 > k.y0)) {
      return absl::InvalidArgumentError(
          absl::StrCat("labels.csv:", line_no, ": want frame,x0,y0,x1,y1"));
    }
    keys.push_back(k);
  }
  std::sort(keys.begin(), keys.end(),
            [](const KeyBox& a, const KeyBox& b) { return a.frame < b.frame; });
  return keys;
}

std::optional<cv::Rect> InterpolateBox(const std::vector<KeyBox>& keys,
                                       int frame) {
  for (size_t i = 0; i < keys.size(); ++i) {
    const KeyBox& b = keys[i];
    if (b.frame == frame) {
      return cv::Rect(cv::Point(static_cast<int>(std::lround(b.x0)),
                                static_cast<int>(std::lround(b.y0))),
                      cv::Point(static_cast<int>(std::lround(b.x1)),
                                static_cast<int>(std::lround(b.y1))));
    }
    if (i + 1 < keys.size() && b.frame < frame && frame < keys[i + 1].frame) {
      const KeyBox& n = keys[i + 1];
      const double a =
          static_cast<double>(frame - b.frame) / (n.frame - b.frame);
      auto lerp = [a](double u, double v) {
        return static_cast<int>(std::lround(u + a * (v - u)));
      };
      return cv::Rect(cv::Point(lerp(b.x0, n.x0), lerp(b.y0, n.y0)),
                      cv::Point(lerp(b.x1, n.x1), lerp(b.y1, n.y1)));
    }
  }
  return std::nullopt;
}

absl::Status RunRealEval(const std::string& dir, std::FILE* out) {
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) {
    std::fprintf(out, "skipped: no real data at %s\n", dir.c_str());
    return absl::OkStatus();
  }
  std::ifstream labels_file(dir + "/labels.csv");
  if (!labels_file) {
    std::fprintf(out, "skipped: no labels.csv in %s\n", dir.c_str());
    return absl::OkStatus();
  }
  std::ostringstream text;
  text << labels_file.rdbuf();
  auto keys = ParseKeyBoxes(text.str());
  if (!keys.ok()) return keys.status();
  std::vector<std::pair<int, std::string>> files;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    if (entry.path().extension() != ".jpg") continue;
    int number;
    if (absl::SimpleAtoi(entry.path().stem().string(), &number)) {
      files.emplace_back(number, entry.path().string());
    }
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) {
    std::fprintf(out, "skipped: no NNNN.jpg frames in %s\n", dir.c_str());
    return absl::OkStatus();
  }
  std::vector<cv::Mat> frames;
  std::vector<std::optional<cv::Rect>> labels;
  for (const auto& [number, path] : files) {
    cv::Mat image = cv::imread(path, cv::IMREAD_COLOR);
    if (image.empty()) {
      return absl::DataLossError(absl::StrCat("cannot decode ", path));
    }
    frames.push_back(image);
    labels.push_back(InterpolateBox(*keys, number));
  }
  const perception::MdpmParams defaults;
  const int bootstrap = defaults.slide_frames - 1;
  int counted = 0;
  for (int f = bootstrap; f < static_cast<int>(labels.size()); ++f) {
    counted += labels[f].has_value();
  }
  std::string band;
  for (int k :
       perception::BandBins(defaults.slide_frames, kRealFps,
                            defaults.band_low_hz, defaults.band_high_hz)) {
    absl::StrAppend(
        &band, band.empty() ? "" : ", ",
        absl::StrFormat("%.2f Hz", k * kRealFps / defaults.slide_frames));
  }
  std::fprintf(out,
               "MDPM tracker on real frames: %s\n"
               "  %zu frames (%d-%d), %dx%d, ordered by number; ASSUMED %.0f "
               "fps (the recording's rate is not known). With T = %d the "
               "slide spans %.2f s and the 1-2 Hz band holds the DFT bins at "
               "%s.\n"
               "  Labels: key-frame boxes of labels.csv, linearly "
               "interpolated; %d labelled frames counted, from the T-th "
               "frame on (the first %d are the bootstrap).\n"
               "  Rule: IoU >= %.1f with the whole-body box or the "
               "detection's centre inside it.\n"
               "  The configuration chosen on val: %s%s. The other rows are "
               "for reference, not a choice made on real data.\n\n",
               dir.c_str(), files.size(), files.front().first,
               files.back().first, frames[0].cols, frames[0].rows, kRealFps,
               defaults.slide_frames, (defaults.slide_frames - 1) / kRealFps,
               band.c_str(), counted, bootstrap, kMdpmMinIou, ChosenRule().name,
               ChosenRule().colour ? " (these fins are labelled black/blue, "
                                     "so both of those presets are it)"
                                   : "");
  struct Row {
    std::string name;
    perception::MdpmParams params;
    bool chosen;
  };
  std::vector<Row> rows;
  // A colour rule's val choice is the fins' own preset; these fins are
  // labelled black/blue, so both presets are it.
  auto add_rows = [&](const FeatureRule& rule, bool chosen) {
    if (!rule.colour) {
      rows.push_back({RuleLabel(rule, ""), ParamsFor(rule, ""), chosen});
      return;
    }
    for (const std::string colour : kFinColours) {
      rows.push_back({RuleLabel(rule, colour), ParamsFor(rule, colour),
                      chosen && (colour == "black" || colour == "blue")});
    }
  };
  add_rows(ChosenRule(), true);
  for (const FeatureRule* reference :
       {&CandidateRules()[1], &CandidateRules()[0]}) {
    if (reference != &ChosenRule()) add_rows(*reference, false);
  }
  std::fprintf(out, "%s%s%s%s%s%s\n", Pad("Tracker", kRowHead).c_str(),
               Pad("Positive", kColumn).c_str(), Pad("Missed", kColumn).c_str(),
               Pad("Wrong", kColumn).c_str(), Pad("IoU (pos.)", 12).c_str(),
               "IoU (all)");
  for (const Row& row : rows) {
    const auto detections = Track(frames, kRealFps, row.params);
    DetectionCounts d;
    for (int f = bootstrap; f < static_cast<int>(detections.size()); ++f) {
      if (labels[f]) d.Add(BoxOf(detections[f]), labels[f]);
    }
    std::fprintf(
        out, "%s%s%s%s%s%.3f%s\n", Pad(row.name, kRowHead).c_str(),
        Pad(CountPct(d.positive, d.positive_pct()), kColumn).c_str(),
        Pad(CountPct(d.missed, d.missed_pct()), kColumn).c_str(),
        Pad(CountPct(d.wrong, d.wrong_pct()), kColumn).c_str(),
        Pad(absl::StrFormat("%.3f", d.mean_iou_positive()), 12).c_str(),
        d.mean_iou_all(),
        row.chosen ? "   <- the configuration chosen on val" : "");
  }
  return absl::OkStatus();
}

}  // namespace diverlink::eval
