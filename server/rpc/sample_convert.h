// Ranging samples between the wire (uwb.v1.Sample) and the domain (uwb::RangingSample); used by
// the server's ingest handler and by the client library. Pure functions; thread-safe.
#pragma once

#include <cstdint>
#include <string>

#include "server/core/ranging_sample.h"
#include "uwb/v1/ingest.pb.h"

namespace uwb::rpc {

// Seqs the server derives for samples sent without one have bit 62 set (gateways count from 1).
inline constexpr uint64_t kDerivedSeqBit = uint64_t{1} << 62;

// A sequence number from the sample's content (ids and six timestamps), so that resending an
// exchange that came without a seq is still recognised as a duplicate.
uint64_t ContentSeq(const RangingSample& sample);

// time_ns 0 means unknown; seq 0 gets ContentSeq. The sample's gateway is `gateway`.
RangingSample SampleFromProto(const v1::Sample& proto, const std::string& gateway);
void SampleToProto(const RangingSample& sample, v1::Sample* proto);

}  // namespace uwb::rpc
