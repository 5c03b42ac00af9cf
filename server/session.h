// SPDX-License-Identifier: Apache-2.0
//
// A robot session: the durable per-robot state that outlives any one stream
// (instruction decoder, counters, recent instructions, watchers). A stream
// borrows its session; a reconnecting robot finds it again by id.
//
// Thread-safe: a session's one stream, console RPCs and watchers may call it
// concurrently; frames are processed one at a time, in the order given.

#ifndef DIVERLINK_SERVER_SESSION_H_
#define DIVERLINK_SERVER_SESSION_H_

#include <atomic>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "common/mutex.h"
#include "diverlink/v1/diverlink.pb.h"
#include "fsm/decoder.h"
#include "perception/box_tracker.h"
#include "perception/detector_gesture_recognizer.h"
#include "perception/diver_detector.h"
#include "perception/gesture_recognizer.h"
#include "perception/gesture_vote.h"
#include "perception/hand_regions.h"
#include "perception/image_decoder.h"
#include "perception/markers.h"
#include "perception/onnx_detector.h"
#include "perception/region_gesture_recognizer.h"
#include "server/pipeline_cache.h"
#include "server/watch_queue.h"

namespace diverlink::server {

// Server-wide defaults and limits every session starts from.
struct SessionDefaults {
  std::map<std::string, std::shared_ptr<const fsm::Grammar>> grammars;
  std::string default_grammar = "default";
  fsm::DecoderOptions decoder;
  int64_t max_frame_bytes = 8 << 20;
  perception::ImageLimits image_limits;
  int max_watchers = 8;
  // Frames a stream may hold waiting while one is processed; beyond, the
  // oldest waiting is dropped.
  int frame_queue_size = 1;
  int watch_queue_size = 64;
  // The largest and most frequent previews a watcher may ask for.
  int max_preview_side = 640;
  float max_preview_fps = 5;
  // The CNN diver detector's model (null: no CNN; sessions then detect no
  // divers unless they ask for MDPM).
  std::shared_ptr<const perception::LoadedDetectorModel> diver_model;
  perception::BoxTrackerParams box_tracker;
  // Streams report the box tracker's stable boxes and track ids; one-image
  // analysis (false) reports the detector's boxes as they are.
  bool track_divers = true;
  // The region-selection gesture pipeline: its CNN and contour bank (null:
  // the server offers no region pipeline) and the default settings (hand
  // colours from the server's hand_colours). The CNN also re-reads the
  // detector's hands in GESTURE_RECOGNIZER_DETECTOR_CNN.
  std::shared_ptr<const perception::LoadedDetectorModel> gesture_model;
  std::shared_ptr<const perception::ContourBank> contour_bank;
  perception::RegionGestureOptions gestures;
  // The end-to-end gesture detector (pipeline B; null: sessions asking for
  // GESTURE_RECOGNIZER_DETECTOR or _DETECTOR_CNN are refused with
  // UNIMPLEMENTED).
  std::shared_ptr<const perception::LoadedDetectorModel> gesture_detector;
  perception::DetectorGestureOptions gesture_detection;
  // The gesture vote of sessions that set none (gesture_vote.h); 0: each
  // recognizer's own (perception::DefaultVoteFrames).
  int gesture_vote_frames = 0;
  // The card deck of marker modes (null: they are refused with
  // UNIMPLEMENTED).
  std::shared_ptr<const perception::MarkerCardDeck> marker_deck;
  // Where sessions take their pipelines from and give them back to when
  // they end (one-image analysis); null: each session builds its own and
  // frees them.
  std::shared_ptr<PipelineCache> pipeline_cache;
};

class Session {
 public:
  // Builds a session from a stream's open message. INVALID_ARGUMENT for a
  // bad grammar or setting, NOT_FOUND for an unknown grammar name,
  // UNIMPLEMENTED for a pipeline this server does not provide.
  // `owner` is the identity that opened it ("" without authentication).
  static absl::StatusOr<std::shared_ptr<Session>> Create(
      std::string id, const v1::OpenSession& open,
      const SessionDefaults& defaults, absl::Time now, std::string owner = "");

  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;
  ~Session();

  const std::string& id() const { return id_; }
  const std::string& robot_id() const { return robot_.robot_id(); }
  const std::string& owner() const { return owner_; }

  // Counts `n` frames of a stream that were taken off the wire and never
  // processed, whose drop no frame's result reports (dropped before a
  // message that was not a frame, or waiting when the stream ended), as
  // received and dropped.
  void CountDropped(uint32_t n);

  // Processes one frame into `result` (cleared first); `dropped_before`
  // frames of the stream were dropped unprocessed since the previous one.
  // A bad frame gets a non-OK result status and changes no decoder state.
  // Watchers get a copy.
  void ProcessFrame(const v1::Frame& frame, absl::Time received,
                    uint32_t dropped_before, v1::FrameResult& result);

  // Attaching, detaching and expiry take a lock of their own, never held
  // through a frame, so that the registry, which asks them under its lock,
  // never waits on a session's decode and inference.
  //
  // Attaches a stream; `cancel` ends it when another stream takes over or the
  // session is closed. Returns a token for Detach, or ALREADY_EXISTS when a
  // stream is attached and `take_over` is false.
  absl::StatusOr<uint64_t> Attach(std::function<void()> cancel, bool take_over);
  // Detaches the stream `token` (no-op when another stream took over).
  void Detach(uint64_t token, absl::Time now, absl::Duration ttl);
  // Whether a stream is attached; lock-free, so that counting sessions
  // (metrics) never waits on a frame being processed.
  bool attached() const { return attached_.load(); }
  // True when no stream is attached and the TTL has passed.
  bool Expired(absl::Time now) const;
  // Cancels the attached stream and ends every watch. Idempotent.
  void Close();

  // Drops any partial instruction; the next result reports DECODER_RESET.
  void Reset();
  // Applies the decoder settings of `update` named by `paths`.
  absl::Status UpdateDecoder(const v1::DecoderConfig& update,
                             const std::vector<std::string>& paths);

  // Registers a watcher, with previews when `preview` is not null;
  // RESOURCE_EXHAUSTED at the watcher cap, INVALID_ARGUMENT for preview
  // options out of range or beyond the server's limits.
  absl::StatusOr<std::shared_ptr<WatchQueue>> AddWatcher(
      const v1::PreviewOptions* preview = nullptr);
  void RemoveWatcher(const std::shared_ptr<WatchQueue>& watcher);

  // A snapshot as the API resource.
  void Snapshot(v1::Session& out) const;

 private:
  Session(std::string id, const v1::OpenSession& open, std::string grammar_name,
          std::shared_ptr<const fsm::Grammar> grammar,
          fsm::DecoderOptions options, Pipelines pipelines,
          std::string pipeline_key, const SessionDefaults& defaults,
          absl::Time now, std::string owner);

  absl::Status CheckFrame(const v1::Frame& frame) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void FillDecoderState(v1::DecoderState& out) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void RecordFrameRate(absl::Time received) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Moves the session's clock to a frame captured at `capture_time`.
  void AdvanceSessionTime(absl::Time capture_time)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Runs the session's diver detector, if any, on a decoded frame.
  void DetectDiver(const cv::Mat& image, absl::Time capture_time,
                   v1::FrameResult& result) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Runs the session's gesture recognizer, if any, on a decoded frame and
  // returns the token its hands make.
  std::optional<fsm::GesturePair> RecognizeGestures(const cv::Mat& image,
                                                    absl::Time capture_time,
                                                    v1::FrameResult& result)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const std::string id_;
  const v1::RobotInfo robot_;
  const std::string owner_;
  const v1::PipelineConfig pipelines_;
  const std::string grammar_name_;
  const int64_t max_frame_bytes_;
  const perception::ImageLimits image_limits_;
  const int max_watchers_;
  const int watch_queue_size_;
  const int max_preview_side_;
  const float max_preview_fps_;
  const absl::Time create_time_;
  // With a cache, the pipelines go back to it under this key.
  const std::shared_ptr<PipelineCache> pipeline_cache_;
  std::string pipeline_key_;

  mutable Mutex mu_;
  fsm::Decoder decoder_ ABSL_GUARDED_BY(mu_);
  // The diver detector (null: none runs) and, for box detectors on a
  // stream, the tracker over its boxes (null: boxes reported as detected).
  std::unique_ptr<perception::DiverDetector> diver_detector_
      ABSL_GUARDED_BY(mu_);
  std::unique_ptr<perception::BoxTracker> box_tracker_ ABSL_GUARDED_BY(mu_);
  // The gesture recognizer (null: the decoder sees client tokens only).
  std::unique_ptr<perception::GestureRecognizer> gesture_recognizer_
      ABSL_GUARDED_BY(mu_);
  // The card reader inside gesture_recognizer_ (marker modes; null
  // otherwise), for the result's marker detections.
  const perception::MarkerGestureRecognizer* card_reader_ ABSL_GUARDED_BY(mu_);
  std::optional<uint64_t> last_sequence_ ABSL_GUARDED_BY(mu_);
  // The session's clock: capture times shifted by capture_offset_, which
  // grows whenever the robot's clock steps back, so that this clock never
  // goes back and keeps running from where it was (AdvanceSessionTime).
  absl::Time session_time_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
  absl::Duration capture_offset_ ABSL_GUARDED_BY(mu_);
  // Whether the last frame's time was held as a possible step of the
  // robot's clock, and which way.
  enum class ClockDoubt { kNone, kBehind, kAhead };
  ClockDoubt clock_doubt_ ABSL_GUARDED_BY(mu_) = ClockDoubt::kNone;
  absl::Time last_frame_time_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
  std::string pending_reset_text_ ABSL_GUARDED_BY(mu_);
  bool pending_reset_ ABSL_GUARDED_BY(mu_) = false;
  std::deque<v1::Instruction> recent_instructions_ ABSL_GUARDED_BY(mu_);
  std::deque<absl::Time> recent_frames_ ABSL_GUARDED_BY(mu_);
  v1::SessionStats stats_ ABSL_GUARDED_BY(mu_);
  absl::Duration latency_sum_ ABSL_GUARDED_BY(mu_);

  std::vector<std::shared_ptr<WatchQueue>> watchers_ ABSL_GUARDED_BY(mu_);

  // Which stream holds the session. Taken after mu_ when both are.
  mutable Mutex attach_mu_ ABSL_ACQUIRED_AFTER(mu_);
  uint64_t attached_token_ ABSL_GUARDED_BY(attach_mu_) = 0;  // 0: detached.
  std::atomic<bool> attached_{false};  // attached_token_ != 0, for attached().
  uint64_t next_token_ ABSL_GUARDED_BY(attach_mu_) = 1;
  std::function<void()> cancel_stream_ ABSL_GUARDED_BY(attach_mu_);
  absl::Time expire_time_ ABSL_GUARDED_BY(attach_mu_) = absl::InfiniteFuture();
  uint32_t reconnects_ ABSL_GUARDED_BY(attach_mu_) = 0;
  // Set under mu_ too, so that AddWatcher (holding mu_) sees it settled.
  bool closed_ ABSL_GUARDED_BY(attach_mu_) = false;
};

}  // namespace diverlink::server

#endif  // DIVERLINK_SERVER_SESSION_H_
