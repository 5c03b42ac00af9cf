// SPDX-License-Identifier: Apache-2.0
//
// diverlink-synth: renders synthetic underwater video with ground truth.
//
//   diverlink-synth render --scenario=FILE --out=DIR [--seed=N] [--frames=N]
//                   [--video=FILE.avi]
//   diverlink-synth dataset --kind=swimmer|signer|empty --split=train|val|test
//                   --episodes=N --frames=N --out=DIR [--first_episode=K]
//   diverlink-synth contact-sheet --kind=swimmer|signer|empty --split=train
//                   --out=FILE.png [--episodes=12]
//   diverlink-synth realism [--real_dir=../shared/data/real] [--episodes=20]
//   diverlink-synth contour-bank --out=FILE.yml
//   diverlink-synth marker-deck --out=FILE.png [--deck=FILE] [--marker_px=N]
//
// Frames are written as DIR/NNNNNN.jpg (or .png with --png) with one line of
// ground truth per frame in DIR/truth.jsonl (schema: docs/sim.md).

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "google/protobuf/text_format.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"
#include "opencv2/videoio.hpp"
#include "perception/hand_regions.h"
#include "perception/markers.h"
#include "sim/dataset.h"
#include "sim/hand.h"
#include "sim/renderer.h"
#include "sim/simulation.h"
#include "sim/truth_json.h"

ABSL_FLAG(std::string, scenario, "",
          "render: scenario file (schema sim/scenario.proto).");
ABSL_FLAG(std::string, out, "",
          "Output folder (render, dataset) or PNG (contact-sheet).");
ABSL_FLAG(int64_t, seed, -1, "render: replace the scenario's seed.");
ABSL_FLAG(int, frames, 0,
          "Frames per episode (render: replace the scenario's).");
ABSL_FLAG(std::string, kind, "swimmer",
          "dataset, contact-sheet: swimmer, signer or empty.");
ABSL_FLAG(std::string, split, "train",
          "dataset, contact-sheet: train, val or test.");
ABSL_FLAG(int, episodes, 12, "dataset, contact-sheet: number of episodes.");
ABSL_FLAG(int, first_episode, 0,
          "dataset: index of the first episode in the split.");
ABSL_FLAG(int, width, 640, "dataset, contact-sheet: image width.");
ABSL_FLAG(int, height, 480, "dataset, contact-sheet: image height.");
ABSL_FLAG(bool, png, false, "Write PNG frames instead of JPEG.");
ABSL_FLAG(
    std::string, video, "",
    "render: also write the frames as a video (MJPEG in .avi) to this file.");
ABSL_FLAG(std::string, deck, "",
          "marker-deck: the deck file (perception/marker_deck.proto); empty: "
          "the built-in deck.");
ABSL_FLAG(int, marker_px, 300,
          "marker-deck: each marker's side on the sheet, pixels; print the "
          "sheet so that a marker measures the deck's marker_size_m.");
ABSL_FLAG(std::string, real_dir, "../shared/data/real",
          "realism: the folder of real frames to compare against (read only).");

namespace diverlink::sim {
namespace {

int Fail(const absl::Status& status) {
  std::fprintf(stderr, "diverlink-synth: %s\n",
               std::string(status.message()).c_str());
  return 1;
}

// Renders every frame of `scenario` into `dir` with truth.jsonl.
absl::Status RenderEpisode(const Scenario& scenario, const std::string& dir) {
  auto sim = Simulation::Create(scenario);
  if (!sim.ok()) return sim.status();
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec)
    return absl::UnavailableError(
        absl::StrCat("cannot create ", dir, ": ", ec.message()));
  std::ofstream truth_file(dir + "/truth.jsonl");
  std::string text;
  google::protobuf::TextFormat::PrintToString(sim->scenario(), &text);
  std::ofstream(dir + "/scenario.textproto") << text;
  Renderer renderer(sim->intrinsics(), sim->environment());
  const char* ext = absl::GetFlag(FLAGS_png) ? "png" : "jpg";
  cv::VideoWriter video;
  if (const std::string path = absl::GetFlag(FLAGS_video); !path.empty()) {
    video.open(path, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), sim->fps(),
               cv::Size(sim->intrinsics().width, sim->intrinsics().height));
    if (!video.isOpened())
      return absl::UnavailableError(absl::StrCat("cannot write video ", path));
  }
  for (int f = 0; f < sim->frames(); ++f) {
    const WorldState world = sim->At(f);
    FrameTruth truth;
    const cv::Mat image = renderer.Render(world, f, &truth);
    const std::string name = absl::StrFormat("%06d.%s", f, ext);
    if (!cv::imwrite(dir + "/" + name, image)) {
      return absl::UnavailableError(
          absl::StrCat("cannot write ", dir, "/", name));
    }
    truth_file << TruthJsonLine(f, world.time_s, name, truth) << "\n";
    if (video.isOpened()) video.write(image);
  }
  if (!truth_file)
    return absl::UnavailableError(
        absl::StrCat("cannot write ", dir, "/truth.jsonl"));
  return absl::OkStatus();
}

int Render() {
  if (absl::GetFlag(FLAGS_scenario).empty() ||
      absl::GetFlag(FLAGS_out).empty()) {
    return Fail(
        absl::InvalidArgumentError("render needs --scenario and --out"));
  }
  auto scenario = Simulation::LoadScenario(absl::GetFlag(FLAGS_scenario));
  if (!scenario.ok()) return Fail(scenario.status());
  if (absl::GetFlag(FLAGS_seed) >= 0) {
    scenario->set_seed(static_cast<uint64_t>(absl::GetFlag(FLAGS_seed)));
  }
  if (absl::GetFlag(FLAGS_frames) > 0)
    scenario->set_frames(absl::GetFlag(FLAGS_frames));
  if (absl::Status s = RenderEpisode(*scenario, absl::GetFlag(FLAGS_out));
      !s.ok())
    return Fail(s);
  std::printf("wrote %s\n", absl::GetFlag(FLAGS_out).c_str());
  return 0;
}

int Dataset() {
  auto kind = EpisodeKindFromName(absl::GetFlag(FLAGS_kind));
  if (!kind.ok()) return Fail(kind.status());
  auto split = SplitFromName(absl::GetFlag(FLAGS_split));
  if (!split.ok()) return Fail(split.status());
  if (absl::GetFlag(FLAGS_out).empty())
    return Fail(absl::InvalidArgumentError("dataset needs --out"));
  const int frames =
      absl::GetFlag(FLAGS_frames) > 0 ? absl::GetFlag(FLAGS_frames) : 60;
  for (int e = 0; e < absl::GetFlag(FLAGS_episodes); ++e) {
    const uint64_t index =
        static_cast<uint64_t>(absl::GetFlag(FLAGS_first_episode) + e);
    auto scenario = EpisodeScenario(*kind, *split, index, frames,
                                    absl::GetFlag(FLAGS_width),
                                    absl::GetFlag(FLAGS_height));
    if (!scenario.ok()) return Fail(scenario.status());
    const std::string dir =
        absl::StrCat(absl::GetFlag(FLAGS_out), "/", absl::GetFlag(FLAGS_split),
                     "/", absl::GetFlag(FLAGS_kind), "-", scenario->seed());
    if (absl::Status s = RenderEpisode(*scenario, dir); !s.ok()) return Fail(s);
    std::printf("%s\n", dir.c_str());
  }
  return 0;
}

void DrawBox(cv::Mat& image, const cv::Rect& box, const cv::Scalar& colour,
             const std::string& label) {
  if (box.area() == 0) return;
  cv::rectangle(image, box, colour, 2);
  if (!label.empty()) {
    cv::putText(image, label, box.tl() + cv::Point(2, 14),
                cv::FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv::LINE_AA);
  }
}

int ContactSheet() {
  auto kind = EpisodeKindFromName(absl::GetFlag(FLAGS_kind));
  if (!kind.ok()) return Fail(kind.status());
  auto split = SplitFromName(absl::GetFlag(FLAGS_split));
  if (!split.ok()) return Fail(split.status());
  if (absl::GetFlag(FLAGS_out).empty()) {
    return Fail(absl::InvalidArgumentError("contact-sheet needs --out"));
  }
  const int n = std::max(1, absl::GetFlag(FLAGS_episodes));
  const int columns = std::min(n, 4);
  const int rows = (n + columns - 1) / columns;
  const int w = absl::GetFlag(FLAGS_width) / 2,
            h = absl::GetFlag(FLAGS_height) / 2;
  cv::Mat sheet(rows * h, columns * w, CV_8UC3, cv::Scalar(30, 30, 30));
  for (int e = 0; e < n; ++e) {
    auto scenario = EpisodeScenario(*kind, *split, static_cast<uint64_t>(e), 60,
                                    absl::GetFlag(FLAGS_width),
                                    absl::GetFlag(FLAGS_height));
    if (!scenario.ok()) return Fail(scenario.status());
    auto sim = Simulation::Create(*scenario);
    if (!sim.ok()) return Fail(sim.status());
    Renderer renderer(sim->intrinsics(), sim->environment());
    // A frame in the middle of a held token for signers, any for swimmers.
    int frame = 25;
    if (!sim->scripts().empty() && !sim->scripts()[0].empty()) {
      const ScriptedToken& t =
          sim->scripts()[0][std::min<size_t>(1, sim->scripts()[0].size() - 1)];
      frame = (t.first_frame + t.last_frame) / 2;
    }
    FrameTruth truth;
    cv::Mat image = renderer.Render(sim->At(frame), frame, &truth);
    for (const DiverTruth& d : truth.divers) {
      DrawBox(image, d.box, cv::Scalar(0, 255, 0), "diver");
      DrawBox(image, d.flipper_box, cv::Scalar(0, 200, 255), "");
    }
    for (const HandTruth& hand : truth.hands) {
      DrawBox(image, hand.box, cv::Scalar(255, 0, 255),
              absl::StrCat(hand.right_hand ? "R:" : "L:",
                           fsm::GestureName(hand.gesture)));
    }
    for (const ObjectTruth& r : truth.robots)
      DrawBox(image, r.box, cv::Scalar(0, 0, 255), "robot");
    cv::putText(image, absl::StrCat(scenario->preset(), " ", scenario->seed()),
                cv::Point(8, 22), cv::FONT_HERSHEY_SIMPLEX, 0.6,
                cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
    cv::Mat cell;
    cv::resize(image, cell, cv::Size(w, h), 0, 0, cv::INTER_AREA);
    cell.copyTo(sheet(cv::Rect((e % columns) * w, (e / columns) * h, w, h)));
  }
  if (!cv::imwrite(absl::GetFlag(FLAGS_out), sheet)) {
    return Fail(absl::UnavailableError(
        absl::StrCat("cannot write ", absl::GetFlag(FLAGS_out))));
  }
  std::printf("wrote %s\n", absl::GetFlag(FLAGS_out).c_str());
  return 0;
}

// Colour statistics of a set of frames: per HSV channel mean and standard
// deviation over all pixels (OpenCV 8-bit HSV: hue 0-180), and BGR means.
struct ColourStats {
  cv::Scalar hsv_mean, hsv_std, bgr_mean;
  int frames = 0;
};

ColourStats Measure(const std::vector<cv::Mat>& frames) {
  ColourStats out;
  cv::Scalar sum, sum_sq, bgr;
  double pixels = 0;
  for (const cv::Mat& f : frames) {
    cv::Mat hsv;
    cv::cvtColor(f, hsv, cv::COLOR_BGR2HSV);
    cv::Mat hsv_f;
    hsv.convertTo(hsv_f, CV_64FC3);
    const double n = static_cast<double>(f.total());
    sum += cv::sum(hsv_f);
    sum_sq += cv::sum(hsv_f.mul(hsv_f));
    bgr += cv::mean(f) * n;
    pixels += n;
  }
  out.frames = static_cast<int>(frames.size());
  if (pixels == 0) return out;
  for (int c = 0; c < 3; ++c) {
    out.hsv_mean[c] = sum[c] / pixels;
    out.hsv_std[c] = std::sqrt(
        std::max(0.0, sum_sq[c] / pixels - out.hsv_mean[c] * out.hsv_mean[c]));
    out.bgr_mean[c] = bgr[c] / pixels;
  }
  return out;
}

std::string Row(const std::string& name, const ColourStats& s) {
  return absl::StrFormat(
      "| %s | %d | %.1f ± %.1f | %.1f ± %.1f | %.1f ± %.1f | %.0f, %.0f, %.0f "
      "|",
      name, s.frames, s.hsv_mean[0], s.hsv_std[0], s.hsv_mean[1], s.hsv_std[1],
      s.hsv_mean[2], s.hsv_std[2], s.bgr_mean[0], s.bgr_mean[1], s.bgr_mean[2]);
}

// Compares rendered frames of each preset (validation seeds: never the
// reserved test range) with the real frames, and prints a markdown table.
int Realism() {
  std::printf(
      "| frames | n | hue | saturation | value | mean B, G, R "
      "|\n|---|---|---|---|---|---|\n");
  const std::string real = absl::GetFlag(FLAGS_real_dir);
  for (const char* folder : {"pool-diver", "stills", "hover"}) {
    std::vector<cv::Mat> frames;
    std::error_code ec;
    for (const auto& entry :
         std::filesystem::directory_iterator(real + "/" + folder, ec)) {
      if (entry.path().extension() != ".jpg") continue;
      cv::Mat image = cv::imread(entry.path().string());
      if (!image.empty()) frames.push_back(image);
    }
    if (frames.empty()) {
      std::printf("| real %s | skipped: no frames under %s |  |  |  |  |\n",
                  folder, real.c_str());
      continue;
    }
    std::printf("%s\n",
                Row(absl::StrCat("real ", folder), Measure(frames)).c_str());
  }
  for (const char* preset : {"pool", "reef", "murky"}) {
    std::vector<cv::Mat> frames;
    for (int e = 0;
         static_cast<int>(frames.size()) < absl::GetFlag(FLAGS_episodes); ++e) {
      auto scenario = EpisodeScenario(
          EpisodeKind::kSwimmer, Split::kVal, static_cast<uint64_t>(e), 30,
          absl::GetFlag(FLAGS_width), absl::GetFlag(FLAGS_height));
      if (!scenario.ok()) return Fail(scenario.status());
      if (scenario->preset() != preset) continue;
      auto sim = Simulation::Create(*scenario);
      if (!sim.ok()) return Fail(sim.status());
      Renderer renderer(sim->intrinsics(), sim->environment());
      frames.push_back(renderer.Render(sim->At(15), 15, nullptr));
    }
    std::printf("%s\n",
                Row(absl::StrCat("sim ", preset), Measure(frames)).c_str());
  }
  return 0;
}

// The reference hand outlines of the gesture pipeline's region selector
// (perception/hand_regions.h): every gesture, each hand, palm to the camera,
// upright and turned 0.5 rad about its long axis.
int ContourBankFile() {
  const std::string out = absl::GetFlag(FLAGS_out);
  if (out.empty()) {
    return Fail(absl::InvalidArgumentError("contour-bank needs --out"));
  }
  std::vector<std::pair<fsm::Gesture, std::vector<cv::Point2f>>> outlines;
  for (int g = 0; g < fsm::kGestureCount; ++g) {
    for (bool right_hand : {false, true}) {
      for (float yaw : {0.0f, 0.5f}) {
        HandPose pose;
        pose.wrist = cv::Point2f(200, 300);
        pose.palm_width = 80;
        pose.yaw = right_hand ? -yaw : yaw;
        pose.right_hand = right_hand;
        auto polygons = HandOutline(static_cast<fsm::Gesture>(g), pose);
        if (polygons.empty()) continue;
        // Half-pixel simplification keeps the shape and a small file.
        std::vector<cv::Point2f> outline;
        cv::approxPolyDP(polygons.front(), outline, 0.5, true);
        outlines.emplace_back(static_cast<fsm::Gesture>(g), std::move(outline));
      }
    }
  }
  auto bank = perception::ContourBank::Create(std::move(outlines));
  if (!bank.ok()) return Fail(bank.status());
  std::ofstream file(out);
  file << "# SPDX-License-Identifier: Apache-2.0\n"
          "# Reference hand outlines (pixels), written by `diverlink-synth "
          "contour-bank`.\n"
       << (*bank)->ToYaml();
  if (!file) {
    return Fail(absl::UnavailableError(absl::StrCat("cannot write ", out)));
  }
  std::printf("%d outlines -> %s\n", (*bank)->size(), out.c_str());
  return 0;
}

// The printable sheet of a marker card deck (docs/markers.md).
int MarkerDeckSheet() {
  const std::string out = absl::GetFlag(FLAGS_out);
  if (out.empty()) {
    return Fail(absl::InvalidArgumentError("marker-deck needs --out"));
  }
  const int marker_px = absl::GetFlag(FLAGS_marker_px);
  if (marker_px < 40) {
    return Fail(absl::InvalidArgumentError(
        "--marker_px: at least 40, or the cards cannot be read back"));
  }
  const std::string path = absl::GetFlag(FLAGS_deck);
  auto deck = path.empty() ? perception::MarkerCardDeck::Builtin()
                           : perception::MarkerCardDeck::LoadFile(path);
  if (!deck.ok()) return Fail(deck.status());
  const cv::Mat sheet = perception::RenderDeckSheet(**deck, marker_px);
  if (!cv::imwrite(out, sheet)) {
    return Fail(absl::UnavailableError(absl::StrCat("cannot write ", out)));
  }
  std::printf("%d cards (%s) -> %s\n", (*deck)->proto().card_size(),
              (*deck)->proto().dictionary().c_str(), out.c_str());
  return 0;
}

}  // namespace
}  // namespace diverlink::sim

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "diverlink-synth "
      "render|dataset|contact-sheet|realism|contour-bank|marker-deck "
      "[flags]: synthetic underwater video with ground truth, and the "
      "printable marker card deck.");
  std::vector<char*> args = absl::ParseCommandLine(argc, argv);
  const std::string command = args.size() > 1 ? args[1] : "";
  if (command == "render") return diverlink::sim::Render();
  if (command == "dataset") return diverlink::sim::Dataset();
  if (command == "contact-sheet") return diverlink::sim::ContactSheet();
  if (command == "realism") return diverlink::sim::Realism();
  if (command == "contour-bank") return diverlink::sim::ContourBankFile();
  if (command == "marker-deck") return diverlink::sim::MarkerDeckSheet();
  std::fprintf(stderr,
               "diverlink-synth: give a command: render, dataset, "
               "contact-sheet, realism, contour-bank or marker-deck "
               "(--help)\n");
  return 2;
}
