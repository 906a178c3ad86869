#include "server/rpc/sample_convert.h"

namespace uwb::rpc {
namespace {

// FNV-1a, 64-bit: stable across platforms and releases (std::hash is not).
class Fnv1a {
 public:
  void Add(const void* data, size_t size) {
    const auto* bytes = static_cast<const unsigned char*>(data);
    for (size_t k = 0; k < size; ++k) hash_ = (hash_ ^ bytes[k]) * 0x100000001b3ULL;
  }
  void Add(const std::string& s) {
    Add(s.data(), s.size());
    Add("\0", 1);  // separator: ("ab","c") and ("a","bc") differ
  }
  void Add(uint64_t v) {
    for (int k = 0; k < 8; ++k) {
      const unsigned char byte = static_cast<unsigned char>(v >> (8 * k));
      Add(&byte, 1);
    }
  }
  uint64_t value() const { return hash_; }

 private:
  uint64_t hash_ = 0xcbf29ce484222325ULL;
};

}  // namespace

uint64_t ContentSeq(const RangingSample& s) {
  Fnv1a h;
  h.Add(s.initiator);
  h.Add(s.responder);
  const DsTwrTimestamps& t = s.timestamps;
  for (uint64_t v : {t.poll_tx, t.poll_rx, t.resp_tx, t.resp_rx, t.final_tx, t.final_rx}) h.Add(v);
  return (h.value() & (kDerivedSeqBit - 1)) | kDerivedSeqBit;
}

RangingSample SampleFromProto(const v1::Sample& p, const std::string& gateway) {
  RangingSample s;
  s.initiator = p.initiator();
  s.responder = p.responder();
  s.timestamps = {p.poll_tx(), p.poll_rx(), p.resp_tx(), p.resp_rx(), p.final_tx(), p.final_rx()};
  if (p.time_ns() != 0) s.time_ns = p.time_ns();
  s.gateway = gateway;
  s.seq = p.seq() != 0 ? p.seq() : ContentSeq(s);
  if (p.has_rx_power_dbm()) s.rx_power_dbm = p.rx_power_dbm();
  return s;
}

void SampleToProto(const RangingSample& s, v1::Sample* p) {
  p->set_initiator(s.initiator);
  p->set_responder(s.responder);
  p->set_poll_tx(s.timestamps.poll_tx);
  p->set_poll_rx(s.timestamps.poll_rx);
  p->set_resp_tx(s.timestamps.resp_tx);
  p->set_resp_rx(s.timestamps.resp_rx);
  p->set_final_tx(s.timestamps.final_tx);
  p->set_final_rx(s.timestamps.final_rx);
  p->set_time_ns(s.time_ns.value_or(0));
  p->set_seq(s.seq.value_or(0));
  if (s.rx_power_dbm) p->set_rx_power_dbm(*s.rx_power_dbm);
}

}  // namespace uwb::rpc
