// SPDX-License-Identifier: Apache-2.0

#include "server/session.h"

#include <algorithm>
#include <utility>

#include "absl/strings/str_cat.h"
#include "google/protobuf/util/time_util.h"
#include "opencv2/imgproc.hpp"
#include "perception/mdpm_detector.h"
#include "server/convert.h"
#include "server/log.h"

namespace diverlink::server {
namespace {

constexpr size_t kRecentInstructions = 8;
constexpr size_t kFrameRateWindow = 32;
// A frame this far ahead of the session's clock is held until the next one
// confirms the jump: longer than a camera's frame interval or a short link
// stall, well under the decoder's default abandon timeout (30 s).
constexpr absl::Duration kClockJump = absl::Seconds(5);

// What the hands of a session running `recognizer` come from.
v1::DetectionSource HandSourceOf(v1::GestureRecognizer recognizer) {
  switch (recognizer) {
    case v1::GESTURE_RECOGNIZER_DETECTOR:
      return v1::DETECTION_SOURCE_DETECTOR;
    case v1::GESTURE_RECOGNIZER_DETECTOR_CNN:
      return v1::DETECTION_SOURCE_DETECTOR_CNN;
    default:
      return v1::DETECTION_SOURCE_REGION_CNN;
  }
}

// The pipelines a session actually runs, with the server's defaults filled in.
v1::PipelineConfig EffectivePipelines(const v1::PipelineConfig& requested,
                                      const SessionDefaults& defaults) {
  v1::PipelineConfig p = requested;
  if (p.diver_detector() == v1::DIVER_DETECTOR_UNSPECIFIED) {
    p.set_diver_detector(defaults.diver_model ? v1::DIVER_DETECTOR_CNN
                                              : v1::DIVER_DETECTOR_NONE);
  }
  // The detector finds far more hands than region selection, and the CNN
  // reads them better than the detector does (docs/gestures.md), so the
  // two together are the default wherever the server has both.
  if (p.gesture_recognizer() == v1::GESTURE_RECOGNIZER_UNSPECIFIED) {
    if (p.marker_mode() == v1::MARKER_MODE_MARKERS_ONLY) {
      p.set_gesture_recognizer(v1::GESTURE_RECOGNIZER_NONE);
    } else if (defaults.gesture_detector && defaults.gesture_model) {
      p.set_gesture_recognizer(v1::GESTURE_RECOGNIZER_DETECTOR_CNN);
    } else if (defaults.gesture_detector) {
      p.set_gesture_recognizer(v1::GESTURE_RECOGNIZER_DETECTOR);
    } else if (defaults.gesture_model && defaults.contour_bank) {
      p.set_gesture_recognizer(v1::GESTURE_RECOGNIZER_REGION_CNN);
    } else {
      p.set_gesture_recognizer(v1::GESTURE_RECOGNIZER_NONE);
    }
  }
  if (p.gesture_vote_frames() == 0) {
    p.set_gesture_vote_frames(defaults.gesture_vote_frames != 0
                                  ? defaults.gesture_vote_frames
                                  : perception::DefaultVoteFrames(
                                        p.gesture_recognizer() ==
                                        v1::GESTURE_RECOGNIZER_DETECTOR_CNN));
  }
  if (p.marker_mode() == v1::MARKER_MODE_UNSPECIFIED) {
    p.set_marker_mode(v1::MARKER_MODE_GESTURES_ONLY);
  }
  return p;
}

// INVALID_ARGUMENT for pipelines.`field`, the settings of pipeline `of`,
// on a session that runs `runs` instead.
absl::Status UnusedSettings(absl::string_view field, absl::string_view of,
                            absl::string_view runs) {
  return absl::InvalidArgumentError(absl::StrCat(
      "pipelines.", field, ": settings of ", of, ", but the session runs ",
      runs, "; ask for ", of, " or leave pipelines.", field, " unset"));
}

absl::Status CheckPipelines(const v1::PipelineConfig& p,
                            const SessionDefaults& defaults) {
  if (!v1::DiverDetector_IsValid(p.diver_detector())) {
    return absl::InvalidArgumentError(absl::StrCat(
        "pipelines.diver_detector: unknown value ", p.diver_detector()));
  }
  if (!v1::GestureRecognizer_IsValid(p.gesture_recognizer())) {
    return absl::InvalidArgumentError(
        absl::StrCat("pipelines.gesture_recognizer: unknown value ",
                     p.gesture_recognizer()));
  }
  if (!v1::MarkerMode_IsValid(p.marker_mode())) {
    return absl::InvalidArgumentError(
        absl::StrCat("pipelines.marker_mode: unknown value ", p.marker_mode()));
  }
  // Only the pipelines this server version provides are accepted, so that a
  // robot never streams believing a detector runs when it does not.
  if (p.diver_detector() == v1::DIVER_DETECTOR_CNN && !defaults.diver_model) {
    return absl::UnimplementedError(
        "diver detector DIVER_DETECTOR_CNN: this server has no diver model; "
        "use DIVER_DETECTOR_MDPM or DIVER_DETECTOR_NONE");
  }
  const bool region_cnn = defaults.gesture_model && defaults.contour_bank;
  const bool detector = defaults.gesture_detector != nullptr;
  const bool detector_cnn = detector && defaults.gesture_model != nullptr;
  const v1::GestureRecognizer asked = p.gesture_recognizer();
  const char* missing =
      asked == v1::GESTURE_RECOGNIZER_REGION_CNN && !region_cnn ? ""
      : asked == v1::GESTURE_RECOGNIZER_DETECTOR && !detector
          ? " (it has no gesture_detector model)"
      : asked == v1::GESTURE_RECOGNIZER_DETECTOR_CNN && !detector_cnn
          ? (detector ? " (it has no gesture_model)"
                      : " (it has no gesture_detector model)")
          : nullptr;
  if (missing != nullptr) {
    return absl::UnimplementedError(
        absl::StrCat("gesture recognizer ", v1::GestureRecognizer_Name(asked),
                     " is not available in this server", missing, "; use ",
                     detector_cnn ? "GESTURE_RECOGNIZER_DETECTOR_CNN, " : "",
                     detector ? "GESTURE_RECOGNIZER_DETECTOR, " : "",
                     region_cnn ? "GESTURE_RECOGNIZER_REGION_CNN, " : "",
                     "GESTURE_RECOGNIZER_NONE or send client_token"));
  }
  // The region pipeline's settings on a session that runs another
  // recognizer, or the MDPM tracker's under another diver detector, would
  // be silently unused: a robot that believes it tuned them must hear that
  // they do not run.
  if (p.gestures().ByteSizeLong() > 0) {
    const v1::GestureRecognizer runs =
        EffectivePipelines(p, defaults).gesture_recognizer();
    if (runs != v1::GESTURE_RECOGNIZER_REGION_CNN) {
      return UnusedSettings("gestures", "GESTURE_RECOGNIZER_REGION_CNN",
                            v1::GestureRecognizer_Name(runs));
    }
  }
  if (p.mdpm().ByteSizeLong() > 0) {
    const v1::DiverDetector runs =
        EffectivePipelines(p, defaults).diver_detector();
    if (runs != v1::DIVER_DETECTOR_MDPM) {
      return UnusedSettings("mdpm", "DIVER_DETECTOR_MDPM",
                            v1::DiverDetector_Name(runs));
    }
  }
  if (p.gesture_vote_frames() >
      static_cast<uint32_t>(perception::GestureVote::kMaxWindowFrames)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "pipelines.gesture_vote_frames: must be 0 (the server's default) to ",
        perception::GestureVote::kMaxWindowFrames, ", not ",
        p.gesture_vote_frames()));
  }
  if ((p.marker_mode() == v1::MARKER_MODE_MARKERS_ONLY ||
       p.marker_mode() == v1::MARKER_MODE_BOTH) &&
      !defaults.marker_deck) {
    return absl::UnimplementedError(
        absl::StrCat("marker mode ", v1::MarkerMode_Name(p.marker_mode()),
                     ": this server has no marker deck"));
  }
  // Cards only means no hand pipeline: one named as well is a contradiction
  // the robot should hear about, not a setting silently ignored.
  if (p.marker_mode() == v1::MARKER_MODE_MARKERS_ONLY &&
      p.gesture_recognizer() != v1::GESTURE_RECOGNIZER_UNSPECIFIED &&
      p.gesture_recognizer() != v1::GESTURE_RECOGNIZER_NONE) {
    return absl::InvalidArgumentError(absl::StrCat(
        "pipelines.gesture_recognizer: ",
        v1::GestureRecognizer_Name(p.gesture_recognizer()),
        " does not run with MARKER_MODE_MARKERS_ONLY; leave it unset, or use "
        "MARKER_MODE_BOTH to read cards first and hands otherwise"));
  }
  return absl::OkStatus();
}

// OpenCV reports input it cannot take by throwing. One odd frame must not
// take the server, and every robot on it, down: the stage fails as a model
// failure does.
template <typename Stage>
auto Guarded(Stage&& stage) -> decltype(stage()) {
  try {
    return stage();
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat("OpenCV: ", e.what()));
  }
}

void SetStatus(v1::FrameResult& result, const absl::Status& status) {
  result.mutable_status()->set_code(static_cast<int>(status.code()));
  result.mutable_status()->set_message(std::string(status.message()));
}

// The MDPM tracker's parameters from a session's options.
absl::StatusOr<perception::MdpmParams> MdpmParamsFrom(
    const v1::MdpmOptions& o) {
  perception::MdpmParams p;
  if (!o.flipper_colour().empty()) {
    auto range = perception::FlipperColourPreset(o.flipper_colour());
    if (!range.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "pipelines.mdpm.flipper_colour: ", range.status().message()));
    }
    p.colour = *range;
  }
  if (o.window_px() > 0) p.window_px = static_cast<int>(o.window_px());
  if (o.slide_frames() > 0) p.slide_frames = static_cast<int>(o.slide_frames());
  if (o.pool_size() > 0) p.pool_size = static_cast<int>(o.pool_size());
  if (o.threshold() > 0) p.threshold = o.threshold();
  if (o.intensity_low() > 0 || o.intensity_high() > 0) {
    p.range_low = o.intensity_low();
    p.range_high = o.intensity_high();
  }
  p.relative = o.relative_evidence();
  if (o.min_departure() > 0) p.min_departure = o.min_departure();
  p.box_spread = static_cast<int>(o.box_spread());
  if (absl::Status s = perception::ValidateMdpmParams(p); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("pipelines.", s.message()));
  }
  return p;
}

// The region pipeline's settings: the server's, with the session's on top.
absl::StatusOr<perception::RegionGestureOptions> GestureOptionsFrom(
    const v1::GestureOptions& o, const SessionDefaults& defaults) {
  perception::RegionGestureOptions options = defaults.gestures;
  if (o.hand_colours_size() > 0) {
    auto ranges = perception::HandColourPresets(std::vector<std::string>(
        o.hand_colours().begin(), o.hand_colours().end()));
    if (!ranges.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "pipelines.gestures.hand_colours: ", ranges.status().message()));
    }
    options.regions.colours = *std::move(ranges);
  }
  if (o.min_confidence() < 0 || o.min_confidence() > 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("pipelines.gestures.min_confidence: ", o.min_confidence(),
                     " is not in (0, 1]"));
  }
  if (o.min_confidence() > 0) options.min_confidence = o.min_confidence();
  return options;
}

v1::HandSide ToProto(perception::HandSide side) {
  return side == perception::HandSide::kLeft ? v1::HAND_SIDE_LEFT
                                             : v1::HAND_SIDE_RIGHT;
}

void SetBox(const cv::Rect2f& r, int width, int height, v1::BoundingBox& px,
            v1::BoundingBox& normalized) {
  px.set_x_min(r.x);
  px.set_y_min(r.y);
  px.set_x_max(r.x + r.width);
  px.set_y_max(r.y + r.height);
  normalized.set_x_min(px.x_min() / static_cast<float>(width));
  normalized.set_y_min(px.y_min() / static_cast<float>(height));
  normalized.set_x_max(px.x_max() / static_cast<float>(width));
  normalized.set_y_max(px.y_max() / static_cast<float>(height));
}

// What a session built from `open` runs, given its effective pipelines.
absl::StatusOr<Pipelines> BuildPipelines(const v1::OpenSession& open,
                                         const v1::PipelineConfig& pipelines,
                                         const SessionDefaults& defaults) {
  Pipelines built;
  switch (pipelines.diver_detector()) {
    case v1::DIVER_DETECTOR_MDPM: {
      auto params = MdpmParamsFrom(open.pipelines().mdpm());
      if (!params.ok()) return params.status();
      built.diver_detector =
          std::make_unique<perception::MdpmDiverDetector>(*params);
      break;
    }
    case v1::DIVER_DETECTOR_CNN: {
      auto cnn = perception::OnnxDetector::Create(defaults.diver_model);
      if (!cnn.ok()) return cnn.status();
      built.diver_detector = *std::move(cnn);
      break;
    }
    default:
      break;
  }
  std::unique_ptr<perception::GestureRecognizer> recognizer;
  switch (pipelines.gesture_recognizer()) {
    case v1::GESTURE_RECOGNIZER_REGION_CNN: {
      auto gesture_options =
          GestureOptionsFrom(open.pipelines().gestures(), defaults);
      if (!gesture_options.ok()) return gesture_options.status();
      auto region = perception::RegionGestureRecognizer::Create(
          *std::move(gesture_options), defaults.contour_bank,
          defaults.gesture_model);
      if (!region.ok()) return region.status();
      recognizer = *std::move(region);
      break;
    }
    case v1::GESTURE_RECOGNIZER_DETECTOR:
    case v1::GESTURE_RECOGNIZER_DETECTOR_CNN: {
      auto detector = perception::DetectorGestureRecognizer::Create(
          defaults.gesture_detection, defaults.gesture_detector,
          pipelines.gesture_recognizer() == v1::GESTURE_RECOGNIZER_DETECTOR_CNN
              ? defaults.gesture_model
              : nullptr);
      if (!detector.ok()) return detector.status();
      recognizer = *std::move(detector);
      break;
    }
    default:
      break;
  }
  if (recognizer) {
    auto voted = perception::GestureVote::Create(
        static_cast<int>(pipelines.gesture_vote_frames()),
        std::move(recognizer));
    if (!voted.ok()) return voted.status();
    recognizer = *std::move(voted);
  }
  // Cards instead of hands, or before them (markers.h's PreferMarkers).
  const v1::MarkerMode marker_mode = pipelines.marker_mode();
  if (marker_mode == v1::MARKER_MODE_MARKERS_ONLY ||
      marker_mode == v1::MARKER_MODE_BOTH) {
    auto cards = std::make_unique<perception::MarkerGestureRecognizer>(
        defaults.marker_deck, IntrinsicsOf(open.robot().camera()));
    built.card_reader = cards.get();
    if (!recognizer) {  // MARKERS_ONLY, or BOTH without a hand pipeline.
      recognizer = std::move(cards);
    } else {
      recognizer = std::make_unique<perception::PreferMarkers>(
          std::move(cards), std::move(recognizer));
    }
  }
  built.gesture_recognizer = std::move(recognizer);
  return built;
}

// Everything BuildPipelines builds from, as one string: sessions whose keys
// are equal run the same pipelines.
std::string PipelineKey(const v1::PipelineConfig& pipelines,
                        const v1::OpenSession& open) {
  v1::OpenSession key;
  *key.mutable_pipelines() = pipelines;
  *key.mutable_robot()->mutable_camera() = open.robot().camera();
  return key.SerializeAsString();
}

}  // namespace

absl::StatusOr<std::shared_ptr<Session>> Session::Create(
    std::string id, const v1::OpenSession& open,
    const SessionDefaults& defaults, absl::Time now, std::string owner) {
  if (absl::Status s = CheckPipelines(open.pipelines(), defaults); !s.ok())
    return s;

  const v1::DecoderConfig& dc = open.decoder();
  std::string grammar_name;
  std::shared_ptr<const fsm::Grammar> grammar;
  if (!dc.grammar_text().empty()) {
    auto parsed =
        fsm::Grammar::Parse(dc.grammar_text(), "decoder.grammar_text");
    if (!parsed.ok()) return parsed.status();
    grammar = *std::move(parsed);
    grammar_name = grammar->name();
  } else {
    grammar_name = dc.grammar_name().empty() ? defaults.default_grammar
                                             : dc.grammar_name();
    auto it = defaults.grammars.find(grammar_name);
    if (it == defaults.grammars.end()) {
      std::string known;
      for (const auto& [name, g] : defaults.grammars)
        absl::StrAppend(&known, known.empty() ? "" : ", ", name);
      return absl::NotFoundError(
          absl::StrCat("decoder.grammar_name: no grammar named \"",
                       grammar_name, "\" (known: ", known, ")"));
    }
    grammar = it->second;
  }

  fsm::DecoderOptions options = defaults.decoder;
  if (dc.hold_frames() > 1000) {
    return absl::InvalidArgumentError(absl::StrCat(
        "decoder.hold_frames: ", dc.hold_frames(), " is above 1000"));
  }
  if (dc.hold_frames() > 0)
    options.hold_frames = static_cast<int>(dc.hold_frames());
  if (dc.has_abandon_timeout()) {
    const absl::Duration t = FromProto(dc.abandon_timeout());
    if (t < absl::ZeroDuration()) {
      return absl::InvalidArgumentError(
          "decoder.abandon_timeout: must not be negative");
    }
    if (t > absl::ZeroDuration()) options.abandon_timeout = t;
  }
  const v1::PipelineConfig pipelines =
      EffectivePipelines(open.pipelines(), defaults);
  std::string cache_key;
  std::optional<Pipelines> built;
  if (defaults.pipeline_cache) {
    cache_key = PipelineKey(pipelines, open);
    built = defaults.pipeline_cache->Take(cache_key);
  }
  if (!built) {
    auto fresh = BuildPipelines(open, pipelines, defaults);
    if (!fresh.ok()) return fresh.status();
    built = *std::move(fresh);
  }
  return std::shared_ptr<Session>(
      new Session(std::move(id), open, std::move(grammar_name),
                  std::move(grammar), options, *std::move(built),
                  std::move(cache_key), defaults, now, std::move(owner)));
}

Session::Session(std::string id, const v1::OpenSession& open,
                 std::string grammar_name,
                 std::shared_ptr<const fsm::Grammar> grammar,
                 fsm::DecoderOptions options, Pipelines pipelines,
                 std::string pipeline_key, const SessionDefaults& defaults,
                 absl::Time now, std::string owner)
    : id_(std::move(id)),
      robot_(open.robot()),
      owner_(std::move(owner)),
      pipelines_(EffectivePipelines(open.pipelines(), defaults)),
      grammar_name_(std::move(grammar_name)),
      max_frame_bytes_(defaults.max_frame_bytes),
      image_limits_(defaults.image_limits),
      max_watchers_(defaults.max_watchers),
      watch_queue_size_(defaults.watch_queue_size),
      max_preview_side_(defaults.max_preview_side),
      max_preview_fps_(defaults.max_preview_fps),
      create_time_(now),
      pipeline_cache_(defaults.pipeline_cache),
      pipeline_key_(std::move(pipeline_key)),
      decoder_(std::move(grammar), options),
      diver_detector_(std::move(pipelines.diver_detector)),
      gesture_recognizer_(std::move(pipelines.gesture_recognizer)),
      card_reader_(pipelines.card_reader) {
  // MDPM reports one trajectory per frame and is its own tracker; box
  // detectors on a stream get the Kalman tracker.
  if (diver_detector_ && !diver_detector_->needs_sequence() &&
      defaults.track_divers) {
    box_tracker_ =
        std::make_unique<perception::BoxTracker>(defaults.box_tracker);
  }
}

Session::~Session() {
  Close();
  if (!pipeline_cache_) return;
  Pipelines pipelines;
  {
    MutexLock lock(&mu_);
    pipelines.diver_detector = std::move(diver_detector_);
    pipelines.gesture_recognizer = std::move(gesture_recognizer_);
    pipelines.card_reader = card_reader_;
  }
  pipeline_cache_->Give(std::move(pipeline_key_), std::move(pipelines));
}

absl::Status Session::CheckFrame(const v1::Frame& frame) const {
  if (last_sequence_ && frame.sequence() <= *last_sequence_) {
    return absl::InvalidArgumentError(absl::StrCat(
        "frame sequence ", frame.sequence(),
        " is not after the last accepted frame ", *last_sequence_));
  }
  if (frame.has_capture_time()) {
    using google::protobuf::util::TimeUtil;
    const google::protobuf::Timestamp& t = frame.capture_time();
    if (t.seconds() < TimeUtil::kTimestampMinSeconds ||
        t.seconds() > TimeUtil::kTimestampMaxSeconds || t.nanos() < 0 ||
        t.nanos() > 999'999'999) {
      return absl::InvalidArgumentError(absl::StrCat(
          "capture_time {seconds: ", t.seconds(), " nanos: ", t.nanos(),
          "} is not a valid timestamp (years 1-9999, nanos in [0, 1e9))"));
    }
  }
  if (frame.has_image() &&
      static_cast<int64_t>(frame.image().data().size()) > max_frame_bytes_) {
    return absl::InvalidArgumentError(
        absl::StrCat("image of ", frame.image().data().size(),
                     " bytes exceeds max_frame_bytes ", max_frame_bytes_));
  }
  return absl::OkStatus();
}

void Session::ProcessFrame(const v1::Frame& frame, absl::Time received,
                           uint32_t dropped_before, v1::FrameResult& result) {
  result.Clear();
  result.set_sequence(frame.sequence());
  result.set_dropped_frames(dropped_before);
  const absl::Time capture_time =
      frame.has_capture_time() ? FromProto(frame.capture_time()) : received;
  ToProto(capture_time, *result.mutable_capture_time());

  MutexLock lock(&mu_);
  stats_.set_frames_received(stats_.frames_received() + 1 + dropped_before);
  stats_.set_frames_dropped(stats_.frames_dropped() + dropped_before);
  absl::Status status = CheckFrame(frame);

  std::optional<fsm::GesturePair> observation;
  cv::Mat decoded;
  if (status.ok() && frame.has_client_token()) {
    auto obs = ToObservation(frame.client_token());
    if (obs.ok()) {
      observation = *obs;
    } else {
      status = obs.status();
    }
  }

  if (status.ok() && frame.has_image()) {
    const absl::Time start = absl::Now();
    auto encoded = ToEncodedImage(frame.image());
    absl::StatusOr<cv::Mat> image =
        encoded.ok() ? perception::DecodeImage(*encoded, image_limits_)
                     : encoded.status();
    if (image.ok()) {
      result.set_image_width(static_cast<uint32_t>(image->cols));
      result.set_image_height(static_cast<uint32_t>(image->rows));
      decoded = *std::move(image);
    } else {
      status = absl::Status(image.status().code(),
                            absl::StrCat("image: ", image.status().message()));
    }
    ToProto(absl::Now() - start,
            *result.mutable_timings()->mutable_image_decode());
  }

  if (!status.ok()) {
    SetStatus(result, status);
    stats_.set_frames_rejected(stats_.frames_rejected() + 1);
    FillDecoderState(*result.mutable_decoder());
  } else {
    last_sequence_ = frame.sequence();
    AdvanceSessionTime(capture_time);
    last_frame_time_ = received;
    RecordFrameRate(received);
    if (!decoded.empty()) {
      DetectDiver(decoded, session_time_, result);
      std::optional<fsm::GesturePair> seen =
          RecognizeGestures(decoded, session_time_, result);
      // A client's own token wins over what the server sees.
      if (!frame.has_client_token()) observation = seen;
    }

    if (pending_reset_) {
      v1::DecoderEvent* e = result.add_events();
      e->set_kind(v1::DecoderEvent::DECODER_RESET);
      e->set_partial_text(pending_reset_text_);
      pending_reset_ = false;
      pending_reset_text_.clear();
    }
    if (observation) {
      result.mutable_observed_token()->set_left(ToProto(observation->left));
      result.mutable_observed_token()->set_right(ToProto(observation->right));
    }
    const absl::Time decode_start = absl::Now();
    fsm::Step step = decoder_.Observe(observation, session_time_);
    const fsm::Grammar& grammar = decoder_.grammar();
    for (int i = 0; i < step.event_count; ++i) {
      v1::DecoderEvent* e = result.add_events();
      const fsm::Event& ev = step.events[i];
      switch (ev.kind) {
        case fsm::EventKind::kTokenAccepted:
          e->set_kind(v1::DecoderEvent::TOKEN_ACCEPTED);
          break;
        case fsm::EventKind::kTokenIgnored:
          e->set_kind(v1::DecoderEvent::TOKEN_IGNORED);
          break;
        case fsm::EventKind::kInstructionEmitted:
          e->set_kind(v1::DecoderEvent::INSTRUCTION_EMITTED);
          break;
        case fsm::EventKind::kInstructionAbandoned:
          e->set_kind(v1::DecoderEvent::INSTRUCTION_ABANDONED);
          e->set_partial_text(step.abandoned_text);
          stats_.set_instructions_abandoned(stats_.instructions_abandoned() +
                                            1);
          break;
      }
      if (ev.token != fsm::Grammar::kNone)
        ToProto(grammar, ev.token, *e->mutable_token());
    }
    if (step.emitted) {
      ToProto(*step.emitted, grammar, frame.sequence(),
              *result.mutable_instruction());
      stats_.set_instructions_emitted(stats_.instructions_emitted() + 1);
      recent_instructions_.push_back(result.instruction());
      if (recent_instructions_.size() > kRecentInstructions)
        recent_instructions_.pop_front();
    }
    FillDecoderState(*result.mutable_decoder());
    ToProto(absl::Now() - decode_start,
            *result.mutable_timings()->mutable_decoder());
  }

  const absl::Duration total = absl::Now() - received;
  ToProto(total, *result.mutable_timings()->mutable_total());
  latency_sum_ += total;
  for (const std::shared_ptr<WatchQueue>& w : watchers_)
    w->Push(result, decoded);
}

void Session::DetectDiver(const cv::Mat& image, absl::Time capture_time,
                          v1::FrameResult& result) {
  if (!diver_detector_) return;
  const absl::Time start = absl::Now();
  cv::Mat bgr = image;
  if (image.channels() == 1) cv::cvtColor(image, bgr, cv::COLOR_GRAY2BGR);
  absl::StatusOr<std::vector<perception::Detection>> found =
      Guarded([&, detector = diver_detector_.get()] {
        return detector->Detect(bgr, capture_time);
      });
  if (!found.ok()) {
    // The frame itself was good (the decoder still runs on it); the model
    // failed. Nothing is reported rather than a stale box.
    LOG_ERROR("session ", id_,
              ": diver detection failed: ", found.status().ToString());
    return;
  }
  const bool mdpm = pipelines_.diver_detector() == v1::DIVER_DETECTOR_MDPM;
  auto add = [&](const cv::Rect2f& box, perception::ObjectClass object_class,
                 float confidence, v1::DetectionSource source,
                 uint32_t track_id) {
    v1::DiverDetection* d = result.add_divers();
    SetBox(box, image.cols, image.rows, *d->mutable_box(),
           *d->mutable_normalized_box());
    d->set_object_class(object_class == perception::ObjectClass::kRobot
                            ? v1::DiverDetection::ROBOT
                            : v1::DiverDetection::DIVER);
    d->set_confidence(confidence);
    d->set_source(source);
    d->set_track_id(track_id);
  };
  if (box_tracker_) {
    for (const perception::Track& t :
         box_tracker_->Update(*found, capture_time, image.size())) {
      add(t.box, t.object_class, t.confidence,
          t.coasting ? v1::DETECTION_SOURCE_TRACKER : v1::DETECTION_SOURCE_CNN,
          t.id);
    }
  } else {
    for (const perception::Detection& d : *found) {
      // MDPM follows one diver: its detections form one track.
      add(d.box, d.object_class, d.confidence,
          mdpm ? v1::DETECTION_SOURCE_MDPM : v1::DETECTION_SOURCE_CNN,
          mdpm ? 1 : 0);
    }
  }
  ToProto(absl::Now() - start,
          *result.mutable_timings()->mutable_diver_detection());
}

std::optional<fsm::GesturePair> Session::RecognizeGestures(
    const cv::Mat& image, absl::Time capture_time, v1::FrameResult& result) {
  if (!gesture_recognizer_) return std::nullopt;
  const absl::Time start = absl::Now();
  cv::Mat bgr = image;
  if (image.channels() == 1) cv::cvtColor(image, bgr, cv::COLOR_GRAY2BGR);
  absl::StatusOr<std::vector<perception::HandDetection>> hands =
      Guarded([&, recognizer = gesture_recognizer_.get()] {
        return recognizer->Recognize(bgr, capture_time);
      });
  ToProto(absl::Now() - start,
          *result.mutable_timings()->mutable_gesture_recognition());
  if (!hands.ok()) {
    // As for diver detection: the frame stands, the decoder sees no token.
    LOG_ERROR("session ", id_,
              ": gesture recognition failed: ", hands.status().ToString());
    return std::nullopt;
  }
  for (const perception::HandDetection& h : *hands) {
    v1::HandDetection* out = result.add_hands();
    out->set_gesture(ToProto(h.gesture));
    out->set_side(ToProto(h.side));
    SetBox(h.box, image.cols, image.rows, *out->mutable_box(),
           *out->mutable_normalized_box());
    out->set_confidence(h.confidence);
    if (h.marker_id) {
      out->set_source(v1::DETECTION_SOURCE_MARKER);
      out->set_marker_id(*h.marker_id);
    } else {
      out->set_source(HandSourceOf(pipelines_.gesture_recognizer()));
    }
  }
  if (card_reader_ != nullptr) {
    for (const perception::DetectedMarker& m : card_reader_->last_markers()) {
      ToProto(m, *card_reader_->deck().Find(m.id), *result.add_markers());
    }
  }
  return perception::TokenOf(*hands);
}

void Session::CountDropped(uint32_t n) {
  MutexLock lock(&mu_);
  stats_.set_frames_received(stats_.frames_received() + n);
  stats_.set_frames_dropped(stats_.frames_dropped() + n);
}

void Session::AdvanceSessionTime(absl::Time capture_time) {
  // The trackers' and the decoder's clock must not go back. Holding it at
  // the last time until the robot's clock caught up (NTP correcting a bad
  // RTC, or one garbage timestamp far ahead) froze it for the step's
  // length: coasting tracks never expired and the decoder never abandoned.
  // A second frame behind in a row confirms a step, and re-bases the
  // clock to run on from where it was at the robot's pace. One frame
  // behind alone is held at the last time: re-basing on it (a driver's
  // zero timestamp once) would throw every later frame decades ahead.
  // Likewise one frame more than kClockJump ahead is held at the last time
  // until a second confirms the jump: followed, one garbage timestamp
  // years ahead would abandon the half-signed instruction.
  const absl::Time shifted = capture_time + capture_offset_;
  if (shifted < session_time_) {
    if (clock_doubt_ == ClockDoubt::kBehind) {
      capture_offset_ += session_time_ - shifted;
      clock_doubt_ = ClockDoubt::kNone;
    } else {
      clock_doubt_ = ClockDoubt::kBehind;
    }
  } else if (session_time_ != absl::InfinitePast() &&
             shifted - session_time_ > kClockJump &&
             clock_doubt_ != ClockDoubt::kAhead) {
    clock_doubt_ = ClockDoubt::kAhead;
  } else {
    session_time_ = shifted;
    clock_doubt_ = ClockDoubt::kNone;
  }
}

void Session::RecordFrameRate(absl::Time received) {
  recent_frames_.push_back(received);
  if (recent_frames_.size() > kFrameRateWindow) recent_frames_.pop_front();
  const absl::Duration span = recent_frames_.back() - recent_frames_.front();
  stats_.set_frames_per_second(
      recent_frames_.size() < 2 || span <= absl::ZeroDuration()
          ? 0.0f
          : static_cast<float>((recent_frames_.size() - 1) /
                               absl::ToDoubleSeconds(span)));
}

void Session::FillDecoderState(v1::DecoderState& out) const {
  const fsm::Grammar& grammar = decoder_.grammar();
  out.set_state(grammar.state_name(decoder_.state()));
  for (int token : decoder_.accepted_tokens())
    ToProto(grammar, token, *out.add_accepted_tokens());
  if (decoder_.held_token() != fsm::Grammar::kNone) {
    ToProto(grammar, decoder_.held_token(), *out.mutable_held_token());
    out.set_held_frames(static_cast<uint32_t>(decoder_.held_frames()));
    out.set_held_token_valid(decoder_.held_token_valid());
  }
  out.set_hold_frames(static_cast<uint32_t>(decoder_.options().hold_frames));
}

absl::StatusOr<uint64_t> Session::Attach(std::function<void()> cancel,
                                         bool take_over) {
  MutexLock lock(&attach_mu_);
  if (closed_)
    return absl::NotFoundError(absl::StrCat("session ", id_, " was closed"));
  if (attached_token_ != 0) {
    if (!take_over) {
      return absl::AlreadyExistsError(absl::StrCat(
          "session ", id_,
          " is attached to another stream; set take_over to replace it"));
    }
    // Under the lock: the old stream's handler detaches (taking the lock)
    // before it returns and gRPC frees the context this cancels. It only
    // asks gRPC to cancel, and takes no lock of ours.
    if (cancel_stream_) cancel_stream_();
  }
  if (expire_time_ != absl::InfiniteFuture() || attached_token_ != 0) {
    ++reconnects_;
  }
  const uint64_t token = next_token_++;
  attached_token_ = token;
  attached_.store(true);
  cancel_stream_ = std::move(cancel);
  expire_time_ = absl::InfiniteFuture();
  return token;
}

void Session::Detach(uint64_t token, absl::Time now, absl::Duration ttl) {
  MutexLock lock(&attach_mu_);
  if (attached_token_ != token) return;
  attached_token_ = 0;
  attached_.store(false);
  cancel_stream_ = nullptr;
  expire_time_ = now + ttl;
}

bool Session::Expired(absl::Time now) const {
  MutexLock lock(&attach_mu_);
  return closed_ || (attached_token_ == 0 && now >= expire_time_);
}

void Session::Close() {
  std::vector<std::shared_ptr<WatchQueue>> watchers;
  {
    MutexLock lock(&mu_);
    MutexLock attach_lock(&attach_mu_);
    closed_ = true;
    // Under the lock, as in Attach.
    if (cancel_stream_) cancel_stream_();
    cancel_stream_ = nullptr;
    attached_token_ = 0;
    attached_.store(false);
    watchers.swap(watchers_);
  }
  for (const auto& w : watchers) w->Close();
}

void Session::Reset() {
  MutexLock lock(&mu_);
  std::string text = decoder_.Reset();
  if (!pending_reset_ || !text.empty()) pending_reset_text_ = std::move(text);
  pending_reset_ = true;
}

absl::Status Session::UpdateDecoder(const v1::DecoderConfig& update,
                                    const std::vector<std::string>& paths) {
  MutexLock lock(&mu_);
  fsm::DecoderOptions options = decoder_.options();
  for (const std::string& path : paths) {
    if (path == "decoder_config.hold_frames") {
      if (update.hold_frames() < 1 || update.hold_frames() > 1000) {
        return absl::InvalidArgumentError(
            "decoder_config.hold_frames: must be 1-1000");
      }
      options.hold_frames = static_cast<int>(update.hold_frames());
    } else if (path == "decoder_config.abandon_timeout") {
      const absl::Duration t = FromProto(update.abandon_timeout());
      if (t <= absl::ZeroDuration()) {
        return absl::InvalidArgumentError(
            "decoder_config.abandon_timeout: must be positive");
      }
      options.abandon_timeout = t;
    } else {
      return absl::InvalidArgumentError(absl::StrCat(
          "update_mask: \"", path,
          "\" cannot be updated (supported: decoder_config.hold_frames, "
          "decoder_config.abandon_timeout)"));
    }
  }
  decoder_.set_options(options);
  return absl::OkStatus();
}

absl::StatusOr<std::shared_ptr<WatchQueue>> Session::AddWatcher(
    const v1::PreviewOptions* preview) {
  std::optional<PreviewSettings> settings;
  if (preview != nullptr) {
    settings.emplace();
    if (preview->max_side() > static_cast<uint32_t>(max_preview_side_)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "preview.max_side: ", preview->max_side(), " is above this server's ",
          max_preview_side_, " (max_preview_side)"));
    }
    if (preview->max_side() > 0)
      settings->max_side = static_cast<int>(preview->max_side());
    settings->max_side = std::min(settings->max_side, max_preview_side_);
    const float fps = preview->max_fps();
    if (!(fps >= 0) || fps > max_preview_fps_) {
      return absl::InvalidArgumentError(
          absl::StrCat("preview.max_fps: ", fps, " is not in 0-",
                       max_preview_fps_, " (max_preview_fps)"));
    }
    settings->min_interval =
        absl::Seconds(1.0 / (fps > 0 ? fps : std::min(2.0f, max_preview_fps_)));
    if (preview->jpeg_quality() > 100) {
      return absl::InvalidArgumentError(
          absl::StrCat("preview.jpeg_quality: ", preview->jpeg_quality(),
                       " is not in 1-100"));
    }
    if (preview->jpeg_quality() > 0)
      settings->jpeg_quality = static_cast<int>(preview->jpeg_quality());
  }
  MutexLock lock(&mu_);
  if (MutexLock attach_lock(&attach_mu_); closed_)
    return absl::NotFoundError(absl::StrCat("session ", id_, " was closed"));
  if (static_cast<int>(watchers_.size()) >= max_watchers_) {
    return absl::ResourceExhaustedError(
        absl::StrCat("session ", id_, " already has ", watchers_.size(),
                     " watchers (max_watchers_per_session)"));
  }
  watchers_.push_back(
      std::make_shared<WatchQueue>(watch_queue_size_, settings));
  return watchers_.back();
}

void Session::RemoveWatcher(const std::shared_ptr<WatchQueue>& watcher) {
  MutexLock lock(&mu_);
  watchers_.erase(std::remove(watchers_.begin(), watchers_.end(), watcher),
                  watchers_.end());
}

void Session::Snapshot(v1::Session& out) const {
  MutexLock lock(&mu_);
  out.set_name(absl::StrCat("sessions/", id_));
  out.set_session_id(id_);
  *out.mutable_robot() = robot_;
  *out.mutable_pipelines() = pipelines_;
  v1::DecoderConfig* dc = out.mutable_decoder_config();
  dc->set_grammar_name(grammar_name_);
  dc->set_hold_frames(static_cast<uint32_t>(decoder_.options().hold_frames));
  ToProto(decoder_.options().abandon_timeout, *dc->mutable_abandon_timeout());
  FillDecoderState(*out.mutable_decoder());
  ToProto(create_time_, *out.mutable_create_time());
  if (last_frame_time_ != absl::InfinitePast()) {
    ToProto(last_frame_time_, *out.mutable_last_frame_time());
  }
  *out.mutable_stats() = stats_;
  {
    MutexLock attach_lock(&attach_mu_);
    out.set_state(attached_token_ != 0 ? v1::Session::ATTACHED
                                       : v1::Session::DETACHED);
    if (attached_token_ == 0 && expire_time_ != absl::InfiniteFuture()) {
      ToProto(expire_time_, *out.mutable_expire_time());
    }
    out.mutable_stats()->set_reconnects(reconnects_);
  }
  const uint64_t processed = stats_.frames_received() - stats_.frames_dropped();
  if (processed > 0) {
    ToProto(latency_sum_ / static_cast<int64_t>(processed),
            *out.mutable_stats()->mutable_mean_latency());
  }
  for (const v1::Instruction& i : recent_instructions_)
    *out.add_recent_instructions() = i;
  out.set_watcher_count(static_cast<uint32_t>(watchers_.size()));
}

}  // namespace diverlink::server
