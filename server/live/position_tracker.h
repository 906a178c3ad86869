// Live tag positions: committed samples between a tag and surveyed anchors are turned into
// ranges with the active calibration's delays, grouped into each tag's ranging epochs on the
// tag's own clock (tag_clock.h, tag_epochs.h: a round is solved as soon as every anchor of the
// tag's previous round has reported), solved by trilateration, published to watchers at once
// and appended to the position history in batches by a FixWriter. Ingest never waits on it:
// Offer() drops samples (counted) when the queue is full — they are stored anyway, only that
// live fix is skipped. Every drop is counted in stats(), logged periodically and served by
// Positioning.ListLatest. Per-tag state is bounded (max_tags, tag_idle) because tag ids come
// from gateways. One solver thread and one writer thread; every method is thread-safe.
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
#include <unordered_map>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "server/core/dw1000_time.h"
#include "server/core/positioning/tag_clock.h"
#include "server/core/positioning/tag_epochs.h"
#include "server/core/positioning/tag_track.h"
#include "server/core/ranging_sample.h"
#include "server/live/fix_writer.h"
#include "storage/store.h"

namespace uwb::live {

struct TrackerOptions {
  // A tag's ranges within this window of its own clock form one round (one fix).
  int64_t epoch_ns = 50'000'000;
  size_t queue_capacity = 200'000;          // samples waiting for the worker
  std::chrono::milliseconds refresh{1000};  // how often anchors and delays are re-read
  // A round not complete this long after its first range reached the tracker is solved with
  // what it has (its anchor set changed, or it is the tag's first); later ranges of it are late.
  // While the gateway of its last range has sent no later batch (a commit stall: the rest may be
  // on its way), it waits on, up to 10 x this.
  std::chrono::milliseconds epoch_deadline{100};
  // How often the counters are logged (event=positions.stats; a warning when anything was
  // dropped since the last line); 0: never.
  std::chrono::milliseconds stats_log_interval{60'000};
  size_t store_queue_capacity = 1'000'000;  // fixes waiting for the position history
  size_t store_batch = 5000;                // fixes per history transaction at most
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
  // A per-tag tracking filter (--tracking-filter): every fix also carries the filtered estimate
  // (PositionFix::tracked), computed with the fix, so it adds no wait.
  bool tracking_filter = false;
  double site_margin_m = 1.0;  // a fix farther outside the anchors' box is OUTSIDE_SITE
  double speed_of_light_mps = kSpeedOfLightAirMps;
  size_t published_history = 65536;  // fixes kept in memory for watchers (6 s at 10 k/s)
  // Tags whose epoch state is held. Ids come from gateways, so without a cap every distinct id
  // ever seen would stay in memory. Beyond it the least recently updated tenth is forgotten
  // (their open epochs solved first); a forgotten tag simply starts a new epoch when it returns.
  size_t max_tags = 100'000;
  // A tag without a sample for this long is forgotten (checked at every refresh).
  std::chrono::milliseconds tag_idle{10 * 60 * 1000};
  // The clock of epoch deadlines, refreshes and idle tags; steady_clock when empty. Tests inject
  // their own (the worker re-reads it at least every epoch_deadline while a round is open).
  std::function<std::chrono::steady_clock::time_point()> now;
};

struct TrackerStats {
  int64_t samples_offered = 0;
  int64_t samples_dropped = 0;        // queue full
  int64_t samples_late = 0;           // their round was solved already: range not used
  int64_t clock_resets = 0;           // a tag's clock jumped back: its epochs started afresh
  int64_t fixes = 0;                  // published to watchers
  int64_t fixes_stored = 0;           // appended to the position history
  int64_t fixes_not_stored = 0;       // history queue full or the store failed (logged)
  int64_t watcher_fixes_skipped = 0;  // a watcher fell more than published_history behind
  int64_t epochs_complete = 0;        // solved as soon as every expected anchor reported
  int64_t epochs_deadline = 0;        // solved by epoch_deadline
  int64_t epochs_skipped = 0;         // too few anchors or degenerate geometry
  int64_t fixes_flagged = 0;          // published with a quality other than good
  int64_t anchors_excluded = 0;       // ranges dropped from fixes as inconsistent (NLOS)
  int64_t tags = 0;                   // tags with state held now (at most max_tags)
  int64_t tags_evicted = 0;           // forgotten for max_tags or tag_idle
  // The worker's passes over its queue and deadlines (at each batch, deadline or refresh): a
  // test that moves the injected clock waits for the next pass instead of sleeping.
  int64_t passes = 0;
};

class PositionTracker {
 public:
  PositionTracker(storage::Store& store, TrackerOptions options = {});
  ~PositionTracker();  // solves what is open, then stops

  // Hands over committed samples; never blocks.
  void Offer(std::vector<RangingSample> samples);

  // Fixes published after `*cursor` (0: from the oldest kept), waiting up to `timeout` for one;
  // advances the cursor. A watcher slower than `published_history` fixes skips the oldest.
  std::vector<PositionFix> WaitForFixes(uint64_t* cursor, std::chrono::milliseconds timeout);
  // The same; `*skipped` (if given) is set to the fixes this watcher missed by falling behind.
  std::vector<PositionFix> WaitForFixes(uint64_t* cursor, std::chrono::milliseconds timeout,
                                        uint64_t* skipped);
  // Wakes every WaitForFixes and refuses new samples (server shutdown); the worker solves what
  // is queued, then exits.
  void Stop();
  bool stopped() const;

  TrackerStats stats() const;
  // Waits until every fix solved so far is in the position history (tests, benchmarks).
  void FlushStore();

  // The fleet or the active calibration changed: re-read them before the next sample.
  void Invalidate();

 private:
  struct Context;
  struct TagState {
    explicit TagState(int64_t window_ticks);
    ~TagState();
    TagState(TagState&&) noexcept;
    positioning::TagClock clock;
    positioning::TagEpochs epochs;
    positioning::TagTrack track;  // with tracking_filter
    uint64_t last_update = 0;     // update counter: orders tags for max_tags
    std::chrono::steady_clock::time_point last_seen;
    const uint64_t* gateway_batches = nullptr;  // of the gateway of its last range
    uint64_t gateway_batch = 0;                 // that gateway's batch it came in
  };
  struct Deadline {
    std::chrono::steady_clock::time_point at, opened;
    std::string tag;
    uint64_t epoch_id = 0;  // stale once the tag's open epoch has another id
  };
  void Run();
  void Refresh();
  void Take(const RangingSample& sample, std::chrono::steady_clock::time_point now,
            const uint64_t* gateway_batches, std::vector<PositionFix>& fixes);
  void Solve(const std::string& tag, const positioning::ClosedEpoch& epoch,
             std::vector<PositionFix>& fixes);
  void SolveClosed(const std::string& tag, std::vector<PositionFix>& fixes);
  void ExpireDeadlines(std::chrono::steady_clock::time_point now, std::vector<PositionFix>& fixes);
  void Publish(std::vector<PositionFix> fixes);
  void MaybeLogStats(std::chrono::steady_clock::time_point now);
  std::chrono::steady_clock::time_point Now() const;
  // Forgets tags idle longer than tag_idle, or (`over_cap`) the least recently updated tenth.
  void Evict(bool over_cap, std::vector<PositionFix>& fixes);

  storage::Store& store_;
  const TrackerOptions options_;
  const int64_t window_ticks_;
  FixWriter writer_;
  // Worker thread only:
  std::unique_ptr<Context> context_;
  absl::flat_hash_map<std::string, TagState> tags_;
  uint64_t updates_ = 0;
  std::deque<Deadline> deadlines_;  // in time order: every epoch gets the same wait
  // Batches taken per gateway (node-based: TagState points at the counts).
  std::unordered_map<std::string, uint64_t> gateway_batches_;
  std::vector<positioning::ClosedEpoch> closed_;  // scratch
  TrackerStats local_;  // counts of this pass, merged into stats_ after it
  std::chrono::steady_clock::time_point last_stats_log_;
  TrackerStats logged_;  // stats at the last log line

  mutable std::mutex mu_;
  std::condition_variable input_cv_, output_cv_;
  std::deque<std::vector<RangingSample>> queue_;
  size_t queued_samples_ = 0;
  std::deque<PositionFix> published_;
  uint64_t published_count_ = 0;  // fixes ever published; the cursor space
  TrackerStats stats_;
  bool stopping_ = false;
  bool invalidated_ = false;
  std::thread worker_;
};

}  // namespace uwb::live
