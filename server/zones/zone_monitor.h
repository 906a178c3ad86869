// Live zone events: a thread that watches the position tracker's fixes (as any watcher does,
// through WaitForFixes), runs the occupancy state machine of server/core/zones/ on them, stores
// each confirmed enter/exit (with the current occupancy) and publishes it to watchers (a bounded
// history with cursors, so a slow watcher skips the oldest rather than holding anything up) and
// to listeners. Zones are read from the store at start, with the occupancy a previous run left,
// and again on Reload() after a change. Every method is thread-safe.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "server/core/zones/occupancy.h"
#include "server/live/position_tracker.h"
#include "storage/store.h"

namespace uwb::zones {

struct ZoneMonitorOptions {
  HysteresisOptions hysteresis;         // --zone-hysteresis-m, --zone-min-dwell-ms
  size_t published_history = 4096;      // events kept in memory for watchers
  std::chrono::milliseconds poll{200};  // the longest a WaitForFixes call waits
};

// A fix as the monitor evaluated it, with the zones its tag is inside after it.
struct ZonedFix {
  PositionFix fix;
  std::vector<std::string> zones;  // by id
};

struct ZoneMonitorStats {
  int64_t fixes = 0;              // fixes evaluated
  int64_t fixes_not_good = 0;     // of them ignored: flagged by the fix checks
  int64_t fixes_skipped = 0;      // never seen: the tracker's history overran this monitor
  int64_t events = 0;             // confirmed and published
  int64_t events_not_stored = 0;  // published, but the store refused them (logged)
  int64_t zones = 0;              // zones evaluated now
  int64_t states = 0;             // (tag, zone) states held (IN or pending)
  int64_t reloads_failed = 0;
};

class ZoneMonitor {
 public:
  using Listener = std::function<void(const ZoneEvent&)>;
  using FixListener = std::function<void(const std::vector<ZonedFix>&)>;

  // Reads the zones and occupancy from `store` and starts watching `tracker` from its next fix.
  // Both must outlive the monitor. Fails when the store cannot be read or the options are bad.
  static absl::StatusOr<std::unique_ptr<ZoneMonitor>> Start(storage::Store& store,
                                                            live::PositionTracker& tracker,
                                                            ZoneMonitorOptions options = {});
  ~ZoneMonitor();  // Stop(), then joins the thread

  // Re-reads the zones from the store (after CreateZone / DeleteZone); every fix the tracker
  // publishes after the call returns is evaluated against them. The store's error when it
  // cannot be read (the zones stay as they were; counted in reloads_failed).
  absl::Status Reload();

  // Events published after `*cursor` (0: from the oldest kept; UINT64_MAX: only new ones),
  // waiting up to `timeout` for one; advances the cursor. `skipped` (optional) gets how many
  // were lost because this watcher fell more than published_history behind.
  std::vector<ZoneEvent> WaitForEvents(uint64_t* cursor, std::chrono::milliseconds timeout,
                                       int64_t* skipped = nullptr);

  // Called on the monitor thread for every event, in order, after it was stored (id set; 0 when
  // storing failed) and published. Must be cheap and must not block (hand the event to a
  // queue); it may not call back into the monitor. Listeners added later see later events.
  void AddListener(Listener listener);

  // Called on the monitor thread with every batch of fixes it evaluated, in order, after their
  // events were published; the same rules as a Listener. Returns an id for RemoveFixListener,
  // after which the listener is never called again (it may then be destroyed).
  int AddFixListener(FixListener listener);
  void RemoveFixListener(int id);

  // Wakes every WaitForEvents and stops the thread (server shutdown). Idempotent.
  void Stop();
  bool stopped() const;

  ZoneMonitorStats stats() const;
  const ZoneMonitorOptions& options() const { return options_; }

 private:
  ZoneMonitor(storage::Store& store, live::PositionTracker& tracker, ZoneMonitorOptions options);
  void Run();
  // Appends to the published history and counts them; needs mu_.
  void PublishLocked(const std::vector<ZoneEvent>& events);

  storage::Store& store_;
  live::PositionTracker& tracker_;
  const ZoneMonitorOptions options_;
  Occupancy occupancy_;  // monitor thread only (after Start)

  mutable std::mutex mu_;
  std::condition_variable output_cv_, stop_cv_;
  // From Reload; the thread applies them before it evaluates the next fixes it takes.
  std::optional<std::vector<Zone>> pending_zones_;
  std::deque<ZoneEvent> published_;
  uint64_t published_count_ = 0;  // events ever published; the cursor space
  ZoneMonitorStats stats_;
  bool stopping_ = false;
  uint64_t fix_cursor_ = 0;  // the tracker's; monitor thread only (after Start)

  std::mutex listeners_mu_;  // held while listeners run, so AddListener never races a call
  std::vector<Listener> listeners_;
  std::map<int, FixListener> fix_listeners_;
  int next_fix_listener_ = 1;
  std::thread thread_;
};

}  // namespace uwb::zones
