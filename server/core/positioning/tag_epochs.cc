#include "server/core/positioning/tag_epochs.h"

#include <algorithm>

namespace uwb::positioning {
namespace {

bool Has(const std::vector<std::pair<std::string, double>>& ranges, const std::string& anchor) {
  return std::any_of(ranges.begin(), ranges.end(),
                     [&](const auto& r) { return r.first == anchor; });
}

void InsertSorted(std::vector<std::string>& ids, const std::string& id) {
  auto at = std::lower_bound(ids.begin(), ids.end(), id);
  if (at == ids.end() || *at != id) ids.insert(at, id);
}

}  // namespace

bool TagEpochs::Late(const std::string& anchor, int64_t ticks) const {
  if (!last_closed_.valid) return false;
  if (ticks <= last_closed_.max_ticks) return true;  // inside (or before) a closed round
  // After it but within its window: the round's own straggler, unless that anchor already
  // ranged in it (then this is the next round of a tag that ranges faster than the window).
  return ticks < last_closed_.min_ticks + window_ticks_ &&
         !std::binary_search(last_closed_.anchors.begin(), last_closed_.anchors.end(), anchor);
}

bool TagEpochs::Complete() const {
  if (expected_.empty() || open_.ranges_m.size() < expected_.size()) return false;
  return std::all_of(expected_.begin(), expected_.end(),
                     [&](const std::string& a) { return Has(open_.ranges_m, a); });
}

bool TagEpochs::Add(const std::string& anchor, double range_m, int64_t ticks, int64_t unix_ns,
                    std::vector<ClosedEpoch>& closed) {
  if (open() && ticks >= open_.min_ticks + window_ticks_)
    Close(ClosedEpoch::Why::kNextRound, closed);
  if (Late(anchor, ticks)) {
    InsertSorted(expected_, anchor);  // wait for it next round
    return false;
  }
  if (open()) {
    if (ticks < open_.min_ticks && open_.max_ticks - ticks >= window_ticks_) return false;
    if (Has(open_.ranges_m, anchor)) {
      Close(ClosedEpoch::Why::kRepeatedAnchor, closed);
    }
  }
  if (!open()) {
    open_.min_ticks = open_.max_ticks = ticks;
    open_.unix_ns = unix_ns;
    ++open_id_;
  } else if (ticks < open_.min_ticks) {  // reordered within the round
    open_.min_ticks = ticks;
    open_.unix_ns = unix_ns;
  }
  open_.max_ticks = std::max(open_.max_ticks, ticks);
  open_.ranges_m.emplace_back(anchor, range_m);
  if (Complete()) Close(ClosedEpoch::Why::kComplete, closed);
  return true;
}

void TagEpochs::Close(ClosedEpoch::Why why, std::vector<ClosedEpoch>& closed) {
  if (!open()) return;
  last_closed_.valid = true;
  last_closed_.min_ticks = open_.min_ticks;
  last_closed_.max_ticks = open_.max_ticks;
  last_closed_.anchors.clear();
  for (const auto& [anchor, range] : open_.ranges_m) last_closed_.anchors.push_back(anchor);
  std::sort(last_closed_.anchors.begin(), last_closed_.anchors.end());
  expected_ = last_closed_.anchors;
  closed.push_back({open_.unix_ns, std::move(open_.ranges_m), why});
  open_ = Open();
}

}  // namespace uwb::positioning
