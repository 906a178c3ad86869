// Live tag positions: committed samples between a tag and surveyed anchors are turned into
// ranges with the active calibration's delays, grouped into each tag's ranging epoch, solved by
// trilateration, appended to the position history and published to watchers. Ingest never
// waits on it: Offer() drops samples (counted) when the queue is full — they are stored anyway,
// only that live fix is skipped. Per-tag state is bounded (max_tags, tag_idle) because tag ids
// come from gateways. One worker thread; every method is thread-safe.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "server/core/dw1000_time.h"
#include "server/core/ranging_sample.h"
#include "storage/store.h"

namespace uwb::live {

struct TrackerOptions {
  int64_t epoch_ns = 50'000'000;              // a tag's ranges within this window form one fix
  size_t queue_capacity = 200'000;            // samples waiting for the worker
  std::chrono::milliseconds refresh{1000};    // how often anchors and delays are re-read
  std::chrono::milliseconds idle_flush{200};  // solve open epochs after this long without input
  // The site's default tag height and its 1-sigma uncertainty, metres. Anchors spanning < 0.5 m
  // in z: 2D fixes at this height (sigma 0) or 3D fixes with it as a prior (sigma > 0); < 1 m: a
  // prior when sigma > 0. A tag's registry metadata `tag_height_m` / `tag_height_sigma_m`
  // overrides it for that tag and is used at any anchor span.
  double tag_height_m = 0;
  double tag_height_sigma_m = 0;
  // Known range noise, 1 sigma, metres: the residual test and the fix covariance use it.
  double range_sigma_m = 0.023;
  // Residual tests, NLOS anchor exclusion and the site-box check; false: the plain LM fix.
  bool check_fixes = true;
  double site_margin_m = 1.0;  // a fix farther outside the anchors' box is OUTSIDE_SITE
  double speed_of_light_mps = kSpeedOfLightAirMps;
  size_t published_history = 4096;  // fixes kept in memory for watchers
  // Tags whose epoch state is held. Ids come from gateways, so without a cap every distinct id
  // ever seen would stay in memory. Beyond it the least recently updated tenth is forgotten
  // (their open epochs solved first); a forgotten tag simply starts a new epoch when it returns.
  size_t max_tags = 100'000;
  // A tag without a sample for this long is forgotten (checked at every refresh).
  std::chrono::milliseconds tag_idle{10 * 60 * 1000};
  // The clock of refreshes and idle tags; steady_clock when empty. Tests inject their own.
  std::function<std::chrono::steady_clock::time_point()> now;
};

struct TrackerStats {
  int64_t samples_offered = 0;
  int64_t samples_dropped = 0;  // queue full
  int64_t fixes = 0;
  int64_t epochs_skipped = 0;    // too few anchors or degenerate geometry
  int64_t fixes_flagged = 0;     // published with a quality other than good
  int64_t anchors_excluded = 0;  // ranges dropped from fixes as inconsistent (NLOS)
  int64_t tags = 0;              // tags with state held now (at most max_tags)
  int64_t tags_evicted = 0;      // forgotten for max_tags or tag_idle
};

class PositionTracker {
 public:
  PositionTracker(storage::Store& store, TrackerOptions options = {});
  ~PositionTracker();  // solves what is open, then stops

  // Hands over committed samples; never blocks.
  void Offer(std::vector<RangingSample> samples);

  // Fixes published after `*cursor` (0: from the oldest kept), waiting up to `timeout` for one;
  // advances the cursor. A watcher slower than `published_history` fixes skips the oldest.
  std::vector<storage::PositionFix> WaitForFixes(uint64_t* cursor,
                                                 std::chrono::milliseconds timeout);
  // Wakes every WaitForFixes and refuses new samples (server shutdown); the worker solves what
  // is queued, then exits.
  void Stop();
  bool stopped() const;

  TrackerStats stats() const;

  // The fleet or the active calibration changed: re-read them before the next sample.
  void Invalidate();

 private:
  struct Context;
  struct Epoch {
    int64_t start_ns = 0;
    std::map<std::string, double> range_m_by_anchor;  // the latest range per anchor
  };
  struct TagState {
    Epoch epoch;
    uint64_t last_update = 0;  // update counter: orders tags for max_tags
    std::chrono::steady_clock::time_point last_seen;
  };
  void Run();
  void Refresh();
  void Take(const RangingSample& sample, std::vector<storage::PositionFix>& fixes);
  void Solve(const std::string& tag, Epoch& epoch, std::vector<storage::PositionFix>& fixes);
  void Publish(std::vector<storage::PositionFix> fixes);
  std::chrono::steady_clock::time_point Now() const;
  // Forgets tags idle longer than tag_idle, or (`over_cap`) the least recently updated tenth.
  void Evict(bool over_cap, std::vector<storage::PositionFix>& fixes);

  storage::Store& store_;
  const TrackerOptions options_;
  std::unique_ptr<Context> context_;                 // worker thread only
  absl::flat_hash_map<std::string, TagState> tags_;  // worker thread only
  uint64_t updates_ = 0;                             // worker thread only

  mutable std::mutex mu_;
  std::condition_variable input_cv_, output_cv_;
  std::deque<std::vector<RangingSample>> queue_;
  size_t queued_samples_ = 0;
  std::deque<storage::PositionFix> published_;
  uint64_t published_count_ = 0;  // fixes ever published; the cursor space
  TrackerStats stats_;
  bool stopping_ = false;
  bool invalidated_ = false;
  std::thread worker_;
};

}  // namespace uwb::live
