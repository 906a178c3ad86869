// The dedupe key of a stored sample: (gateway, seq, content hash). A duplicate is the same
// exchange resent — same gateway, same seq and same content — not merely a repeated number, so a
// gateway whose seq restarts (a reboot, a second log under the same name) never collides with
// its earlier life. Samples sent without seq get one derived from their content that keeps the
// index append-mostly (see DerivedSeq). Pure functions; thread-safe.
#pragma once

#include <cstdint>
#include <optional>

#include "server/core/ds_twr.h"
#include "server/core/ranging_sample.h"

namespace uwb::storage::internal {

// 63-bit hash (never negative as an SQLite INTEGER) of what makes an exchange itself: the two
// devices' keys and the six timestamps. FNV-1a, stable across platforms and releases.
int64_t ContentHash(int32_t initiator_key, int32_t responder_key, const DsTwrTimestamps& t);

// A seq for a sample sent without one, from its time and the initiator's 40-bit poll_tx: bit 62
// set (gateways' own seqs are below 2^62), 22 bits of the lap — which 17.2 s turn of the
// initiator's clock the sample's time falls in — then poll_tx. Keys are only about where the
// row goes in the index: a random content hash scatters inserts over the whole index (a dirty
// page per sample, slower as the table grows), and poll_tx alone puts every lap of a clock into
// the same key range (slower with every lap stored). Lap-then-poll_tx grows with time: each
// initiator has one hot insertion point in fresh key space. A resend of the same exchange with
// the same time_ns gets the same seq; one stamped with a later server time lands in the same lap
// or the next (see NeighbourLapSeq).
int64_t DerivedSeq(int64_t time_ns, uint64_t poll_tx);

// The derived seq the same exchange had one lap earlier, if a resend stamped with a later server
// time could have crossed into this lap: only when `time_ns` is within `window_ns` of the lap's
// start (a resend up to that much later); nullopt otherwise.
std::optional<int64_t> PreviousLapSeq(int64_t time_ns, uint64_t poll_tx, int64_t window_ns);

inline bool IsDerivedSeq(int64_t seq) { return seq >= static_cast<int64_t>(kDerivedSeqBit); }

}  // namespace uwb::storage::internal
