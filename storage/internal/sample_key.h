// The dedupe key of a stored sample: (gateway, seq, content hash). A duplicate is the same
// exchange resent — same gateway, same seq and same content — not merely a repeated number, so a
// gateway whose seq restarts (a reboot, a second log under the same name) never collides with
// its earlier life. Samples sent without seq get one derived from their content that keeps the
// index append-mostly (see DerivedSeq). Pure functions; thread-safe.
#pragma once

#include <cstdint>

#include "server/core/ds_twr.h"
#include "server/core/ranging_sample.h"

namespace uwb::storage::internal {

// 63-bit hash (never negative as an SQLite INTEGER) of what makes an exchange itself: the two
// devices' keys and the six timestamps. FNV-1a, stable across platforms and releases.
int64_t ContentHash(int32_t initiator_key, int32_t responder_key, const DsTwrTimestamps& t);

// A seq for a sample sent without one: bit 62 set (gateways' own seqs are below 2^62), then 22
// bits of the initiator's key, then its 40-bit poll_tx. A random content hash as the key would
// scatter inserts over the whole index (one dirty page per sample, slower as the table grows);
// this one grows per initiator with its clock, so each initiator has one hot insertion point.
int64_t DerivedSeq(int32_t initiator_key, uint64_t poll_tx);

inline bool IsDerivedSeq(int64_t seq) { return seq >= static_cast<int64_t>(kDerivedSeqBit); }

}  // namespace uwb::storage::internal
