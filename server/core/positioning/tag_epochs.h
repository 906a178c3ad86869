// One tag's ranging epochs on its own clock: its exchanges with the anchors are grouped into
// rounds, and a round is closed (solved) as soon as it is complete — every anchor of the tag's
// previous round has reported — or when the next round begins (a stamp one window later, or an
// anchor ranging again), or when the tracker's deadline or a flush says so. A stamp that belongs
// to a round already closed is late: its range is not used (the tracker counts it), but an
// anchor missing from the previous round is expected from then on. Pure; not thread-safe.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace uwb::positioning {

struct ClosedEpoch {
  enum class Why { kComplete, kNextRound, kRepeatedAnchor, kDeadline, kFlush };
  int64_t unix_ns = 0;  // the tag's clock at the round's first exchange, as Unix time
  std::vector<std::pair<std::string, double>> ranges_m;  // anchor id, range (arrival order)
  Why why = Why::kComplete;
};

class TagEpochs {
 public:
  explicit TagEpochs(int64_t window_ticks) : window_ticks_(window_ticks) {}

  // A range at `ticks` (the tag's unwrapped clock) mapped to `unix_ns`. Appends the epochs it
  // closes to `closed`; false when the stamp is late (the range is not used).
  bool Add(const std::string& anchor, double range_m, int64_t ticks, int64_t unix_ns,
           std::vector<ClosedEpoch>& closed);
  // Closes the open epoch, if any.
  void Close(ClosedEpoch::Why why, std::vector<ClosedEpoch>& closed);
  // The tag's clock started afresh: stamps before are not comparable with those after.
  void ForgetClosed() { last_closed_.valid = false; }

  bool open() const { return !open_.ranges_m.empty(); }
  uint64_t open_id() const { return open_id_; }  // changes with every epoch opened
  const std::vector<std::string>& expected() const { return expected_; }

 private:
  struct Open {
    int64_t min_ticks = 0, max_ticks = 0;
    int64_t unix_ns = 0;  // of min_ticks
    std::vector<std::pair<std::string, double>> ranges_m;
  };
  struct Last {
    bool valid = false;
    int64_t min_ticks = 0, max_ticks = 0;
    std::vector<std::string> anchors;  // sorted
  };
  bool Late(const std::string& anchor, int64_t ticks) const;
  bool Complete() const;

  const int64_t window_ticks_;
  Open open_;
  uint64_t open_id_ = 0;
  Last last_closed_;
  std::vector<std::string> expected_;  // sorted: the previous round's anchors and late ones
};

}  // namespace uwb::positioning
