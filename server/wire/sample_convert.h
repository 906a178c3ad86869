// Ranging samples between the wire (uwb.v1.Sample) and the domain (uwb::RangingSample); used by
// the server's ingest handler and by the client library. Pure functions; thread-safe.
#pragma once

#include <cstdint>
#include <string>

#include "server/core/ranging_sample.h"
#include "uwb/v1/ingest.pb.h"

namespace uwb::wire {

// time_ns 0 and seq 0 mean none (the store derives a seq from the content). The sample's
// gateway is `gateway`.
RangingSample SampleFromProto(const v1::Sample& proto, const std::string& gateway);
void SampleToProto(const RangingSample& sample, v1::Sample* proto);

}  // namespace uwb::wire
