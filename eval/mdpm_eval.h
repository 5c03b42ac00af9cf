// SPDX-License-Identifier: Apache-2.0
//
// Accuracy of the MDPM diver tracker (perception/mdpm.h) in the paper's
// cases: synthetic sequences built with sim::Scenario (closed water = the
// pool preset, open water = the reef preset; a diver swimming straight away
// from the camera or sideways across its view; fins black, blue, yellow,
// white; 10 and 15 fps), diver-free negatives (empty water, a robot and
// fish, flickers outside 1-2 Hz, non-periodic blobs), and the real
// pool-diver frames of ../shared/data/real. Counting: eval/mdpm_metrics.h.
//
// The functions print their tables to a FILE; they hold no state and may
// run on any thread (each one renders with its own sim::Renderer).

#ifndef DIVERLINK_EVAL_MDPM_EVAL_H_
#define DIVERLINK_EVAL_MDPM_EVAL_H_

#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "perception/mdpm.h"
#include "sim/dataset.h"
#include "sim/scenario.pb.h"

namespace diverlink::eval {

// How window values and the evidence are set up: the mean intensity or the
// share of a window's pixels inside the case's flipper colour preset; in
// range when the intensity lies in [range_low, range_high] or the share is
// at least min_share, or, with `relative`, when the value departs from the
// window's running mean by min_departure; with the box spread, delta and
// window size (MdpmParams has each field's meaning).
struct FeatureRule {
  const char* name;
  bool colour;          // true: the fin colour's preset; false: intensity.
  float range_low = 0;  // Intensity only.
  float range_high = 70;
  float min_share = 0.2f;  // Colour only.
  bool relative = false;
  float min_departure = 3;
  int box_spread = 0;
  float threshold = 75;
  int window_px = 30;  // MdpmParams::window_px, at 640 px.
};

// The rules compared on val (--compare) and the one chosen there, which
// every other report uses (docs/mdpm.md says why).
const std::vector<FeatureRule>& CandidateRules();
const FeatureRule& ChosenRule();

// MdpmParams at their defaults (T = 15, p = 10) with `rule`'s window size,
// evidence, box spread and delta and, for a colour rule, the
// preset `colour` (one of "black", "blue", "yellow", "white"; ignored for
// intensity).
perception::MdpmParams ParamsFor(const FeatureRule& rule,
                                 const std::string& colour);

// The four cases in the paper's column order.
struct MdpmCase {
  const char* preset;  // "pool" (closed water) or "reef" (open water).
  bool sideways;       // Heading ~ +-90 deg; else ~0 (away from the camera).
  const char* water;   // "Closed water" / "Open water".
  const char* motion;  // "straight-on" / "sideways".
};
const std::vector<MdpmCase>& MdpmCases();

inline constexpr const char* kFinColours[] = {"black", "blue", "yellow",
                                              "white"};

// Episode `episode` of case `case_index` in `split`: its seed is the
// split's first seed + 1000 * case_index + episode; fins cycle through
// kFinColours with the episode, the frame rate is 10 fps for episodes 0-3,
// 15 for 4-7, and so on. INVALID_ARGUMENT for a bad case or frame count.
absl::StatusOr<sim::Scenario> SwimmerScenario(sim::Split split, int case_index,
                                              int episode, int frames);

// The negative kinds, and episode `episode` of kind `kind` (seed: first +
// 1000 * (4 + kind) + episode; pool for even episodes, reef for odd; 10 fps
// for episodes 0-1 mod 4, 15 for 2-3).
const std::vector<const char*>& NegativeKinds();
absl::StatusOr<sim::Scenario> NegativeScenario(sim::Split split, int kind,
                                               int episode, int frames);

struct SyntheticEvalOptions {
  sim::Split split = sim::Split::kVal;
  int episodes_per_case = 8;  // Per case and per negative kind.
  int frames = 90;            // Per episode.
  std::string out_dir;        // Figures go here; empty: none.
  // Also print every candidate rule (val only: alternatives are never
  // compared on the reserved test seeds).
  bool compare = false;
};

// Renders, runs and prints. INVALID_ARGUMENT for bad options (compare on a
// split other than val, too few frames), other errors from the sim or from
// writing the figures.
absl::Status RunSyntheticEval(const SyntheticEvalOptions& options,
                              std::FILE* out);

// Runs the tracker on the real frames in `dir` (NNNN.jpg, ordered by
// number, assumed 30 fps) against labels.csv's key-frame boxes, linearly
// interpolated, for the chosen rule with every colour preset and for the
// intensity feature. Prints "skipped: no real data at DIR" and returns OK
// when the folder is absent.
absl::Status RunRealEval(const std::string& dir, std::FILE* out);

// labels.csv of the real folder: key frames "frame,x0,y0,x1,y1" (exclusive
// ends; lines starting with '#' and the header skipped), and the box of any
// frame between two key frames by linear interpolation (nullopt outside).
struct KeyBox {
  int frame;
  double x0, y0, x1, y1;
};
absl::StatusOr<std::vector<KeyBox>> ParseKeyBoxes(const std::string& text);
std::optional<cv::Rect> InterpolateBox(const std::vector<KeyBox>& keys,
                                       int frame);

}  // namespace diverlink::eval

#endif  // DIVERLINK_EVAL_MDPM_EVAL_H_
